//! `granjet job JOB.toml --out DIR`.

use clap::Args;
use std::path::PathBuf;

/// Arguments of `granjet job`.
#[derive(Debug, Args)]
pub struct JobArgs {
    /// The job file (TOML).
    job: PathBuf,
    /// Output directory (created); frames go to DIR/frames.h5.
    #[arg(long, default_value = "results/job")]
    out: PathBuf,
    /// No progress bar or summary.
    #[arg(long, short)]
    quiet: bool,
    /// Threads for the job's steps, used while at least 5 000 grains are
    /// active (fewer run faster on one; GRANJET_PARALLEL_MIN_ACTIVE sets
    /// the number); the products are bit-identical for any number.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
    /// Also checkpoint after this many wall-clock seconds (besides every
    /// `output.checkpoint_interval` of simulated time); 0 turns it off.
    #[arg(long, default_value_t = 900.0)]
    checkpoint_seconds: f64,
}

/// Run it.
pub fn run(a: JobArgs) -> granjet::error::Result<()> {
    let o = granjet::engine::job::run_job(
        &a.job,
        &a.out,
        granjet::engine::job::RunOptions {
            quiet: a.quiet,
            threads: a.threads as usize,
            checkpoint_every: super::wall_interval(a.checkpoint_seconds)?,
        },
    )?;
    match o {
        granjet::engine::run::Outcome::Interrupted { step } => Err(granjet::error::Error::Interrupted(format!(
            "the job stopped at step {step} after writing a checkpoint; run `granjet job {} --out {}` again to resume",
            a.job.display(),
            a.out.display()
        ))),
        granjet::engine::run::Outcome::Done(_) => {
            println!("{}", a.out.join("frames.h5").display());
            Ok(())
        }
    }
}
