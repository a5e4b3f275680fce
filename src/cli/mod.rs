//! Command-line interface: one file per subcommand.

mod clean;
mod export;
mod figures;
mod job;
mod plan;
mod reduce;
mod run;
mod status;
mod submit;

use clap::{Parser, Subcommand};

/// granjet: checkpointed ensembles of 2D DEM simulations of granular jets hitting a target.
#[derive(Debug, Parser)]
#[command(name = "granjet", version = granjet::build_info::ENGINE_VERSION, about)]
pub struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run one job file and write its frames (HDF5, H5MD 1.1) to a directory.
    Job(job::JobArgs),
    /// List a campaign's jobs (id, axis values, estimated cost); runs nothing.
    Plan(plan::PlanArgs),
    /// Run a campaign's jobs on this machine, resuming partial ones.
    Run(run::RunArgs),
    /// Show which of a campaign's jobs are done, running, partial, failed or pending.
    Status(status::StatusArgs),
    /// Turn a campaign's finished jobs into ensemble tables, fitted laws and a report.
    Reduce(reduce::ReduceArgs),
    /// Draw every figure the reduce outputs support (SVG, PNG and the data as CSV).
    Figures(figures::FiguresArgs),
    /// Hand the jobs neither done nor queued to Slurm as a job array.
    Submit(submit::SubmitArgs),
    /// Remove the frames, telemetry, segments and checkpoints of archived jobs.
    Clean(clean::CleanArgs),
    /// Export a job's scene to another engine (LAMMPS), for comparisons.
    Export(export::ExportArgs),
    /// Run one array task's jobs (the script of `granjet submit --slurm` calls it).
    SlurmTask(submit::TaskArgs),
}

/// Run the chosen subcommand.
pub fn dispatch(cli: Cli) -> granjet::error::Result<()> {
    match cli.command {
        Command::Job(a) => job::run(a),
        Command::Plan(a) => plan::run(a),
        Command::Run(a) => run::run(a),
        Command::Status(a) => status::run(a),
        Command::Reduce(a) => reduce::run(a),
        Command::Figures(a) => figures::run(a),
        Command::Submit(a) => submit::run(a),
        Command::Clean(a) => clean::run(a),
        Command::Export(a) => export::run(a),
        Command::SlurmTask(a) => submit::task(a),
    }
}

/// `--checkpoint-seconds S`: `None` for 0, refused when negative or not finite.
fn wall_interval(seconds: f64) -> granjet::error::Result<Option<std::time::Duration>> {
    if !(seconds.is_finite() && seconds >= 0.0) {
        return Err(granjet::error::Error::Usage(format!(
            "--checkpoint-seconds {seconds}: give a number of seconds >= 0 (0 turns wall-clock checkpoints off)"
        )));
    }
    Ok((seconds > 0.0).then(|| std::time::Duration::from_secs_f64(seconds)))
}
