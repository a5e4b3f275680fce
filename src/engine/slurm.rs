//! Handing a campaign to Slurm: job-array scripts, submission records, the
//! queue as `squeue` shows it, and the task's own requeue.
//!
//! A submission lives in `results/<campaign>/slurm/submit-<NNNN>/`:
//! `array.sh` (the script given to `sbatch`), `tasks.txt` (line `i + 1`
//! lists the job ids of array index `i`, separated by spaces) and, once
//! `sbatch` accepted it, `array_job_id`. Task logs go to
//! `results/<campaign>/slurm/logs/<array job id>_<index>.out`.
//!
//! Each array task runs its jobs exactly as `granjet run` does (same job
//! directories, locks, checkpoints and resume), so the queue never decides
//! anything about a job's products: done and failed come from the job's
//! files, and `squeue` only adds whether a job is waiting or running there.

use crate::campaign::Campaign;
use crate::error::{Error, Result};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

/// The directory of a campaign's Slurm submissions and logs.
pub fn slurm_dir(results: &Path, c: &Campaign) -> PathBuf {
    results.join(&c.name).join("slurm")
}

/// What each array task asks of Slurm, as the user gave it.
#[derive(Clone, Debug, Default)]
pub struct Resources {
    /// `--partition` (a name or a comma-separated list).
    pub partition: Option<String>,
    /// `--time`: minutes, `MM:SS`, `HH:MM:SS`, `D-HH`, `D-HH:MM` or `D-HH:MM:SS`.
    pub time: Option<String>,
    /// `--cpus-per-task`; granjet runs each job on this many threads.
    pub cpus_per_task: u16,
    /// `--mem`, e.g. `4G`.
    pub mem: Option<String>,
    /// `--account`.
    pub account: Option<String>,
    /// The `%` limit of the array: at most this many tasks run at once.
    pub max_running: Option<u32>,
    /// Seconds between Slurm's USR1 warning and the time limit.
    pub signal_margin: u32,
    /// `--checkpoint-seconds` passed to each task.
    pub checkpoint_seconds: f64,
}

impl Resources {
    /// Refuse values that Slurm would reject or that do not belong in a
    /// `#SBATCH` line, naming the option and the form expected.
    pub fn check(&self) -> Result<()> {
        let name_ok = |s: &str| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || "_-.,+".contains(c))
        };
        for (opt, v) in [
            ("--partition", &self.partition),
            ("--account", &self.account),
        ] {
            if let Some(v) = v {
                if !name_ok(v) {
                    return Err(Error::Usage(format!(
                        "{opt} {v:?}: give a Slurm name (letters, digits, '_', '-', '.', ',' or '+')"
                    )));
                }
            }
        }
        if let Some(t) = &self.time {
            if !valid_time(t) {
                return Err(Error::Usage(format!(
                    "--time {t:?}: give minutes, MM:SS, HH:MM:SS, D-HH, D-HH:MM or D-HH:MM:SS, as sbatch takes it"
                )));
            }
        }
        if let Some(m) = &self.mem {
            let digits = m.trim_end_matches(['K', 'M', 'G', 'T']);
            if digits.is_empty()
                || !digits.chars().all(|c| c.is_ascii_digit())
                || m.len() > digits.len() + 1
            {
                return Err(Error::Usage(format!(
                    "--mem {m:?}: give a size such as 4000 (megabytes) or 4G, suffix K, M, G or T"
                )));
            }
        }
        if self.max_running == Some(0) {
            return Err(Error::Usage(
                "--max-running 0: give at least 1 (or leave it out for no limit)".into(),
            ));
        }
        if !(self.checkpoint_seconds.is_finite() && self.checkpoint_seconds >= 0.0) {
            return Err(Error::Usage(format!(
                "--checkpoint-seconds {}: give a number of seconds >= 0",
                self.checkpoint_seconds
            )));
        }
        Ok(())
    }
}

