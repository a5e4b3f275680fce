//! `granjet run CAMPAIGN`: run every job not yet done, resuming partial ones.

use super::Exit;
use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::campaign::RunSummary;
use granjet::error::Error;
use std::path::PathBuf;

/// The exit statuses, as `granjet run --help` shows them.
const EXIT_STATUSES: &str = "\
Exit status:
  0  every job of the campaign is done
  1  an error stopped the run (a refused campaign, an unwritable results directory, ...)
  2  wrong arguments
  3  some jobs failed (each named with its reason, also in its FAILED file); the others ran on
  4  none failed, but some are still running elsewhere (held by a live process, named): not done yet
  5  stopped by a signal after checkpointing: the same command resumes";

/// Arguments of `granjet run`.
#[derive(Debug, Args)]
#[command(after_help = EXIT_STATUSES)]
pub struct RunArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Jobs run at once.
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Threads for each job's steps (`--jobs N --threads T` uses N × T
    /// threads in all), used while at least 5 000 grains are active
    /// (GRANJET_PARALLEL_MIN_ACTIVE sets the number); the products are
    /// bit-identical for any number.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
    /// Also checkpoint after this many wall-clock seconds (besides every
    /// `output.checkpoint_interval` of simulated time); 0 turns it off.
    #[arg(long, default_value_t = 900.0)]
    checkpoint_seconds: f64,
    /// Results directory; jobs go to RESULTS/<campaign>/jobs/<id>/.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// No progress lines.
    #[arg(long, short)]
    quiet: bool,
}

/// Run it: [`Exit::Done`] only when every job of the campaign is done.
pub fn run(a: RunArgs) -> granjet::error::Result<Exit> {
    let c = Campaign::load(&a.campaign)?;
    let s = granjet::engine::campaign::run_campaign(
        &c,
        &a.results,
        a.jobs,
        a.threads as usize,
        a.quiet,
        super::wall_interval(a.checkpoint_seconds)?,
    )?;
    print_summary(&s);
    let again = format!("granjet run {}", a.campaign.display());
    let failed = failures(&a.campaign, &s);
    if s.interrupted > 0 {
        if let Err(e) = failed {
            eprintln!("error: {e}");
        }
        return Err(Error::Interrupted(format!(
            "{} jobs checkpointed; run `{again}` again to resume",
            s.interrupted
        )));
    }
    if let Err(e) = failed {
        eprintln!("error: {e}");
        return Ok(Exit::JobsFailed);
    }
    if !s.busy.is_empty() {
        eprintln!(
            "not done: {} jobs are running elsewhere (`granjet status {}` follows them); run `{again}` again once they end",
            s.busy.len(),
            a.campaign.display()
        );
        return Ok(Exit::RunningElsewhere);
    }
    Ok(Exit::Done)
}

/// The one-line summary of a run, then each job running elsewhere with its
/// holder, and each failure with its reason.
pub(super) fn print_summary(s: &RunSummary) {
    eprintln!(
        "{} done, {} interrupted, {} running elsewhere, {} failed",
        s.done,
        s.interrupted,
        s.busy.len(),
        s.failed.len()
    );
    for (id, holder) in &s.busy {
        eprintln!("running elsewhere: job {id} (lock held by {holder})");
    }
    for (id, e) in &s.failed {
        eprintln!("failed: job {id}: {e}");
    }
}

/// An error when any job failed.
pub(super) fn failures(campaign: &std::path::Path, s: &RunSummary) -> granjet::error::Result<()> {
    if s.failed.is_empty() {
        return Ok(());
    }
    Err(Error::input(
        campaign,
        None,
        format!(
            "{} jobs failed (reasons above and in each job's FAILED file)",
            s.failed.len()
        ),
    ))
}
