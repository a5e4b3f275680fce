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
}

/// Run it.
pub fn run(a: JobArgs) -> granjet::error::Result<()> {
    let s = granjet::engine::job::run_job(
        &a.job,
        &a.out,
        granjet::engine::job::RunOptions { quiet: a.quiet },
    )?;
    println!("{}", s.frames.display());
    Ok(())
}
