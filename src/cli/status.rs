//! `granjet status CAMPAIGN`: done / running / partial / failed / pending.

use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::status::{status, JobState};
use std::path::PathBuf;

/// Arguments of `granjet status`.
#[derive(Debug, Args)]
pub struct StatusArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Results directory.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// Print JSON for scripts.
    #[arg(long)]
    json: bool,
    /// Also check each finished job's products against the SHA-256 in its
    /// DONE (reads them all; without it, only their sizes are checked).
    #[arg(long)]
    verify: bool,
}

/// Run it.
pub fn run(a: StatusArgs) -> granjet::error::Result<()> {
    let c = Campaign::load(&a.campaign)?;
    let (rows, slurm_note) = status(&c, &a.results, a.verify);
    if let Some(n) = &slurm_note {
        eprintln!("warning: {n}");
    }
    if a.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&rows).expect("status serialises")
        );
        return Ok(());
    }
    let mut counts = [0usize; 6];
    let mut queued = 0;
    println!(
        "{:<16}  {:>5}  {:>5}  {:>5}  state",
        "job id", "phi0", "mu_p", "seed"
    );
    for r in &rows {
        let (k, s) = match &r.state {
            JobState::Done => (0, "done".to_string()),
            JobState::Running { holder } => (1, format!("running ({holder})")),
            JobState::Partial { progress } => (2, format!("partial ({:.0} %)", 100.0 * progress)),
            JobState::Failed { error } => (3, format!("failed: {error}")),
            JobState::Pending => (4, "pending".to_string()),
            JobState::Damaged { problem } => (
                5,
                format!("damaged: {problem}; `granjet run` runs it again"),
            ),
        };
        counts[k] += 1;
        let slurm = r.slurm.as_ref().map(|q| {
            queued += 1;
            let why = match q.reason.as_str() {
                "None" | "" => String::new(),
                w => format!(" ({w})"),
            };
            let again = match q.restarts {
                0 => String::new(),
                n => format!(", requeued {n}x"),
            };
            format!("; Slurm {} {}{why}{again}", q.task, q.state.to_lowercase())
        });
        println!(
            "{:<16}  {:>5}  {:>5}  {:>5}  {s}{}",
            r.id,
            r.phi0,
            r.mu_p,
            r.seed,
            slurm.unwrap_or_default()
        );
    }
    println!(
        "{} jobs: {} done, {} running, {} partial, {} failed, {} pending, {} damaged{}",
        rows.len(),
        counts[0],
        counts[1],
        counts[2],
        counts[3],
        counts[4],
        counts[5],
        if queued > 0 {
            format!("; {queued} queued or running in Slurm")
        } else {
            String::new()
        }
    );
    Ok(())
}
