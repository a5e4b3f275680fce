//! The local executor: run a campaign's jobs in parallel on this machine,
//! each in `results/<campaign>/jobs/<id>/`, resuming partial ones.

use crate::campaign::file::CampaignJob;
use crate::campaign::Campaign;
use crate::engine::archived;
use crate::engine::lock::{Holder, Lock, LOCK_FILE};
use crate::engine::run::{run_in_dir, Outcome, RunContext};
use crate::error::{Error, Result};
use crate::scene::build::Scene;
use crate::store::archive::Lookup;
use crate::store::atomic::write_atomic;
use crate::store::fault::StorageFailure;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The directory of a campaign's jobs.
pub fn jobs_dir(results: &Path, c: &Campaign) -> PathBuf {
    results.join(&c.name).join("jobs")
}

/// How each job of a run ended.
#[derive(Debug, Default)]
pub struct RunSummary {
    /// Finished now or before.
    pub done: usize,
    /// Stopped by a signal, resumable.
    pub interrupted: usize,
    /// Held by another live process: the job id and the holder
    /// (`host:pid`, with its Slurm job).
    pub busy: Vec<(String, String)>,
    /// Failed, with the reason.
    pub failed: Vec<(String, String)>,
}

/// Run every job of `c` not yet done, `jobs` at a time, each on `threads`
/// threads: `jobs × threads` threads in all.
///
/// Each running job steps on a rayon pool of its own (made when the job
/// starts, dropped when it ends; none for `threads ≤ 1`), beside the pool of
/// `jobs` threads that hands out the jobs. A job's pool serves only that
/// job, so one job's fine-grained step work never queues behind another's,
/// and the thread count stays out of every product.
pub fn run_campaign(
    c: &Campaign,
    results: &Path,
    jobs: usize,
    threads: usize,
    quiet: bool,
    checkpoint_every: Option<std::time::Duration>,
) -> Result<RunSummary> {
    let root = jobs_dir(results, c);
    if threads > 1 {
        // Refused before anything is written, not once per job.
        crate::engine::pool::parallel_min_active()?;
    }
    std::fs::create_dir_all(&root).map_err(Error::io(&root))?;
    let stop = crate::engine::signals::install();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(jobs.max(1))
        .build()
        .map_err(|e| {
            Error::input(
                &c.path,
                None,
                format!("cannot start {jobs} worker threads: {e}"),
            )
        })?;
    let total = c.jobs.len();
    let finished = AtomicUsize::new(0);
    // Bars on a terminal; plain lines otherwise (logs, CI); nothing with --quiet.
    let term = !quiet && std::io::stderr().is_terminal();
    let bars = if term {
        MultiProgress::new()
    } else {
        MultiProgress::with_draw_target(ProgressDrawTarget::hidden())
    };
    let overall = bars.add(ProgressBar::new(total as u64));
    overall.set_style(
        ProgressStyle::with_template("[{elapsed_precise}] {wide_bar} {pos}/{len} jobs, ETA {eta}")
            .expect("valid template")
            .progress_chars("=> "),
    );
    let say = |s: String| {
        if term {
            bars.println(s).ok();
        } else if !quiet {
            eprintln!("{s}");
        }
    };
    say(format!(
        "campaign {}: {} jobs, {} at a time on {} thread(s) each, in {}",
        c.name,
        total,
        jobs,
        threads.max(1),
        root.display()
    ));
    let outcomes: Vec<(String, Result<Option<Outcome>>)> = pool.install(|| {
        use rayon::prelude::*;
        c.jobs
            .par_iter()
            .map(|j| {
                let bar = bars.insert_before(&overall, ProgressBar::new(1));
                bar.set_style(
                    ProgressStyle::with_template("  {prefix} {bar:30} {percent:>3}% {msg}")
                        .expect("valid template")
                        .progress_chars("=> "),
                );
                bar.set_prefix(j.id.clone());
                bar.set_message(format!(
                    "phi0 = {}, mu_p = {}, seed {}",
                    j.phi0, j.mu_p, j.seed
                ));
                let progress = |_: &str, step: u64, steps: u64| {
                    bar.set_length(steps);
                    bar.set_position(step);
                };
                let r = run_one(
                    (c, results),
                    j,
                    &root.join(&j.id),
                    (threads, checkpoint_every),
                    stop,
                    &progress,
                );
                bar.finish_and_clear();
                bars.remove(&bar);
                overall.inc(1);
                let n = finished.fetch_add(1, Ordering::SeqCst) + 1;
                let what = match &r {
                    Ok(Some(Outcome::Done(Some(_)))) => "done".to_string(),
                    Ok(Some(Outcome::Done(None))) => "already done".to_string(),
                    Ok(Some(Outcome::Interrupted { step })) => {
                        format!("interrupted at step {step}")
                    }
                    Ok(None) => "running elsewhere".to_string(),
                    Err(e) => format!("failed: {e}"),
                };
                say(format!(
                    "[{n}/{total}] job {} (phi0 = {}, mu_p = {}, seed {}): {what}",
                    j.id, j.phi0, j.mu_p, j.seed
                ));
                (j.id.clone(), r)
            })
            .collect()
    });
    overall.finish_and_clear();
    let mut s = RunSummary::default();
    for (id, r) in outcomes {
        match r {
            Ok(Some(Outcome::Done(_))) => s.done += 1,
            Ok(Some(Outcome::Interrupted { .. })) => s.interrupted += 1,
            Ok(None) => {
                let holder = crate::engine::lock::holder(&root.join(&id).join(LOCK_FILE))
                    .map_or_else(|| "a process that has ended since".into(), |h| h.describe());
                s.busy.push((id, holder));
            }
            Err(e) => s.failed.push((id, e.to_string())),
        }
    }
    Ok(s)
}

