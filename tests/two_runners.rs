//! Two `granjet run` processes on one campaign at once finish every job
//! exactly once, with the products of a single run, also when every job
//! starts with a stale lock that both find at once; and the exit status says
//! whether the campaign is done: 4 (and the job named) while a live process
//! elsewhere holds a job, 3 when a job failed, 0 once every job is done.

mod common;

use granjet::engine::lock::{boot_id, host, Holder, ProcStat};
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

const CAMPAIGN: &str = r#"name = "tiny"
[template.jet]
grains = 160
r_jet = 3.0
[template.run]
t_end = 12.0
[template.output]
frame_interval = 4.0
checkpoint_interval = 2.0
[materials.soft]
tc = 0.1
e = 0.75
default_for = [0.0, 0.4]
[axes]
seeds = [1, 2]
phi0 = [0.7]
mu_p = [0.0, 0.4]
"#;

fn setup() -> (tempfile::TempDir, Vec<String>) {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("tiny.toml");
    std::fs::write(&c, CAMPAIGN).unwrap();
    let ids = granjet::campaign::Campaign::load(&c)
        .unwrap()
        .jobs
        .iter()
        .map(|j| j.id.clone())
        .collect();
    (dir, ids)
}

fn granjet(args: &[&str], cwd: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_granjet"));
    c.args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn run(cwd: &Path, results: &str, jobs: &str) -> Command {
    granjet(
        &["run", "tiny.toml", "--jobs", jobs, "--results", results],
        cwd,
    )
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn job_dir(cwd: &Path, results: &str, id: &str) -> PathBuf {
    cwd.join(results).join("tiny/jobs").join(id)
}

/// How many times each job started, by its log.
fn starts(dir: &Path) -> usize {
    std::fs::read_to_string(dir.join("log.txt"))
        .unwrap_or_default()
        .lines()
        .filter(|l| l.starts_with("started by "))
        .count()
}

fn assert_same_products(a: &Path, b: &Path) {
    common::assert_same_frames(&a.join("frames.h5"), &b.join("frames.h5"));
    for f in ["telemetry.mcap", "DONE", "job.toml"] {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{f} of {} differs",
            b.display()
        );
    }
}

/// A lock naming a process that has ended (reaped: its pid is free), with
/// that process's boot id and start time, as a runner killed with SIGKILL
/// leaves it.
fn dead_lock() -> String {
    let mut child = Command::new("sleep").arg("30").spawn().unwrap();
    let start = ProcStat::of(child.id()).unwrap().start_time;
    let pid = child.id();
    child.kill().unwrap();
    child.wait().unwrap();
    Holder {
        host: host(),
        pid,
        slurm_job: None,
        boot_id: boot_id(),
        start_time: Some(start),
    }
    .to_text("dead")
}

fn two_at_once(d: &Path, ids: &[String], results: &str, reference: &str) {
    let a = run(d, results, "2").spawn().unwrap();
    let b = run(d, results, "2").spawn().unwrap();
    for o in [a.wait_with_output().unwrap(), b.wait_with_output().unwrap()] {
        // Done, or "running elsewhere": the other runner held a job at the end.
        assert!(
            matches!(o.status.code(), Some(0) | Some(4)),
            "{:?}: {}",
            o.status,
            stderr(&o)
        );
    }
    for id in ids {
        let dir = job_dir(d, results, id);
        assert_eq!(starts(&dir), 1, "job {id} started once: {}", dir.display());
        assert_same_products(&job_dir(d, reference, id), &dir);
    }
    // Now done: a third run exits 0 and starts nothing.
    let o = run(d, results, "2").output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("4 done, 0 interrupted, 0 running elsewhere, 0 failed"),
        "{}",
        stderr(&o)
    );
    for id in ids {
        assert_eq!(starts(&job_dir(d, results, id)), 1);
    }
}

#[test]
fn two_runners_at_once_run_every_job_exactly_once() {
    let (dir, ids) = setup();
    let d = dir.path();
    let o = run(d, "single", "1").output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    two_at_once(d, &ids, "two", "single");
    // Every job with a stale lock of a killed runner, found by both at once.
    for id in &ids {
        let j = job_dir(d, "stale", id);
        std::fs::create_dir_all(&j).unwrap();
        std::fs::write(j.join("lock"), dead_lock()).unwrap();
    }
    two_at_once(d, &ids, "stale", "single");
}

#[test]
fn a_job_held_by_a_live_process_elsewhere_exits_4_and_names_it() {
    let (dir, ids) = setup();
    let d = dir.path();
    // A live process holds the first job: its true pid, start time and boot id.
    let mut holder = Command::new("sleep").arg("120").spawn().unwrap();
    let held = &ids[0];
    let j = job_dir(d, "results", held);
    std::fs::create_dir_all(&j).unwrap();
    let h = Holder {
        host: host(),
        pid: holder.id(),
        slurm_job: None,
        boot_id: boot_id(),
        start_time: Some(ProcStat::of(holder.id()).unwrap().start_time),
    };
    std::fs::write(j.join("lock"), h.to_text("elsewhere")).unwrap();
    let o = run(d, "results", "2").output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(4), "{err}");
    assert!(
        err.contains("3 done, 0 interrupted, 1 running elsewhere, 0 failed"),
        "{err}"
    );
    assert!(
        err.contains(&format!(
            "running elsewhere: job {held} (lock held by {})",
            h.describe()
        )),
        "{err}"
    );
    assert!(
        err.contains("not done: 1 jobs are running elsewhere"),
        "{err}"
    );
    // A Slurm task whose job runs elsewhere has not failed: 0.
    let sub = d.join("submission");
    std::fs::create_dir_all(&sub).unwrap();
    std::fs::write(sub.join("tasks.txt"), format!("{held}\n")).unwrap();
    let o = granjet(
        &[
            "slurm-task",
            "tiny.toml",
            "--submission",
            sub.to_str().unwrap(),
            "--index",
            "0",
        ],
        d,
    )
    .env_remove("SLURM_JOB_ID")
    .output()
    .unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("1 jobs are running elsewhere"),
        "{}",
        stderr(&o)
    );
    // The holder ends: its lock is stale, and the next run finishes the campaign.
    holder.kill().unwrap();
    holder.wait().unwrap();
    let o = run(d, "results", "2").output().unwrap();
    assert_eq!(o.status.code(), Some(0), "{}", stderr(&o));
    assert!(stderr(&o).contains("4 done, 0 interrupted, 0 running elsewhere, 0 failed"));
}

#[test]
fn a_failed_job_exits_3_and_the_statuses_are_in_the_help() {
    let (dir, ids) = setup();
    let d = dir.path();
    // The first job's directory cannot be made: a file stands in its place.
    let j = job_dir(d, "results", &ids[0]);
    std::fs::create_dir_all(j.parent().unwrap()).unwrap();
    std::fs::write(&j, "not a directory").unwrap();
    let o = run(d, "results", "2").output().unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert!(
        err.contains("3 done, 0 interrupted, 0 running elsewhere, 1 failed"),
        "{err}"
    );
    assert!(err.contains(&format!("failed: job {}", ids[0])), "{err}");
    let o = granjet(&["run", "--help"], d).output().unwrap();
    let help = String::from_utf8_lossy(&o.stdout);
    for line in [
        "0  every job of the campaign is done",
        "3  some jobs failed",
        "4  none failed, but some are still running elsewhere",
        "5  stopped by a signal after checkpointing",
    ] {
        assert!(help.contains(line), "{help}");
    }
}
