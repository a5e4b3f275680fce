//! Kill a campaign's run at any moment, and resume: SIGKILL to the whole
//! process group of `granjet run --jobs 2` at 20 moments drawn from a seeded
//! generator over the run's measured duration, and at named points (inside a
//! checkpoint's write, inside the join of the products, before `DONE`)
//! through the test-only `GRANJET_TEST_KILL_AT`; after every kill the run is
//! resumed, and the products equal an uninterrupted run's (frames by
//! `h5diff`, `telemetry.mcap` and `DONE` byte for byte). `granjet reduce`
//! killed between two of its outputs leaves the old outputs whole.
//!
//! A failure prints the seed; `GRANJET_KILL_SEED=<seed>` replays it.

mod common;

use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

/// Four small jobs, measured (for reduce), with checkpoints every 2 d/u0.
const CAMPAIGN: &str = r#"name = "tiny"
[template.jet]
grains = 160
r_jet = 3.0
[template.run]
t_end = 16.0
[template.output]
frame_interval = 4.0
checkpoint_interval = 2.0
[template.measure]
window = [8.0, 16.0]
interval = 0.5
[materials.soft]
tc = 0.1
e = 0.75
default_for = [0.0]
[axes]
seeds = [1, 2]
phi0 = [0.6, 0.9]
mu_p = [0.0]
"#;

/// Random kills of the run, each followed by a resume.
const KILLS: usize = 20;

