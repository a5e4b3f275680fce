//! `granjet job` end to end on a small jet: the HDF5 file's H5MD structure
//! and contents, and a refused job that writes nothing.

mod common;

use granjet::engine::pool::PARALLEL_MIN_ACTIVE_VAR;
use sha2::{Digest, Sha256};
use std::path::Path;
use std::process::Command;

fn granjet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granjet"))
}

/// Write `text` as `dir/name` and run `granjet job` on it with `--out dir/out`.
fn run_job(dir: &Path, name: &str, text: &str) -> (std::process::Output, std::path::PathBuf) {
    let job = dir.join(name);
    std::fs::write(&job, text).unwrap();
    let out = dir.join("out");
    let o = granjet()
        .arg("job")
        .arg(&job)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    (o, out)
}

const SMALL: &str = r#"
name = "tiny"
seed = 3
[scene.jet]
phi0 = 0.7
grains = 300
r_jet = 4.0
# A tight box so that grains leave during the run.
exit_box = { x_min = -5.0, x_max = 200.0, y_abs_max = 12.0 }
[material]
tc = 0.1
e = 0.75
[run]
t_end = 30.0
[output]
frame_interval = 10.0
"#;

fn attr_str(a: &hdf5::Attribute) -> String {
    if let Ok(s) = a.read_scalar::<hdf5::types::VarLenUnicode>() {
        return s.as_str().to_string();
    }
    if let Ok(s) = a.read_scalar::<hdf5::types::FixedAscii<256>>() {
        return s.as_str().to_string();
    }
    a.read_scalar::<hdf5::types::FixedUnicode<256>>()
        .map(|s| s.as_str().to_string())
        .unwrap_or_default()
}