fn job_in_dir(
    c: &Campaign,
    j: &CampaignJob,
    dir: &Path,
    (threads, checkpoint_every): (usize, Option<std::time::Duration>),
    stop: &std::sync::atomic::AtomicBool,
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<Option<Outcome>> {
    if stop.load(Ordering::SeqCst) {
        return Ok(Some(Outcome::Interrupted { step: 0 }));
    }
    std::fs::create_dir_all(dir).map_err(Error::io(dir))?;
    let Some(_lock) = Lock::acquire(dir)? else {
        return Ok(None);
    };
    if !dir.join("DONE").exists() {
        // Every start of the job is recorded, so that a job run twice shows.
        crate::engine::jobdir::log(dir, &format!("started by {}", Holder::me().describe()));
    }
    let spec_path = dir.join("job.toml");
    if !spec_path.exists() {
        let text =
            toml::to_string(&j.spec).map_err(|e| Error::input(&spec_path, None, e.to_string()))?;
        write_atomic(&spec_path, text.as_bytes())?;
    }
    let _ = std::fs::remove_file(dir.join("FAILED"));
    Scene::build(&j.spec, &c.path)
        .and_then(|scene| {
            let pool = crate::engine::pool::job_pool(threads)?;
            let ctx = RunContext {
                dir,
                id: &j.id,
                stop,
                progress,
                pool: pool.as_ref(),
                checkpoint_every,
            };
            run_in_dir(&j.spec, &scene, &ctx)
        })
        .map(Some)
}

fn run_one(
    (c, results): (&Campaign, &Path),
    j: &CampaignJob,
    dir: &Path,
    opts: (usize, Option<std::time::Duration>),
    stop: &std::sync::atomic::AtomicBool,
    progress: &(dyn Fn(&str, u64, u64) + Sync),
) -> Result<Option<Outcome>> {
    // A valid archive entry is a finished job, with or without its directory.
    let archive = crate::store::archive::Archive::of_results(results);
    match archive.lookup(&j.id) {
        Lookup::Valid(_) => return Ok(Some(Outcome::Done(None))),
        Lookup::Damaged { path, why } => eprintln!(
            "{}",
            archived::damaged_warning(
                &path,
                &why,
                &format!(
                    "job {} is archived again from its finished directory, or run again",
                    j.id
                )
            )
        ),
        Lookup::Absent => {}
    }
    let r = job_in_dir(c, j, dir, opts, stop, progress).and_then(|o| {
        if let Some(Outcome::Done(_)) = o {
            archived::archive_job(&archive, j, dir)?;
        }
        Ok(o)
    });
    // The job directory itself, its lock or job.toml may fail too.
    let mut r = r.map_err(|e| match e {
        Error::Io { path, source } => match StorageFailure::of_io("write", &path, &source) {
            Some(f) => Error::Storage(Box::new(f)),
            None => Error::Io { path, source },
        },
        e => e,
    });
    if let Err(Error::Storage(f)) = &mut r {
        f.rerun = Some(rerun(c, results));
    }
    if let Err(e) = &mut r {
        let marked =
            write_atomic(&dir.join("FAILED"), format!("{e}\n").as_bytes()).map_err(Error::from);
        if let (Err(m), Error::Storage(f)) = (marked, e) {
            // On a read-only or vanished filesystem even FAILED cannot be
            // written: the reason goes to stderr and the run summary only.
            f.no_marker = Some(match m {
                Error::Storage(g) => format!("{}: {}", g.path.display(), g.cause),
                m => m.to_string(),
            });
        }
    }
    r
}

/// The command that runs campaign `c` again.
fn rerun(c: &Campaign, results: &Path) -> String {
    let mut cmd = format!("granjet run {}", c.path.display());
    if results != Path::new("results") {
        cmd.push_str(&format!(" --results {}", results.display()));
    }
    cmd
}