/// True for the time formats sbatch accepts.
fn valid_time(t: &str) -> bool {
    let (days, rest) = match t.split_once('-') {
        Some((d, r)) => (Some(d), r),
        None => (None, t),
    };
    let num = |s: &str| !s.is_empty() && s.len() <= 6 && s.chars().all(|c| c.is_ascii_digit());
    if days.is_some_and(|d| !num(d)) {
        return false;
    }
    let parts: Vec<&str> = rest.split(':').collect();
    parts.iter().all(|p| num(p)) && parts.len() <= 3 && !(days.is_none() && rest.is_empty())
}

/// A string as one word of a POSIX shell command, whatever it contains:
/// single quotes around it, each `'` inside written as `'\''`.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', r"'\''"))
}

/// A path for a `#SBATCH` line, to go inside double quotes. sbatch reads
/// these lines itself (no shell), so a path with `"`, `\`, `%` (a Slurm
/// file-name pattern) or a control character is refused rather than escaped.
fn sbatch_path(p: &Path) -> Result<&str> {
    let s = p.to_str().ok_or_else(|| {
        Error::Usage(format!(
            "{}: the path is not UTF-8; use a results directory with a UTF-8 name",
            p.display()
        ))
    })?;
    if let Some(c) = s.chars().find(|c| c.is_control() || "\"\\%".contains(*c)) {
        return Err(Error::Usage(format!(
            "{s:?}: a path in a #SBATCH line cannot hold {c:?}; use --results with a plainer directory name"
        )));
    }
    Ok(s)
}

/// A path as one shell word; the path must be UTF-8.
fn shell_path(p: &Path) -> Result<String> {
    p.to_str().map(shell_quote).ok_or_else(|| {
        Error::Usage(format!(
            "{}: the path is not UTF-8; rename it to submit it to Slurm",
            p.display()
        ))
    })
}

/// Everything the array script needs, with absolute paths.
#[derive(Clone, Debug)]
pub struct ScriptInput<'a> {
    /// Campaign name (letters, digits, `-`, `_`, `.`).
    pub name: &'a str,
    /// The granjet binary the tasks run.
    pub exe: &'a Path,
    /// The campaign file.
    pub campaign: &'a Path,
    /// The results directory.
    pub results: &'a Path,
    /// This submission's directory.
    pub submission: &'a Path,
    /// The log directory.
    pub logs: &'a Path,
    /// The tasks: the job ids each one runs.
    pub tasks: &'a [Vec<String>],
    /// What each task asks for.
    pub resources: &'a Resources,
}

/// The job-array script.
pub fn script(s: &ScriptInput) -> Result<String> {
    let r = s.resources;
    let n = s.tasks.len();
    let jobs: usize = s.tasks.iter().map(Vec::len).sum();
    let per = s.tasks.iter().map(Vec::len).max().unwrap_or(0);
    let mut out = String::new();
    let mut line = |l: String| {
        out.push_str(&l);
        out.push('\n');
    };
    line("#!/bin/bash".into());
    let each = if per == 1 {
        "one job per task".to_string()
    } else {
        format!("up to {per} per task")
    };
    line(format!(
        "# granjet campaign {}: {jobs} jobs in {n} array tasks, {each}.",
        s.name
    ));
    line("# Written by `granjet submit --slurm`. Array index i runs the jobs on line".into());
    line("# i + 1 of tasks.txt beside this script, with the same job directories,".into());
    line("# locks and checkpoints as `granjet run`.".into());
    line("#".into());
    line("# The task execs granjet, so granjet is the batch shell and gets the".into());
    line(format!(
        "# signals itself: USR1, {} s before the time limit, and TERM (preemption,",
        r.signal_margin
    ));
    line("# scancel, scontrol requeue) make it checkpoint and stop. After USR1 it".into());
    line("# requeues its own task unless its jobs are done, because Slurm does not".into());
    line("# requeue a task stopped at its time limit; --requeue covers node failure".into());
    line("# and preemption.".into());
    line(format!("#SBATCH --job-name=granjet-{}", s.name));
    let limit = r.max_running.map(|m| format!("%{m}")).unwrap_or_default();
    line(format!("#SBATCH --array=0-{}{limit}", n.saturating_sub(1)));
    line("#SBATCH --requeue".into());
    line(format!("#SBATCH --signal=B:USR1@{}", r.signal_margin));
    line("#SBATCH --open-mode=append".into());
    line(format!(
        "#SBATCH --output=\"{}/%A_%a.out\"",
        sbatch_path(s.logs)?
    ));
    line(format!(
        "#SBATCH --cpus-per-task={}",
        r.cpus_per_task.max(1)
    ));
    for (opt, v) in [
        ("time", &r.time),
        ("mem", &r.mem),
        ("partition", &r.partition),
        ("account", &r.account),
    ] {
        if let Some(v) = v {
            line(format!("#SBATCH --{opt}={v}"));
        }
    }
    line(format!(
        "exec {} slurm-task {} --results {} --submission {} --threads {} --checkpoint-seconds {}",
        shell_path(s.exe)?,
        shell_path(s.campaign)?,
        shell_path(s.results)?,
        shell_path(s.submission)?,
        r.cpus_per_task.max(1),
        r.checkpoint_seconds
    ));
    Ok(out)
}

