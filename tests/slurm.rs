//! `granjet submit --slurm`: the script quotes every path safely and refuses
//! bad options (no Slurm needed), and on a real one-node Slurm
//! (`scripts/slurm-local start`) a requeued task and a task stopped at its
//! time limit end with the products of a local `granjet run`.
//!
//! The Slurm test needs `SLURM_CONF` pointing at a running cluster. Without
//! one it says so and skips, unless `GRANJET_SLURM_TESTS=1` (set by
//! `.ci/run`), where a missing cluster is a failure.

mod common;

use serde_json::Value;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

fn granjet(args: &[&str], cwd: &Path) -> Output {
    Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .output()
        .unwrap()
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

const SMOKE: &str = include_str!("../campaigns/smoke.toml");

/// A campaign of one jet job of `grains` grains, until t = 300.
fn one_job(name: &str, mu_p: f64, dt_over_tc: f64) -> String {
    format!(
        r#"
name = "{name}"
[template.jet]
grains = 8000
[template.integrator]
dt_over_tc = {dt_over_tc:?}
[template.run]
t_end = 300.0
[template.output]
frame_interval = 20.0
checkpoint_interval = 10.0
[materials.soft]
tc = 0.1
e = 0.75
default_for = [{mu_p:?}]
[axes]
seeds = [1]
phi0 = [0.9]
mu_p = [{mu_p:?}]
dispersity = ["bi"]
"#
    )
}

#[test]
fn hostile_paths_stay_single_words_in_the_script() {
    let dir = tempfile::tempdir().unwrap();
    // A results directory and a campaign file whose names try to break out
    // of the quoting: the campaign's own name is restricted, paths are not.
    let evil = "it's $(touch PWNED) `touch PWNED2`; touch PWNED3 #";
    let results = dir.path().join(evil);
    let campaign = dir.path().join("c'$(touch PWNED4).toml");
    std::fs::write(&campaign, SMOKE).unwrap();
    let out = granjet(
        &[
            "submit",
            campaign.to_str().unwrap(),
            "--slurm",
            "--dry-run",
            "--results",
            results.to_str().unwrap(),
        ],
        dir.path(),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    assert!(!results.exists(), "a dry run writes nothing");
    let script = text(&out.stdout);
    assert!(script.contains("#SBATCH --signal=B:USR1@300"), "{script}");
    assert!(script.contains("#SBATCH --requeue"), "{script}");
    assert!(script.contains("\nexec "), "{script}");
    // Run the script's command line as the batch shell would: granjet gets
    // the paths back literally (it names the missing task list), and no
    // injected command ran.
    let path = dir.path().join("array.sh");
    std::fs::write(&path, &script).unwrap();
    let run = Command::new("bash")
        .arg(&path)
        .env("SLURM_ARRAY_JOB_ID", "1")
        .env("SLURM_ARRAY_TASK_ID", "0")
        .current_dir(dir.path())
        .output()
        .unwrap();
    let err = text(&run.stderr);
    assert!(!run.status.success());
    assert!(
        err.contains(&format!("{evil}/smoke/slurm/submit-0001/tasks.txt")),
        "{err}"
    );
    for f in ["PWNED", "PWNED2", "PWNED3", "PWNED4"] {
        assert!(!dir.path().join(f).exists(), "{f} was created: {script}");
    }
}

#[test]
fn bad_options_and_paths_are_refused_and_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("smoke.toml");
    std::fs::write(&c, SMOKE).unwrap();
    let cases: [(&[&str], &str); 6] = [
        (&["--time", "1:00\n#SBATCH --uid=0"], "--time"),
        (&["--partition", "a b"], "--partition"),
        (&["--mem", "lots"], "--mem"),
        (&["--max-running", "0"], "--max-running"),
        (&["--results", "quote\"d"], "cannot hold '\"'"),
        (&["--results", "100%"], "cannot hold '%'"),
    ];
    for (extra, want) in cases {
        let mut args = vec!["submit", "smoke.toml", "--slurm"];
        args.extend_from_slice(extra);
        let out = granjet(&args, dir.path());
        let err = text(&out.stderr);
        assert!(!out.status.success(), "{extra:?} accepted");
        assert!(err.contains(want), "{extra:?}: {err}");
    }
    let out = granjet(&["submit", "smoke.toml"], dir.path());
    assert!(text(&out.stderr).contains("add --slurm"));
    let left: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
    assert_eq!(left.len(), 1, "only the campaign file is there");
}

/// Whether a Slurm cluster answers; panics when one is required and missing.
fn slurm_available() -> bool {
    let required = std::env::var("GRANJET_SLURM_TESTS").is_ok_and(|v| v == "1");
    let ok = std::env::var("SLURM_CONF").is_ok()
        && Command::new("sinfo")
            .args(["-h", "-o", "%t"])
            .output()
            .is_ok_and(|o| o.status.success() && !o.stdout.is_empty());
    if !ok && required {
        panic!("GRANJET_SLURM_TESTS=1 but no Slurm answers: run `scripts/slurm-local start` and export SLURM_CONF");
    }
    if !ok {
        eprintln!(
            "skipped: no Slurm cluster (run `scripts/slurm-local start` and export SLURM_CONF)"
        );
    }
    ok
}

fn status(campaign: &Path, results: &Path, cwd: &Path) -> Vec<Value> {
    let out = granjet(
        &[
            "status",
            campaign.to_str().unwrap(),
            "--results",
            results.to_str().unwrap(),
            "--json",
        ],
        cwd,
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    serde_json::from_slice::<Value>(&out.stdout)
        .unwrap()
        .as_array()
        .unwrap()
        .clone()
}

fn logs(results: &Path, name: &str) -> String {
    let dir = results.join(name).join("slurm/logs");
    let mut all = String::new();
    for e in std::fs::read_dir(&dir).into_iter().flatten() {
        let p = e.unwrap().path();
        all.push_str(&format!("--- {}\n", p.display()));
        all.push_str(&std::fs::read_to_string(&p).unwrap_or_default());
    }
    all
}

fn job_dirs(results: &Path, name: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(results.join(name).join("jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

fn submit(campaign: &Path, results: &Path, cwd: &Path, extra: &[&str]) -> String {
    let mut args = vec![
        "submit",
        campaign.to_str().unwrap(),
        "--slurm",
        "--results",
        results.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let out = granjet(&args, cwd);
    let err = text(&out.stderr);
    assert!(out.status.success(), "{err}");
    err
}

#[test]
fn requeued_and_time_limited_tasks_give_the_products_of_a_local_run() {
    if !slurm_available() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let cwd = dir.path();
    let results = cwd.join("cluster");
    let camp = |name: &str, body: &str| {
        let p = cwd.join(format!("{name}.toml"));
        std::fs::write(&p, body).unwrap();
        p
    };
    // R: requeued by hand mid-way. L: a frictional job longer than a
    // one-minute limit whose USR1 comes 55 s before it, so it must
    // checkpoint and requeue itself. smoke: eight short jobs, four per task.
    // Their steps are short so that both take far longer than they must
    // however fast the host runs: L some 60 s of work on one core in a fast
    // spell (16 s at the default step), longer than the limit itself, since
    // Slurm may send the signal late.
    let r = camp("requeue", &one_job("requeue", 0.0, 0.01));
    let l = camp("limit", &one_job("limit", 0.2, 0.005));
    let smoke = camp("smoke", SMOKE);
    let said = submit(&r, &results, cwd, &[]);
    assert!(said.contains("submitted array job"), "{said}");
    submit(&l, &results, cwd, &["--time", "1", "--signal-margin", "55"]);
    submit(&smoke, &results, cwd, &["--batch", "4"]);

    // Submitting again while all are queued submits nothing.
    let again = submit(&smoke, &results, cwd, &[]);
    assert!(again.contains("nothing to submit"), "{again}");

    // Requeue R's task once it runs and has a checkpoint; its lock names
    // its Slurm job.
    let start = Instant::now();
    let r_dir = job_dirs_when_ready(&results, "requeue", start);
    let task = loop {
        let row = &status(&r, &results, cwd)[0];
        let has_ckpt = std::fs::read_dir(r_dir.join("checkpoints"))
            .map(|d| d.count() > 0)
            .unwrap_or(false);
        if row["slurm"]["state"] == "RUNNING" && has_ckpt && row["state"] != "done" {
            let lock = std::fs::read_to_string(r_dir.join("lock")).unwrap_or_default();
            assert!(lock.contains("slurm_job="), "lock: {lock}");
            break row["slurm"]["task"].as_str().unwrap().to_string();
        }
        assert!(
            row["state"] != "done",
            "R finished before it could be requeued"
        );
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "R never ran: {}",
            logs(&results, "requeue")
        );
        std::thread::sleep(Duration::from_millis(300));
    };
    let rq = Command::new("scontrol")
        .args(["requeue", &task])
        .output()
        .unwrap();
    assert!(
        rq.status.success(),
        "scontrol requeue: {}",
        text(&rq.stderr)
    );

    // Wait for all; on the way, status must show L requeued by itself.
    let mut saw_requeued = false;
    loop {
        let rows: Vec<Value> = [&r, &l, &smoke]
            .iter()
            .flat_map(|c| status(c, &results, cwd))
            .collect();
        saw_requeued |= rows
            .iter()
            .any(|x| x["slurm"]["restarts"].as_u64().is_some_and(|n| n > 0));
        if rows.iter().all(|x| x["state"] == "done") {
            break;
        }
        if let Some(f) = rows.iter().find(|x| x["state"] == "failed") {
            panic!("a job failed: {f}\n{}", logs(&results, "limit"));
        }
        assert!(
            start.elapsed() < Duration::from_secs(1500),
            "not done after 25 min: {rows:?}\n{}\n{}",
            logs(&results, "requeue"),
            logs(&results, "limit")
        );
        std::thread::sleep(Duration::from_secs(2));
    }
    let (lr, ll) = (logs(&results, "requeue"), logs(&results, "limit"));
    assert!(lr.contains("(restart 1)"), "R was not restarted:\n{lr}");
    assert!(
        ll.contains("time limit near"),
        "L never reached its limit:\n{ll}"
    );
    assert!(
        ll.contains("requeued task"),
        "L did not requeue itself:\n{ll}"
    );
    assert!(saw_requeued, "status never showed a requeued task");
    let after = submit(&smoke, &results, cwd, &[]);
    assert!(
        after.contains("nothing to submit") && after.contains("8 done"),
        "{after}"
    );

    // The same campaigns run here give the same products.
    let local = cwd.join("local");
    for c in [&r, &l, &smoke] {
        let out = granjet(
            &[
                "run",
                c.to_str().unwrap(),
                "--results",
                local.to_str().unwrap(),
                "--jobs",
                "2",
                "-q",
            ],
            cwd,
        );
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    for name in ["requeue", "limit", "smoke"] {
        let (a, b) = (job_dirs(&results, name), job_dirs(&local, name));
        assert_eq!(a.len(), b.len());
        for (x, y) in a.iter().zip(&b) {
            assert_eq!(x.file_name(), y.file_name());
            common::assert_same_frames(&x.join("frames.h5"), &y.join("frames.h5"));
            for f in ["telemetry.mcap", "job.toml"] {
                assert!(
                    std::fs::read(x.join(f)).unwrap() == std::fs::read(y.join(f)).unwrap(),
                    "{f} differs in {}",
                    x.display()
                );
            }
        }
    }
}

/// The job directory of a one-job campaign, once its task created it.
fn job_dirs_when_ready(results: &Path, name: &str, start: Instant) -> PathBuf {
    loop {
        if let Some(d) = std::fs::read_dir(results.join(name).join("jobs"))
            .ok()
            .and_then(|mut d| d.next())
        {
            return d.unwrap().path();
        }
        assert!(
            start.elapsed() < Duration::from_secs(600),
            "{name} never started: {}",
            logs(results, name)
        );
        std::thread::sleep(Duration::from_millis(200));
    }
}
