//! Interrupt a job at any moment — SIGKILL, SIGINT, a damaged checkpoint —
//! and resume: the products equal those of an uninterrupted run, byte for
//! byte (telemetry, final checkpoint) and by h5diff (frames).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

const JOB: &str = r#"
seed = 2
[scene.jet]
phi0 = 0.8
grains = 600
r_jet = 5.0
[material]
tc = 0.1
e = 0.75
mu_p = 0.2
[run]
t_end = 40.0
[output]
frame_interval = 4.0
checkpoint_interval = 3.0
"#;

fn granjet(job: &Path, out: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_granjet"));
    c.arg("job").arg(job).arg("--out").arg(out).arg("--quiet");
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

fn last_checkpoint(dir: &Path) -> PathBuf {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("checkpoints"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    v.sort();
    v.pop().unwrap()
}

fn assert_same_products(a: &Path, b: &Path) {
    common::assert_same_frames(&a.join("frames.h5"), &b.join("frames.h5"));
    let ta = std::fs::read(a.join("telemetry.mcap")).unwrap();
    let tb = std::fs::read(b.join("telemetry.mcap")).unwrap();
    assert!(ta == tb, "telemetry differs");
    let ca = std::fs::read(last_checkpoint(a)).unwrap();
    let cb = std::fs::read(last_checkpoint(b)).unwrap();
    assert!(ca == cb, "final checkpoints differ");
    assert!(b.join("DONE").exists());
}

fn reference(dir: &Path) -> (PathBuf, PathBuf) {
    let job = dir.join("job.toml");
    std::fs::write(&job, JOB).unwrap();
    let out = dir.join("reference");
    let o = granjet(&job, &out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    (job, out)
}

#[test]
fn sigkill_at_seeded_moments_then_resume() {
    let dir = tempfile::tempdir().unwrap();
    let (job, reference) = reference(dir.path());
    let out = dir.path().join("killed");
    // Kill after these many milliseconds, again and again, then let it finish.
    let mut kills = 0;
    for ms in [60u64, 90, 40, 130, 70, 110, 50] {
        let mut child = granjet(&job, &out).spawn().unwrap();
        std::thread::sleep(Duration::from_millis(ms));
        let _ = child.kill(); // SIGKILL
        let status = child.wait().unwrap();
        if !status.success() {
            kills += 1;
        }
        if out.join("DONE").exists() {
            break;
        }
    }
    let o = granjet(&job, &out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(kills >= 2, "the kills must land mid-run ({kills})");
    assert_same_products(&reference, &out);
}

#[test]
fn sigint_checkpoints_and_says_how_to_resume() {
    let dir = tempfile::tempdir().unwrap();
    let (job, reference) = reference(dir.path());
    let out = dir.path().join("interrupted");
    let child = granjet(&job, &out).spawn().unwrap();
    // The signal must find the handler in place, however slowly the process
    // starts on a loaded machine: it is installed before the run makes
    // `segments/`.
    let began = std::time::Instant::now();
    while !out.join("segments").exists() {
        assert!(
            began.elapsed() < Duration::from_secs(120),
            "the job never started"
        );
        std::thread::sleep(Duration::from_millis(2));
    }
    std::thread::sleep(Duration::from_millis(100));
    let _ = Command::new("kill")
        .arg("-INT")
        .arg(child.id().to_string())
        .status();
    let o = child.wait_with_output().unwrap();
    if !out.join("DONE").exists() {
        assert!(!o.status.success());
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            err.contains("interrupted") && err.contains("again to resume"),
            "{err}"
        );
    }
    let o = granjet(&job, &out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_same_products(&reference, &out);
}

#[test]
fn damaged_newest_checkpoint_falls_back_to_the_previous() {
    for damage in ["truncate", "flip"] {
        let dir = tempfile::tempdir().unwrap();
        let (job, reference) = reference(dir.path());
        let out = dir.path().join("damaged");
        // Stop the job mid-run (SIGINT: it checkpoints), with at least two
        // checkpoints written, then damage the newest one.
        let mut wait = 250;
        loop {
            let child = granjet(&job, &out).spawn().unwrap();
            std::thread::sleep(Duration::from_millis(wait));
            let _ = Command::new("kill")
                .arg("-INT")
                .arg(child.id().to_string())
                .status();
            child.wait_with_output().unwrap();
            let n = std::fs::read_dir(out.join("checkpoints")).map_or(0, |d| d.count());
            if out.join("DONE").exists() {
                std::fs::remove_dir_all(&out).unwrap();
                wait /= 2;
                assert!(wait > 5, "the job always finished before the signal");
            } else if n >= 2 {
                break;
            }
        }
        let newest = last_checkpoint(&out);
        let mut bytes = std::fs::read(&newest).unwrap();
        if damage == "truncate" {
            bytes.truncate(bytes.len() / 2);
        } else {
            let k = bytes.len() / 3;
            bytes[k] ^= 0x10;
        }
        std::fs::write(&newest, bytes).unwrap();
        let o = granjet(&job, &out).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let err = String::from_utf8_lossy(&o.stderr);
        let name = newest.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            err.contains("damaged") && err.contains(&name),
            "{damage}: {err}"
        );
        assert_same_products(&reference, &out);
    }
}

#[test]
fn a_finished_directory_of_another_job_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let (_, reference) = reference(dir.path());
    let other = dir.path().join("other.toml");
    std::fs::write(&other, JOB.replace("seed = 2", "seed = 3")).unwrap();
    let o = granjet(&other, &reference).output().unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("finished run of another job"), "{err}");
    // The same job again is a no-op.
    let job = dir.path().join("job.toml");
    assert!(granjet(&job, &reference).output().unwrap().status.success());
}
