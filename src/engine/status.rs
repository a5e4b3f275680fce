//! The state of a campaign's jobs, read from their directories, with Slurm's
//! view of submitted jobs beside it (from `squeue`, only when the campaign
//! has submissions).

use crate::campaign::Campaign;
use crate::engine::cost::JobCost;
use crate::engine::slurm::QueueEntry;
use crate::store::checkpoint::CheckpointDir;
use serde::Serialize;
use std::path::Path;

/// State of one job.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(tag = "state", rename_all = "lowercase")]
pub enum JobState {
    /// Finished: a valid archive entry, or `DONE` is present and the products match it.
    Done,
    /// `DONE` is present but a product is missing or damaged, or the job's
    /// archive entry is damaged; `granjet run` runs the job again.
    Damaged {
        /// What is wrong.
        problem: String,
    },
    /// A live process holds its lock.
    Running {
        /// Host and pid of the holder (and its Slurm job).
        holder: String,
    },
    /// Checkpointed, not running.
    Partial {
        /// Fraction of the steps done.
        progress: f64,
    },
    /// `FAILED` is present.
    Failed {
        /// The reason recorded.
        error: String,
    },
    /// Nothing yet.
    Pending,
}

/// One row of the status table.
#[derive(Clone, Debug, Serialize)]
pub struct JobStatus {
    /// Job id.
    pub id: String,
    /// Seed.
    pub seed: u64,
    /// φ̃0.
    pub phi0: f64,
    /// μp.
    pub mu_p: f64,
    /// Its state.
    #[serde(flatten)]
    pub state: JobState,
    /// Its array task while Slurm has it queued or running.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub slurm: Option<QueueEntry>,
}

/// The status of every job of `c` under `results`, and why Slurm's view is
/// missing when the campaign has submissions but `squeue` could not be asked.
/// Finished products are checked by size, and by SHA-256 with `verify`.
pub fn status(c: &Campaign, results: &Path, verify: bool) -> (Vec<JobStatus>, Option<String>) {
    let root = crate::engine::campaign::jobs_dir(results, c);
    let mut queue = crate::engine::slurm::queue_view(results, c);
    let archive = crate::store::archive::Archive::of_results(results);
    let rows = c
        .jobs
        .iter()
        .map(|j| {
            let dir = root.join(&j.id);
            let lock = crate::engine::lock::holder(&dir.join("lock")).filter(|h| h.alive());
            use crate::store::archive::Lookup;
            use crate::store::done::{finished, Finished};
            // A valid archive entry is a finished job, with or without its
            // directory; a damaged one, without an intact directory, is named.
            let entry = archive.lookup(&j.id);
            let state = if let Some(done) = match (entry, finished(&dir, &j.id, verify)) {
                (Lookup::Valid(_), _) | (_, Finished::Intact) => Some(JobState::Done),
                (Lookup::Damaged { path, why }, _) if lock.is_none() => Some(JobState::Damaged {
                    problem: format!("archive entry {} is damaged: {why}", path.display()),
                }),
                (_, Finished::No) => None,
                (_, f) => f.problem().map(|problem| JobState::Damaged { problem }),
            } {
                done
            } else if let Some(h) = lock {
                JobState::Running {
                    holder: h.describe(),
                }
            } else if let Ok(e) = std::fs::read_to_string(dir.join("FAILED")) {
                JobState::Failed {
                    error: e.trim().to_string(),
                }
            } else {
                let last = CheckpointDir::new(dir.join("checkpoints"))
                    .list()
                    .ok()
                    .and_then(|v| v.last().cloned());
                match last.and_then(|p| step_of(&p)) {
                    Some(step) => JobState::Partial {
                        progress: step as f64 / JobCost::estimate(&j.spec).steps.max(1) as f64,
                    },
                    None => JobState::Pending,
                }
            };
            JobStatus {
                id: j.id.clone(),
                seed: j.seed,
                phi0: j.phi0,
                mu_p: j.mu_p,
                // A done job's task may still run its other jobs: not this one's news.
                slurm: queue.jobs.remove(&j.id).filter(|_| state != JobState::Done),
                state,
            }
        })
        .collect();
    (rows, queue.unavailable)
}

/// The step in a checkpoint's file name `ckpt-<step>.bin`.
fn step_of(p: &Path) -> Option<u64> {
    p.file_stem()?.to_str()?.strip_prefix("ckpt-")?.parse().ok()
}
