//! Steps above `MAX_DT_OVER_TC`: refused without the explicit override, and
//! with it a job either completes or stops with the numerical-health error,
//! never writing a NaN or an infinity (empty grain slots aside, whose NaN is
//! the documented fill value).

mod common;

use std::path::Path;
use std::process::Command;

/// A small frictional jet, a few hundred steps per run.
fn job(dt_over_tc: f64, allow: bool) -> String {
    format!(
        r#"seed = 2
[scene.jet]
phi0 = 0.9
grains = 240
r_jet = 4.0
[material]
tc = 0.1
e = 0.75
mu_p = 0.4
[integrator]
dt_over_tc = {dt_over_tc}
{}
[run]
t_end = 12.0
[output]
frame_interval = 0.5
checkpoint_interval = 4.0
[health]
check_interval = 0.25
"#,
        if allow {
            "allow_dt_over_tc_above_bound = true"
        } else {
            ""
        }
    )
}

fn run(dir: &Path, text: &str) -> (std::process::Output, std::path::PathBuf) {
    std::fs::create_dir_all(dir).unwrap();
    let path = dir.join("job.toml");
    std::fs::write(&path, text).unwrap();
    let out = dir.join("out");
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .arg("job")
        .arg(&path)
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .output()
        .unwrap();
    (o, out)
}

#[test]
fn above_the_bound_is_refused_without_the_override_and_nothing_is_written() {
    let d = tempfile::tempdir().unwrap();
    let (o, out) = run(d.path(), &job(0.3, false));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    for w in [
        "integrator.dt_over_tc",
        "above the bound 0.1",
        "allow_dt_over_tc_above_bound = true",
    ] {
        assert!(err.contains(w), "{w}: {err}");
    }
    assert!(!out.exists(), "a refused job writes nothing");
}

#[test]
fn above_the_bound_a_job_completes_or_stops_healthily_and_writes_no_nan_or_inf() {
    let d = tempfile::tempdir().unwrap();
    let mut outcomes = Vec::new();
    for dt in [0.15, 0.3, 0.5, 0.9] {
        let (o, out) = run(&d.path().join(format!("dt{dt}")), &job(dt, true));
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        if o.status.success() {
            assert!(out.join("DONE").exists() && out.join("frames.h5").exists());
            outcomes.push((dt, "completed".to_string()));
        } else {
            assert!(err.contains("numerical health"), "dt/tc = {dt}: {err}");
            let failed = std::fs::read_to_string(out.join("FAILED")).unwrap();
            assert!(failed.contains("numerical health"), "{failed}");
            assert!(!out.join("DONE").exists());
            // What it wrote before the failure is joined, for a look at what went wrong.
            for p in ["frames.h5", "telemetry.mcap"] {
                assert!(out.join(p).exists(), "dt/tc = {dt}: a failed job joins {p}");
            }
            outcomes.push((dt, failed));
        }
        let scan = common::scan::scan_job_dir(&out).unwrap();
        assert!(
            scan.values > 1000,
            "dt/tc = {dt}: products scanned: {scan:?}"
        );
        assert_eq!(scan.bad, 0, "dt/tc = {dt}: non-finite numbers: {scan:?}");
    }
    // A step of 0.9 tc resolves no contact: it cannot pass as healthy.
    assert_ne!(outcomes[3].1, "completed", "{outcomes:?}");
}
