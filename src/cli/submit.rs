//! `granjet submit CAMPAIGN --slurm`: hand the jobs not yet done to Slurm as
//! a job array; `granjet slurm-task`: what each array task runs.

use super::Exit;
use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::slurm::{self, Resources, ScriptInput};
use granjet::engine::status::{status, JobState};
use granjet::error::{Error, Result};
use std::path::{Path, PathBuf};

/// Arguments of `granjet submit`.
#[derive(Debug, Args)]
pub struct SubmitArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Submit to Slurm (`sbatch`), the scheduler granjet supports.
    #[arg(long)]
    slurm: bool,
    /// Print the script and submit nothing (and write nothing).
    #[arg(long)]
    dry_run: bool,
    /// Slurm partition.
    #[arg(long)]
    partition: Option<String>,
    /// Time limit of each task, as sbatch takes it (e.g. 2:00:00 or 1-00:00:00).
    #[arg(long)]
    time: Option<String>,
    /// CPUs per task; each job runs on this many threads (while at least
    /// 5 000 grains are active, as with `granjet run --threads`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    cpus_per_task: u16,
    /// Memory per task, as sbatch takes it (e.g. 2G).
    #[arg(long)]
    mem: Option<String>,
    /// Slurm account to charge.
    #[arg(long)]
    account: Option<String>,
    /// At most this many array tasks run at once.
    #[arg(long)]
    max_running: Option<u32>,
    /// Jobs per array task (small jobs share a task).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    batch: u32,
    /// Seconds before the time limit at which Slurm sends USR1, so each
    /// task checkpoints and requeues itself (Slurm may send it up to a
    /// minute early).
    #[arg(long, default_value_t = 300)]
    signal_margin: u32,
    /// Tasks also checkpoint after this many wall-clock seconds; 0 turns it off.
    #[arg(long, default_value_t = 900.0)]
    checkpoint_seconds: f64,
    /// Results directory (on a filesystem every node sees).
    #[arg(long, default_value = "results")]
    results: PathBuf,
}

/// Run `granjet submit`.
pub fn run(a: SubmitArgs) -> Result<()> {
    if !a.slurm {
        return Err(Error::Usage(
            "granjet submit hands jobs to a scheduler: add --slurm (Slurm is the one supported); `granjet run` runs them here".into(),
        ));
    }
    let c = Campaign::load(&a.campaign)?;
    let res = Resources {
        partition: a.partition,
        time: a.time,
        cpus_per_task: a.cpus_per_task,
        mem: a.mem,
        account: a.account,
        max_running: a.max_running,
        signal_margin: a.signal_margin,
        checkpoint_seconds: a.checkpoint_seconds,
    };
    res.check()?;
    let (rows, note) = status(&c, &a.results, false);
    if let Some(n) = note {
        eprintln!("warning: {n}; jobs queued earlier may be submitted again (their locks keep them from running twice)");
    }
    let (mut done, mut queued, mut running) = (0, 0, 0);
    let mut ids = Vec::new();
    for r in &rows {
        match (&r.state, &r.slurm) {
            (JobState::Done, _) => done += 1,
            (_, Some(_)) => queued += 1,
            (JobState::Running { .. }, None) => running += 1,
            _ => ids.push(r.id.clone()),
        }
    }
    let skipped =
        format!("{done} done, {queued} queued or running in Slurm, {running} running elsewhere");
    if ids.is_empty() {
        eprintln!("nothing to submit for campaign {}: {skipped}", c.name);
        return Ok(());
    }
    let tasks = slurm::batches(&ids, a.batch as usize);
    let results = std::path::absolute(&a.results).map_err(Error::io(&a.results))?;
    let exe = std::env::current_exe().map_err(Error::io("granjet"))?;
    let campaign = std::fs::canonicalize(&c.path).map_err(Error::io(&c.path))?;
    let logs = slurm::slurm_dir(&results, &c).join("logs");
    // The script is made (and its paths checked) before anything is written.
    let script_for = |submission: &Path| {
        slurm::script(&ScriptInput {
            name: &c.name,
            exe: &exe,
            campaign: &campaign,
            results: &results,
            submission,
            logs: &logs,
            tasks: &tasks,
            resources: &res,
        })
    };
    let planned = slurm::next_submission_dir(&results, &c);
    let mut script = script_for(&planned)?;
    let summary = format!(
        "{} jobs in {} array tasks ({skipped})",
        ids.len(),
        tasks.len()
    );
    if a.dry_run {
        print!("{script}");
        eprintln!(
            "dry run: {summary}; would write {} and submit it; nothing written or submitted",
            planned.join("array.sh").display()
        );
        return Ok(());
    }
    let submission = slurm::new_submission_dir(&results, &c)?;
    if submission != planned {
        // Another submit took the planned number meanwhile.
        script = script_for(&submission)?;
    }
    let submitted = write_and_submit(&submission, &logs, &tasks, &script);
    if submitted.is_err() {
        let _ = std::fs::remove_dir_all(&submission);
    }
    let id = submitted?;
    let follow = if a.results == Path::new("results") {
        String::new()
    } else {
        format!(" --results {}", a.results.display())
    };
    eprintln!(
        "submitted array job {id}: {summary}; script and task list in {}, logs in {}; follow it with `granjet status {}{follow}`",
        submission.display(),
        logs.display(),
        a.campaign.display()
    );
    Ok(())
}

