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

/// The exit statuses of `granjet` (README, "Exit statuses"); clap's own
/// usage errors exit with 2.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Exit {
    /// 0: the command did its work; for `granjet run`, every job of the
    /// campaign is done.
    Done = 0,
    /// 1: an error stopped the command (a refused input, a failed write, …).
    Error = 1,
    /// 3: some jobs failed (the others ran on; the reasons are printed and
    /// in each job's `FAILED`).
    JobsFailed = 3,
    /// 4: no job failed, but some are still running elsewhere (held by a
    /// live process): the campaign is not done yet.
    RunningElsewhere = 4,
    /// 5: stopped by a signal after checkpointing: the same command resumes.
    Interrupted = 5,
}

impl Exit {
    /// The status an error ends the command with.
    pub fn of(e: &granjet::error::Error) -> Exit {
        match e {
            granjet::error::Error::Interrupted(_) => Exit::Interrupted,
            _ => Exit::Error,
        }
    }
}

impl From<Exit> for std::process::ExitCode {
    fn from(e: Exit) -> Self {
        std::process::ExitCode::from(e as u8)
    }
}

/// Run the chosen subcommand.
pub fn dispatch(cli: Cli) -> granjet::error::Result<Exit> {
    let done = |r: granjet::error::Result<()>| r.map(|()| Exit::Done);
    match cli.command {
        Command::Job(a) => done(job::run(a)),
        Command::Plan(a) => done(plan::run(a)),
        Command::Run(a) => run::run(a),
        Command::Status(a) => done(status::run(a)),
        Command::Reduce(a) => done(reduce::run(a)),
        Command::Figures(a) => done(figures::run(a)),
        Command::Submit(a) => done(submit::run(a)),
        Command::Clean(a) => done(clean::run(a)),
        Command::Export(a) => done(export::run(a)),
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