#[test]
fn job_writes_h5md_frames() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = run_job(dir.path(), "tiny.toml", SMALL);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let f = hdf5::File::open(out.join("frames.h5")).unwrap();
    let v: Vec<i32> = f
        .group("h5md")
        .unwrap()
        .attr("version")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(v, vec![1, 1]);
    assert_eq!(
        attr_str(&f.group("h5md/creator").unwrap().attr("name").unwrap()),
        "granjet"
    );
    let bx = f.group("particles/jet/box").unwrap();
    assert_eq!(
        bx.attr("dimension").unwrap().read_scalar::<i32>().unwrap(),
        2
    );

    // Frames at t = −0.5 (start), 0, 10, 20, 30.
    let time: Vec<f64> = f
        .dataset("particles/jet/position/time")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(time, vec![-0.5, 0.0, 10.0, 20.0, 30.0]);
    let step: Vec<i64> = f
        .dataset("particles/jet/position/step")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(step, vec![0, 250, 5250, 10250, 15250]);
    let pos = f.dataset("particles/jet/position/value").unwrap();
    assert_eq!(pos.shape(), vec![5, 300, 2]);
    let p: Vec<f32> = pos.read_raw().unwrap();
    let ids: Vec<i64> = f
        .dataset("particles/jet/id/value")
        .unwrap()
        .read_raw()
        .unwrap();
    let vel: Vec<f32> = f
        .dataset("particles/jet/velocity/value")
        .unwrap()
        .read_raw()
        .unwrap();

    // The first frame: every slot filled, slot = id, velocity exactly (−1, 0).
    assert!((0..300).all(|s| ids[s] == s as i64));
    assert!((0..300).all(|s| vel[2 * s] == -1.0 && vel[2 * s + 1] == 0.0));
    // Grains left the box: their slots hold id −1 and NaN, all others finite and inside.
    let last = 4 * 300;
    let gone: Vec<usize> = (0..300).filter(|&s| ids[last + s] == -1).collect();
    assert!(!gone.is_empty(), "the tight box deletes grains");
    for s in 0..300 {
        let (x, y) = (p[2 * (last + s)], p[2 * (last + s) + 1]);
        if ids[last + s] == -1 {
            assert!(x.is_nan() && y.is_nan());
        } else {
            assert!(x.is_finite() && y.abs() <= 12.0 && x >= -5.0);
        }
    }
    // The jet has spread over the target: grains wider than the jet's half-width 4.
    let spread = (0..300)
        .filter(|&s| ids[last + s] >= 0 && p[2 * (last + s) + 1].abs() > 4.5)
        .count();
    assert!(spread > 20, "only {spread} grains beyond the jet's width");

    // Species and sizes: half large (d = 1), half small (0.8).
    let sp: Vec<i32> = f
        .dataset("particles/jet/species")
        .unwrap()
        .read_raw()
        .unwrap();
    assert_eq!(sp.iter().filter(|&&s| s == 0).count(), 150);
    let d: Vec<f64> = f
        .dataset("particles/jet/diameter")
        .unwrap()
        .read_raw()
        .unwrap();
    assert!(sp
        .iter()
        .zip(&d)
        .all(|(&s, &d)| d == if s == 0 { 1.0 } else { 0.8 }));
    // The wall group: 2·2.2·4 + 1 = 18.6 → 19 grains at x ≈ −0.5.
    assert_eq!(
        f.dataset("particles/wall/position/value").unwrap().shape(),
        vec![5, 19, 2]
    );

    // Exit records: one row per deleted grain, with its ejecta angle.
    let exits = f.dataset("observables/exits").unwrap();
    assert_eq!(exits.shape(), vec![gone.len(), 7]);
    let rows: Vec<f64> = exits.read_raw().unwrap();
    for r in rows.chunks(7) {
        assert!((r[6] - r[5].atan2(r[4])).abs() < 1e-12);
        assert!(r[3].abs() > 12.0 || r[2] < -5.0);
    }

    // Parameters: the resolved job, the seed and the versions.
    let params = f.group("parameters").unwrap();
    assert_eq!(
        params.attr("seed").unwrap().read_scalar::<i64>().unwrap(),
        3
    );
    assert_eq!(
        params
            .attr("physics_version")
            .unwrap()
            .read_scalar::<i64>()
            .unwrap(),
        granjet::PHYSICS_VERSION as i64
    );
    assert!(attr_str(&params.attr("job").unwrap()).contains("\"phi0\":0.7"));
    assert!(!attr_str(&params.attr("engine_version").unwrap()).is_empty());
    // Provenance: the job id is DONE's, and the lock hash is what `sha256sum Cargo.lock`
    // prints (computed here independently of the build script).
    let done: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("DONE")).unwrap()).unwrap();
    assert_eq!(
        attr_str(&params.attr("job_id").unwrap()),
        done["job_id"].as_str().unwrap()
    );
    let lock = std::fs::read(Path::new(env!("CARGO_MANIFEST_DIR")).join("Cargo.lock")).unwrap();
    let hex: String = Sha256::digest(&lock)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    assert_eq!(
        attr_str(&params.attr("cargo_lock_hash").unwrap()),
        format!("sha256:{hex}")
    );
    // The telemetry's `granjet` Metadata record names the same job and lock.
    let tel = std::fs::read(out.join("telemetry.mcap")).unwrap();
    let summary = mcap::Summary::read(&tel).unwrap().unwrap();
    let index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == "granjet")
        .expect("a granjet metadata record");
    let meta = mcap::read::metadata(&tel, index).unwrap().metadata;
    assert_eq!(meta["job_id"], done["job_id"].as_str().unwrap());
    assert_eq!(meta["cargo_lock_sha256"], format!("sha256:{hex}"));
    assert_eq!(
        meta["physics_version"],
        granjet::PHYSICS_VERSION.to_string()
    );
    let job: serde_json::Value = serde_json::from_str(&meta["job"]).unwrap();
    assert_eq!(job["seed"], 3);
}

#[test]
fn refused_job_writes_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = run_job(
        dir.path(),
        "bad.toml",
        &SMALL.replace("phi0 = 0.7", "phi0 = 1.7"),
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("bad.toml") && err.contains("scene.jet.phi0"),
        "{err}"
    );
    assert!(!out.exists(), "nothing may be written for a refused job");
}

