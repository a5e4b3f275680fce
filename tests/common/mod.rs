//! Helpers shared by the integration tests: scenes from inline grain lists.
#![allow(dead_code)]

use granjet::dem::system::System;
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use std::path::{Path, PathBuf};

/// A temporary directory holding a job file and its grain list.
pub struct Case {
    pub dir: tempfile::TempDir,
}

impl Case {
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

/// Write `grains.jsonl` and `job.toml` (with `[scene.grains] file = "grains.jsonl"`
/// prepended to `job_rest`) and build the scene.
pub fn grain_scene(grains_jsonl: &str, job_rest: &str) -> (Case, Scene) {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("grains.jsonl"), grains_jsonl).unwrap();
    let job = format!("[scene.grains]\nfile = \"grains.jsonl\"\n{job_rest}");
    let job_path = dir.path().join("job.toml");
    std::fs::write(&job_path, job).unwrap();
    let spec = JobSpec::load(&job_path).unwrap();
    let scene = Scene::build(&spec, &job_path).unwrap();
    (Case { dir }, scene)
}

/// One grain line.
#[allow(clippy::too_many_arguments)]
pub fn grain(id: u64, x: f64, y: f64, vx: f64, vy: f64, d: f64, m: f64, kind: &str) -> String {
    format!(
        "{{\"grain\": {{\"id\": {id}, \"x\": {x:e}, \"y\": {y:e}, \"vx\": {vx:e}, \"vy\": {vy:e}, \"diameter\": {d}, \"mass\": {m}, \"kind\": \"{kind}\"}}}}\n"
    )
}

/// Position, velocity and angular velocity of the grain with stable id `id`.
pub fn state(sys: &mut System, id: u32) -> (granjet::math::V2, granjet::math::V2, f64) {
    let k = sys.index_of(id).expect("grain present");
    let g = &sys.grains;
    (g.pos[k], g.vel[k], g.omega[k])
}

/// Assert two `frames.h5` files hold the same data by `h5diff -c`. h5diff
/// exits 0 on objects it cannot compare (e.g. of other shapes), so only empty
/// datasets may be among those.
pub fn assert_same_frames(a: &Path, b: &Path) {
    let h = std::process::Command::new("h5diff")
        .arg("-c")
        .arg(a)
        .arg(b)
        .output()
        .expect("h5diff (Debian hdf5-tools) runs");
    let report = String::from_utf8_lossy(&h.stdout);
    assert!(h.status.success(), "{} differs: {report}", a.display());
    for line in report.lines().filter(|l| l.contains("Not comparable")) {
        assert!(
            line.ends_with("is an empty dataset"),
            "{} differs: {line}",
            a.display()
        );
    }
}
pub mod ab2;
pub mod collision;
pub mod scan;

/// Median of a non-empty list.
pub fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    let n = s.len();
    if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// (min, median, max) of `v`.
pub fn spread(v: &[f64]) -> (f64, f64, f64) {
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (min, median(v), max)
}