/// Split job ids into tasks of at most `batch` jobs, in campaign order.
pub fn batches(ids: &[String], batch: usize) -> Vec<Vec<String>> {
    ids.chunks(batch.max(1)).map(<[String]>::to_vec).collect()
}

/// One recorded submission.
#[derive(Clone, Debug)]
pub struct Submission {
    /// Its directory.
    pub dir: PathBuf,
    /// Slurm's array job id, once sbatch accepted it.
    pub array_job_id: Option<String>,
    /// The job ids of each array index.
    pub tasks: Vec<Vec<String>>,
}

/// Read `tasks.txt`: line `i + 1` holds the job ids of array index `i`.
pub fn read_tasks(dir: &Path) -> Result<Vec<Vec<String>>> {
    let path = dir.join("tasks.txt");
    let text = std::fs::read_to_string(&path).map_err(Error::io(&path))?;
    Ok(text
        .lines()
        .map(|l| l.split_whitespace().map(str::to_string).collect())
        .collect())
}

/// Every submission of a campaign, oldest first.
pub fn submissions(results: &Path, c: &Campaign) -> Vec<Submission> {
    let root = slurm_dir(results, c);
    let Ok(entries) = std::fs::read_dir(&root) else {
        return Vec::new();
    };
    let mut dirs: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.starts_with("submit-"))
        })
        .collect();
    dirs.sort();
    dirs.into_iter()
        .filter_map(|dir| {
            let tasks = read_tasks(&dir).ok()?;
            let array_job_id = std::fs::read_to_string(dir.join("array_job_id"))
                .ok()
                .map(|s| s.trim().to_string())
                .filter(|s| !s.is_empty());
            Some(Submission {
                dir,
                array_job_id,
                tasks,
            })
        })
        .collect()
}

/// The directory the next submission will get (nothing is created).
pub fn next_submission_dir(results: &Path, c: &Campaign) -> PathBuf {
    slurm_dir(results, c).join(format!("submit-{:04}", last_number(results, c) + 1))
}

fn last_number(results: &Path, c: &Campaign) -> u32 {
    submissions(results, c)
        .last()
        .and_then(|s| {
            s.dir
                .file_name()?
                .to_str()?
                .strip_prefix("submit-")?
                .parse()
                .ok()
        })
        .unwrap_or(0)
}

/// Create the next `submit-<NNNN>` directory (exclusively, so two submits
/// at once never share one).
pub fn new_submission_dir(results: &Path, c: &Campaign) -> Result<PathBuf> {
    let root = slurm_dir(results, c);
    std::fs::create_dir_all(&root).map_err(Error::io(&root))?;
    let mut k = last_number(results, c);
    loop {
        k += 1;
        let dir = root.join(format!("submit-{k:04}"));
        match std::fs::create_dir(&dir) {
            Ok(()) => return Ok(dir),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => continue,
            Err(e) => return Err(Error::io(&dir)(e)),
        }
    }
}