/// SplitMix64: a seeded generator of its own, so that the kill moments
/// replay from the seed alone.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn unit(&mut self) -> f64 {
        (self.next() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn setup() -> (tempfile::TempDir, PathBuf) {
    let dir = tempfile::tempdir().unwrap();
    let c = dir.path().join("tiny.toml");
    std::fs::write(&c, CAMPAIGN).unwrap();
    (dir, c)
}

fn granjet(args: &[&str], cwd: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_granjet"));
    c.args(args)
        .current_dir(cwd)
        .env_remove("GRANJET_TEST_KILL_AT")
        .stdout(Stdio::null())
        .stderr(Stdio::null());
    c
}

/// `granjet run --jobs 2` into `results`, in a process group of its own (so
/// that a kill of the group takes every thread and child, as `timeout -s
/// KILL` or a batch system does).
fn run(cwd: &Path, results: &str, kill_at: Option<&str>) -> Command {
    let mut c = granjet(
        &[
            "run",
            "tiny.toml",
            "--jobs",
            "2",
            "--results",
            results,
            "--quiet",
        ],
        cwd,
    );
    c.process_group(0);
    if let Some(p) = kill_at {
        c.env("GRANJET_TEST_KILL_AT", p);
    }
    c
}

fn kill_group(child: &Child) {
    // SAFETY: kill(2) of the child's own process group (its pgid is its pid).
    unsafe {
        libc::kill(-(child.id() as i32), libc::SIGKILL);
    }
}

fn killed(s: ExitStatus) -> bool {
    s.signal() == Some(libc::SIGKILL)
}

fn job_dirs(results: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(results.join("tiny/jobs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v
}

/// Every job's products in `b` equal those in `a`: frames by h5diff,
/// telemetry and `DONE` byte for byte.
fn assert_same_products(a: &Path, b: &Path, what: &str) {
    let (da, db) = (job_dirs(a), job_dirs(b));
    assert_eq!(da.len(), 4, "{what}");
    let names = |v: &[PathBuf]| -> Vec<_> {
        v.iter()
            .map(|p| p.file_name().unwrap().to_owned())
            .collect()
    };
    assert_eq!(names(&da), names(&db), "{what}");
    for (x, y) in da.iter().zip(&db) {
        common::assert_same_frames(&x.join("frames.h5"), &y.join("frames.h5"));
        for f in ["telemetry.mcap", "DONE"] {
            assert!(
                std::fs::read(x.join(f)).unwrap() == std::fs::read(y.join(f)).unwrap(),
                "{what}: {f} of {} differs",
                y.display()
            );
        }
    }
}

fn finish(cwd: &Path, results: &str) {
    let s = run(cwd, results, None).status().unwrap();
    assert_eq!(s.code(), Some(0), "the resumed run finishes: {s}");
}

/// The uninterrupted run, and how long it took.
fn reference(cwd: &Path) -> (PathBuf, Duration) {
    let began = Instant::now();
    finish(cwd, "reference");
    (cwd.join("reference"), began.elapsed())
}

#[test]
fn sigkill_of_the_process_group_at_random_moments_then_resume() {
    let (dir, _) = setup();
    let d = dir.path();
    let (reference, took) = reference(d);
    let seed = std::env::var("GRANJET_KILL_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| {
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .unwrap()
                .as_nanos() as u64
        });
    eprintln!(
        "kill seed {seed} (GRANJET_KILL_SEED={seed} replays it); an uninterrupted run took {took:?}"
    );
    let mut rng = SplitMix(seed);
    let (mut landed, mut lives, mut runs) = (0, 0, 0);
    while landed < KILLS {
        // A moment anywhere in a run's duration: a resumed run has less to
        // do, so the later moments of a life fall after its end, and it
        // finishes; the next life starts afresh.
        let at = took.mul_f64(rng.unit());
        let results = format!("killed-{lives}");
        let mut child = run(d, &results, None).spawn().unwrap();
        runs += 1;
        let began = Instant::now();
        let status = loop {
            if let Some(s) = child.try_wait().unwrap() {
                break s;
            }
            if began.elapsed() >= at {
                kill_group(&child);
                break child.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(1));
        };
        if killed(status) {
            landed += 1;
            continue;
        }
        assert_eq!(
            status.code(),
            Some(0),
            "seed {seed}, run {runs}: a run that was not killed finishes"
        );
        assert_same_products(
            &reference,
            &d.join(&results),
            &format!("seed {seed}, life {lives}"),
        );
        std::fs::remove_dir_all(d.join(&results)).unwrap();
        lives += 1;
    }
    let results = format!("killed-{lives}");
    if d.join(&results).exists() {
        finish(d, &results);
        assert_same_products(
            &reference,
            &d.join(&results),
            &format!("seed {seed}, last life"),
        );
    }
    eprintln!(
        "{landed} kills landed in {runs} runs over {} lives",
        lives + 1
    );
}

#[test]
fn sigkill_at_named_points_then_resume() {
    let (dir, _) = setup();
    let d = dir.path();
    let (reference, _) = reference(d);
    // One after the other on the same results: each run dies at its point,
    // the next resumes from what it left.
    for point in ["checkpoint", "checkpoint:3", "join", "done", "join:2"] {
        let s = run(d, "named", Some(point)).status().unwrap();
        assert!(killed(s), "{point}: the run reaches its kill point ({s})");
        let jobs = d.join("named/tiny/jobs");
        if point.starts_with("checkpoint") {
            // A checkpoint's temp file is all the kill left of it.
            let temps = job_dirs(&d.join("named"))
                .iter()
                .flat_map(|j| {
                    std::fs::read_dir(j.join("checkpoints"))
                        .into_iter()
                        .flatten()
                })
                .filter(|e| {
                    e.as_ref()
                        .unwrap()
                        .file_name()
                        .to_string_lossy()
                        .ends_with(".tmp")
                })
                .count();
            assert!(temps >= 1, "{point}: a checkpoint was cut short");
        } else {
            assert!(jobs.exists());
        }
    }
    finish(d, "named");
    assert_same_products(&reference, &d.join("named"), "named points");
}

fn outputs(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut v: Vec<(String, Vec<u8>)> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect();
    v.sort();
    v
}

fn reduce(d: &Path, kill: bool) -> ExitStatus {
    let mut c = granjet(&["reduce", "tiny.toml", "--results", "reference"], d);
    if kill {
        c.env("GRANJET_TEST_KILL_AT", "reduce");
    }
    c.status().unwrap()
}

#[test]
fn a_killed_reduce_leaves_the_old_outputs_or_the_new_never_a_mix() {
    let (dir, _) = setup();
    let d = dir.path();
    let (reference, _) = reference(d);
    let out = reference.join("tiny/reduce");
    // Killed the first time: no outputs at all, not some of them.
    assert!(killed(reduce(d, true)));
    assert!(!out.exists(), "a killed first reduce leaves no reduce/");
    // The old outputs: with one job left out (its directory and its archive entry).
    let jobs = job_dirs(&reference);
    let id = jobs[0].file_name().unwrap().to_string_lossy().into_owned();
    let entry = reference
        .join("archive")
        .join(&id[..2])
        .join(format!("{id}.gja"));
    assert!(entry.is_file(), "{} missing", entry.display());
    let (aside, entry_aside) = (d.join("aside"), d.join("aside.gja"));
    std::fs::rename(&jobs[0], &aside).unwrap();
    std::fs::rename(&entry, &entry_aside).unwrap();
    assert!(reduce(d, false).success());
    let old = outputs(&out);
    assert_eq!(old.len(), 14);
    std::fs::rename(&aside, &jobs[0]).unwrap();
    std::fs::rename(&entry_aside, &entry).unwrap();
    // Killed between writing two of the new outputs: the old ones, whole.
    assert!(killed(reduce(d, true)));
    assert!(outputs(&out) == old, "a killed reduce changed reduce/");
    // The new outputs, whole, and nothing left of the killed run.
    assert!(reduce(d, false).success());
    let new = outputs(&out);
    assert_eq!(new.len(), 14);
    assert!(new != old, "the job left out makes a difference");
    let meshes =
        |v: &[(String, Vec<u8>)]| v.iter().find(|f| f.0 == "meshes.csv").unwrap().1.clone();
    assert!(meshes(&new) != meshes(&old));
    let left: Vec<String> = std::fs::read_dir(reference.join("tiny"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.'))
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
    // And again from the new ones.
    assert!(killed(reduce(d, true)));
    assert!(outputs(&out) == new);
}