fn write_and_submit(
    submission: &Path,
    logs: &Path,
    tasks: &[Vec<String>],
    script: &str,
) -> Result<String> {
    use granjet::store::atomic::write_atomic;
    let list: String = tasks.iter().map(|t| t.join(" ") + "\n").collect();
    write_atomic(&submission.join("tasks.txt"), list.as_bytes())?;
    let path = submission.join("array.sh");
    write_atomic(&path, script.as_bytes())?;
    std::fs::create_dir_all(logs).map_err(Error::io(logs))?;
    let id = slurm::sbatch(&path)?;
    write_atomic(
        &submission.join("array_job_id"),
        format!("{id}\n").as_bytes(),
    )?;
    Ok(id)
}

/// Arguments of `granjet slurm-task`.
#[derive(Debug, Args)]
pub struct TaskArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Results directory.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// The submission directory (holds tasks.txt).
    #[arg(long)]
    submission: PathBuf,
    /// Array index; default: SLURM_ARRAY_TASK_ID.
    #[arg(long)]
    index: Option<usize>,
    /// Threads for each job's steps (as `granjet run --threads`).
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u16).range(1..))]
    threads: u16,
    /// Also checkpoint after this many wall-clock seconds; 0 turns it off.
    #[arg(long, default_value_t = 900.0)]
    checkpoint_seconds: f64,
}

/// Run one array task's jobs; after Slurm's time-limit warning, requeue it.
///
/// Its exit status is what Slurm records of the task: [`Exit::Done`] also
/// when some of its jobs are running elsewhere (another task or a local
/// run holds them and finishes them: the task did not fail), and after it
/// requeued itself; [`Exit::JobsFailed`] when a job failed;
/// [`Exit::Interrupted`] when TERM stopped it.
pub fn task(a: TaskArgs) -> Result<Exit> {
    // First: Slurm may send the time-limit warning up to a minute early, so
    // it can come at the task's start. Caught, it stops the jobs before they
    // begin and the task requeues itself; uncaught, it would end the task.
    granjet::engine::signals::install();
    let c = Campaign::load(&a.campaign)?;
    let index = match a.index {
        Some(i) => i,
        None => slurm::this_task().map(|(_, i)| i).ok_or_else(|| {
            Error::Usage(
                "no array index: give --index I, or let Slurm set SLURM_ARRAY_TASK_ID".into(),
            )
        })?,
    };
    let tasks = slurm::read_tasks(&a.submission)?;
    let list = a.submission.join("tasks.txt");
    let ids = tasks.get(index).ok_or_else(|| {
        Error::input(
            &list,
            None,
            format!("has {} tasks; there is no index {index}", tasks.len()),
        )
    })?;
    let mut jobs = Vec::new();
    for id in ids {
        let j = c.jobs.iter().find(|j| &j.id == id).ok_or_else(|| {
            Error::input(
                &list,
                Some((index + 1).to_string()),
                format!(
                    "job {id} is not in {} any more (the campaign changed since it was submitted); run `granjet submit --slurm` again",
                    c.path.display()
                ),
            )
        })?;
        jobs.push(j.clone());
    }
    let restarts = std::env::var("SLURM_RESTART_COUNT").unwrap_or_else(|_| "0".into());
    eprintln!(
        "granjet slurm-task: index {index} (restart {restarts}) on {}: jobs {}",
        granjet::engine::lock::host(),
        ids.join(" ")
    );
    let mine = Campaign { jobs, ..c };
    let s = granjet::engine::campaign::run_campaign(
        &mine,
        &a.results,
        1,
        a.threads as usize,
        false,
        super::wall_interval(a.checkpoint_seconds)?,
    )?;
    super::run::print_summary(&s);
    if s.interrupted > 0 {
        if granjet::engine::signals::time_limit_warned() {
            let t = slurm::requeue_self()?;
            eprintln!(
                "time limit near: the jobs are checkpointed; requeued task {t} to go on from them"
            );
            return Ok(Exit::Done);
        }
        return Err(Error::Interrupted(
            "checkpointed on TERM; a preempted task is requeued by Slurm, otherwise run `granjet submit --slurm` again".into(),
        ));
    }
    if let Err(e) = super::run::failures(&a.campaign, &s) {
        eprintln!("error: {e}");
        return Ok(Exit::JobsFailed);
    }
    if !s.busy.is_empty() {
        eprintln!(
            "{} jobs are running elsewhere: their holders finish them (not a failure of this task)",
            s.busy.len()
        );
    }
    Ok(Exit::Done)
}