/// A job as the queue shows it.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct QueueEntry {
    /// `<array job id>_<index>`.
    pub task: String,
    /// Slurm's state: PENDING, RUNNING, REQUEUED, …
    pub state: String,
    /// Slurm's reason (why it waits), `None` when there is none.
    pub reason: String,
    /// How often Slurm restarted the task (requeues).
    pub restarts: u32,
}

/// States in which a task is gone from the queue's point of view.
const FINISHED: [&str; 9] = [
    "COMPLETED",
    "FAILED",
    "CANCELLED",
    "TIMEOUT",
    "NODE_FAIL",
    "PREEMPTED",
    "BOOT_FAIL",
    "DEADLINE",
    "OUT_OF_MEMORY",
];

/// One row of `squeue -h -r -O ArrayJobID:|,ArrayTaskID:|,State:|,Reason:|,RestartCnt:|`.
#[derive(Clone, Debug, PartialEq)]
pub struct QueueRow {
    /// Array job id.
    pub array_job_id: String,
    /// Array index.
    pub index: usize,
    /// State.
    pub state: String,
    /// Reason.
    pub reason: String,
    /// Restart count.
    pub restarts: u32,
}

/// Parse squeue's rows; rows of other jobs (no array index) are skipped.
pub fn parse_queue(text: &str) -> Vec<QueueRow> {
    text.lines()
        .filter_map(|l| {
            let f: Vec<&str> = l.split('|').map(str::trim).collect();
            if f.len() < 5 {
                return None;
            }
            Some(QueueRow {
                array_job_id: f[0].to_string(),
                index: f[1].parse().ok()?,
                state: f[2].to_string(),
                reason: f[3].to_string(),
                restarts: f[4].parse().unwrap_or(0),
            })
        })
        .collect()
}

/// What the queue says about a campaign's submitted jobs.
#[derive(Clone, Debug, Default)]
pub struct QueueView {
    /// Queued or running jobs, by campaign job id.
    pub jobs: HashMap<String, QueueEntry>,
    /// Set when the queue could not be asked, with the reason.
    pub unavailable: Option<String>,
}

/// Ask `squeue` about the tasks of every recorded submission. No
/// submission, no `squeue` call.
pub fn queue_view(results: &Path, c: &Campaign) -> QueueView {
    let subs = submissions(results, c);
    let ids: Vec<&str> = subs
        .iter()
        .filter_map(|s| s.array_job_id.as_deref())
        .collect();
    if ids.is_empty() {
        return QueueView::default();
    }
    let out = Command::new("squeue")
        .args(["-h", "-r", "-j", &ids.join(",")])
        .args([
            "-O",
            "ArrayJobID:|,ArrayTaskID:|,State:|,Reason:|,RestartCnt:|",
        ])
        .output();
    let text = match out {
        Err(e) => {
            return QueueView {
                unavailable: Some(format!(
                    "squeue could not be run ({e}); Slurm's view is left out"
                )),
                ..Default::default()
            }
        }
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).into_owned(),
        // All listed array jobs have left the queue.
        Ok(o) if String::from_utf8_lossy(&o.stderr).contains("Invalid job id") => String::new(),
        Ok(o) => {
            return QueueView {
                unavailable: Some(format!(
                    "squeue failed: {}; Slurm's view is left out",
                    String::from_utf8_lossy(&o.stderr).trim()
                )),
                ..Default::default()
            }
        }
    };
    let mut jobs = HashMap::new();
    for row in parse_queue(&text) {
        if FINISHED.contains(&row.state.as_str()) {
            continue;
        }
        let Some(sub) = subs
            .iter()
            .find(|s| s.array_job_id.as_deref() == Some(row.array_job_id.as_str()))
        else {
            continue;
        };
        for id in sub.tasks.get(row.index).into_iter().flatten() {
            jobs.insert(
                id.clone(),
                QueueEntry {
                    task: format!("{}_{}", row.array_job_id, row.index),
                    state: row.state.clone(),
                    reason: row.reason.clone(),
                    restarts: row.restarts,
                },
            );
        }
    }
    QueueView {
        jobs,
        unavailable: None,
    }
}