#[test]
fn unhealthy_job_stops_with_a_clear_error() {
    // A very soft material: grains arriving at u0 overlap far beyond the bound.
    let dir = tempfile::tempdir().unwrap();
    let text = SMALL.replace("tc = 0.1\ne = 0.75", "kn = 2.0\neta_n = 0.01");
    let (o, _) = run_job(dir.path(), "soft.toml", &text);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("numerical health") && err.contains("overlap"),
        "{err}"
    );
}

#[test]
fn growing_energy_stops_a_dissipative_job() {
    // A grain on a stiff tether: ωΔt = 0.5 makes AB2 gain about 3 % of energy
    // per step, which the energy check must catch before anything else does.
    let dir = tempfile::tempdir().unwrap();
    let k = (0.5f64 / 0.002).powi(2);
    std::fs::write(
        dir.path().join("g.jsonl"),
        format!(
            "{{\"grain\": {{\"id\": 0, \"x\": 0, \"y\": 0, \"vx\": 0.1, \"diameter\": 1, \"mass\": 1, \"kind\": \"wall\"}}}}\n\
             {{\"tether\": {{\"grain\": 0, \"k\": {k}, \"eta\": 0}}}}\n"
        ),
    )
    .unwrap();
    let (o, _) = run_job(
        dir.path(),
        "j.toml",
        "[scene.grains]\nfile = \"g.jsonl\"\n[material]\ntc = 0.1\ne = 0.75\n[run]\nt_end = 10.0\n[health]\ncheck_interval = 0.02\n",
    );
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("numerical health") && err.contains("mechanical energy"),
        "{err}"
    );
}

#[test]
fn threads_give_identical_products() {
    // A frictional variant of the small jet, on one and on two threads, and
    // with a wall-clock checkpoint after every chunk of steps (they must leave
    // no trace in the products). The threads take every step however few
    // grains are active (a job of its own size would run serially).
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("fric.toml");
    std::fs::write(&job, SMALL.replace("e = 0.75", "e = 0.75\nmu_p = 0.4")).unwrap();
    let mut outs = Vec::new();
    for (t, wall) in [("1", "0"), ("2", "0"), ("1", "0.000001")] {
        let out = dir.path().join(format!("out{t}-{wall}"));
        let o = granjet()
            .arg("job")
            .arg(&job)
            .arg("--out")
            .arg(&out)
            .arg("--threads")
            .arg(t)
            .arg("--checkpoint-seconds")
            .arg(wall)
            .arg("--quiet")
            .env(PARALLEL_MIN_ACTIVE_VAR, "0")
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        outs.push(out);
    }
    // A value that is not a number of grains is refused before anything runs.
    let out = dir.path().join("refused");
    let o = granjet()
        .arg("job")
        .arg(&job)
        .arg("--out")
        .arg(&out)
        .args(["--threads", "2", "--quiet"])
        .env(PARALLEL_MIN_ACTIVE_VAR, "lots")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("GRANJET_PARALLEL_MIN_ACTIVE = `lots` is not a whole number")
            && err.contains("unset it"),
        "{err}"
    );
    assert!(!out.join("frames.h5").exists(), "nothing run");
    let log = std::fs::read_to_string(outs[2].join("log.txt")).unwrap();
    assert!(
        log.matches("(wall clock)").count() > 10,
        "wall-clock checkpoints were taken: {log}"
    );
    for other in &outs[1..] {
        common::assert_same_frames(&outs[0].join("frames.h5"), &other.join("frames.h5"));
        let tel = |d: &Path| std::fs::read(d.join("telemetry.mcap")).unwrap();
        assert!(tel(&outs[0]) == tel(other), "telemetry differs");
        let done = |d: &Path| std::fs::read_to_string(d.join("DONE")).unwrap();
        assert_eq!(done(&outs[0]), done(other));
    }
}
