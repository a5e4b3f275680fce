//! `granjet run` on a small campaign: `--jobs 1` and `--jobs 2` give the same
//! products; a SIGKILLed run resumes to the same products; `status` reads
//! the state from the job directories.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const CAMPAIGN: &str = r#"
name = "tiny"
[template.jet]
grains = 250
r_jet = 4.0
[template.run]
t_end = 24.0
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

fn granjet(args: &[&str], cwd: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_granjet"));
    c.args(args)
        .current_dir(cwd)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    c
}

fn job_dirs(results: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(results.join("tiny/jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

fn newest(dir: &Path) -> Vec<u8> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    std::fs::read(v.pop().unwrap()).unwrap()
}

fn assert_same(a: &Path, b: &Path) {
    let (da, db) = (job_dirs(a), job_dirs(b));
    assert_eq!(da.len(), 4);
    assert_eq!(
        da.iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect::<Vec<_>>(),
        db.iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect::<Vec<_>>()
    );
    for (x, y) in da.iter().zip(&db) {
        common::assert_same_frames(&x.join("frames.h5"), &y.join("frames.h5"));
        assert!(
            std::fs::read(x.join("telemetry.mcap")).unwrap()
                == std::fs::read(y.join("telemetry.mcap")).unwrap()
        );
        assert!(
            newest(x) == newest(y),
            "final checkpoints differ: {}",
            x.display()
        );
        assert!(
            std::fs::read(x.join("job.toml")).unwrap()
                == std::fs::read(y.join("job.toml")).unwrap()
        );
    }
}

#[test]
fn jobs_1_and_2_and_a_killed_run_give_the_same_products() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("tiny.toml");
    std::fs::write(&c, CAMPAIGN).unwrap();
    let c = c.to_str().unwrap();
    let run = |results: &str, jobs: &str| {
        let o = granjet(
            &["run", c, "--jobs", jobs, "--results", results, "--quiet"],
            dir.path(),
        )
        .output()
        .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    run("one", "1");
    run("two", "2");
    assert_same(&dir.path().join("one"), &dir.path().join("two"));

    // Kill -9 at a few moments, then finish.
    let mut kills = 0;
    for ms in [150u64, 250, 200] {
        let mut child = granjet(
            &["run", c, "--jobs", "2", "--results", "killed", "--quiet"],
            dir.path(),
        )
        .spawn()
        .unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = child.kill();
        if !child.wait().unwrap().success() {
            kills += 1;
        }
    }
    assert!(kills > 0);
    let o = granjet(&["status", c, "--results", "killed", "--json"], dir.path())
        .output()
        .unwrap();
    let rows: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(rows.as_array().unwrap().len(), 4);
    run("killed", "2");
    assert_same(&dir.path().join("one"), &dir.path().join("killed"));
    let o = granjet(&["status", c, "--results", "killed"], dir.path())
        .output()
        .unwrap();
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("4 jobs: 4 done"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
}

#[test]
fn a_refused_campaign_creates_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("bad.toml");
    std::fs::write(&c, CAMPAIGN.replace("phi0 = [0.7]", "phi0 = [0.7, 0.7]")).unwrap();
    let o = granjet(&["run", c.to_str().unwrap()], dir.path())
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("axes.phi0"));
    assert!(
        !dir.path().join("results").exists(),
        "nothing may be written"
    );
}

#[test]
fn plan_estimates_the_wall_time_of_jobs_run_at_once() {
    use granjet::engine::cost::{human, makespan, JobCost};
    let dir = tempfile::tempdir().unwrap();
    // Three jobs of 520 000 grains (estimated, not run), two of them frictional.
    let c = dir.path().join("big.toml");
    let text = CAMPAIGN
        .replace(
            "grains = 250\nr_jet = 4.0",
            "grains = 520000\nr_jet = 130.0",
        )
        .replace("seeds = [1, 2]", "seeds = [1]")
        .replace("mu_p = [0.0, 0.4]", "mu_p = [0.0, 0.4, 0.8]")
        .replace("default_for = [0.0, 0.4]", "default_for = [0.0, 0.4, 0.8]");
    std::fs::write(&c, text).unwrap();
    let costs: Vec<JobCost> = granjet::campaign::Campaign::load(&c)
        .unwrap()
        .jobs
        .iter()
        .map(|j| JobCost::estimate(&j.spec))
        .collect();
    assert_eq!(costs.len(), 3);
    let plan = |args: &[&str]| {
        let mut a = vec!["plan", "big.toml"];
        a.extend_from_slice(args);
        let o = granjet(&a, dir.path()).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8(o.stdout).unwrap()
    };
    let serial: f64 = costs.iter().map(JobCost::seconds).sum();
    let out = plan(&[]);
    assert!(
        out.contains(&format!("total: {} on one core", human(serial))),
        "{out}"
    );
    assert!(
        out.contains(&format!(
            "with --jobs 1 --threads 1: {} of wall time on 1 core ",
            human(serial)
        )),
        "{out}"
    );
    // Two at a time: the frictionless job and the first frictional one, then
    // the second frictional one on the worker that frees first.
    let two = makespan(costs.iter().map(JobCost::seconds), 2);
    assert!(two < serial && two > serial / 2.0);
    let out = plan(&["--jobs", "2"]);
    assert!(
        out.contains(&format!(
            "with --jobs 2 --threads 1: {} of wall time on 2 cores",
            human(two)
        )),
        "{out}"
    );
    // Two threads: every job is above 512k grains, 1.2x.
    let threaded = makespan(costs.iter().map(|k| k.seconds() / 1.2), 2);
    let out = plan(&["--jobs", "2", "--threads", "2"]);
    assert!(
        out.contains(&format!("{} of wall time on 4 cores", human(threaded))),
        "{out}"
    );
    assert!(out.contains("threads speed up 3 of the 3 jobs"), "{out}");
    // More threads than any machine has cores: said.
    let out = plan(&["--jobs", "300", "--threads", "300"]);
    assert!(
        out.contains("note: this machine has") && out.contains("for the 90000 threads"),
        "{out}"
    );
}