/// Whether Slurm job `id` (a task's own `SLURM_JOB_ID`) is running now;
/// `None` when `squeue` cannot be asked.
pub fn job_running(id: &str) -> Option<bool> {
    let o = Command::new("squeue")
        .args(["-h", "-j", id, "-o", "%T"])
        .output()
        .ok()?;
    if !o.status.success() {
        // Slurm forgot the job: it is long finished.
        return String::from_utf8_lossy(&o.stderr)
            .contains("Invalid job id")
            .then_some(false);
    }
    let state = String::from_utf8_lossy(&o.stdout);
    Some(state.lines().any(|s| {
        [
            "RUNNING",
            "COMPLETING",
            "SUSPENDED",
            "CONFIGURING",
            "SIGNALING",
            "STAGE_OUT",
        ]
        .contains(&s.trim())
    }))
}

/// Submit a script with `sbatch --parsable`; returns the array job id.
pub fn sbatch(script: &Path) -> Result<String> {
    let o = Command::new("sbatch")
        .arg("--parsable")
        .arg(script)
        .output()
        .map_err(|e| {
            Error::Usage(format!(
                "sbatch could not be run ({e}): submit from a machine with Slurm's client commands, or use --dry-run to see the script"
            ))
        })?;
    if !o.status.success() {
        return Err(Error::Usage(format!(
            "sbatch refused {}: {}",
            script.display(),
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    let out = String::from_utf8_lossy(&o.stdout);
    // `--parsable` prints `<id>` or `<id>;<cluster>`.
    let id = out.trim().split(';').next().unwrap_or("").to_string();
    if id.is_empty() || !id.chars().all(|c| c.is_ascii_digit()) {
        return Err(Error::Usage(format!(
            "sbatch printed {:?}, not a job id",
            out.trim()
        )));
    }
    Ok(id)
}

/// This array task, from Slurm's environment: `(array job id, index)`.
pub fn this_task() -> Option<(String, usize)> {
    let a = std::env::var("SLURM_ARRAY_JOB_ID").ok()?;
    let i = std::env::var("SLURM_ARRAY_TASK_ID").ok()?.parse().ok()?;
    Some((a, i))
}

/// Requeue this array task (`scontrol requeue <array>_<index>`); it starts
/// again from its checkpoints once Slurm lets it.
pub fn requeue_self() -> Result<String> {
    let (a, i) = this_task().ok_or_else(|| {
        Error::Usage("not inside a Slurm array task (SLURM_ARRAY_JOB_ID is unset)".into())
    })?;
    let task = format!("{a}_{i}");
    let o = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .map_err(|e| Error::Usage(format!("scontrol requeue {task} could not be run: {e}")))?;
    if !o.status.success() {
        return Err(Error::Usage(format!(
            "scontrol requeue {task} failed: {}; the jobs are checkpointed: run `granjet submit --slurm` again",
            String::from_utf8_lossy(&o.stderr).trim()
        )));
    }
    Ok(task)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quoting_keeps_every_string_one_word() {
        for s in [
            "plain",
            "a b",
            "it's",
            "$(touch x)",
            "`id`",
            "a'b'c",
            "\n;rm -rf ~\n",
            "",
        ] {
            let q = shell_quote(s);
            let o = Command::new("sh")
                .arg("-c")
                .arg(format!("printf %s {q}"))
                .output()
                .unwrap();
            assert_eq!(String::from_utf8(o.stdout).unwrap(), s, "{q}");
        }
    }

    #[test]
    fn times_as_sbatch_takes_them() {
        for t in ["30", "10:00", "1:00:00", "2-0", "2-12:30", "1-00:00:00"] {
            assert!(valid_time(t), "{t}");
        }
        for t in ["", "1h", "1:2:3:4", "-5", "1-", "10\n#SBATCH --x", "5 min"] {
            assert!(!valid_time(t), "{t:?}");
        }
    }

    #[test]
    fn squeue_rows() {
        let rows =
            parse_queue("7|0|RUNNING|None|0|\n7|1|PENDING|BeginTime|2|\n9|N/A|RUNNING|None|0|\n");
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[1].index, 1);
        assert_eq!(rows[1].restarts, 2);
        assert_eq!(rows[1].reason, "BeginTime");
    }
}
