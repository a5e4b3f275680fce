//! `granjet run`, `reduce` and `figures` end to end on a tiny campaign: the
//! outputs exist, hold what they should, are the same bytes when made again,
//! and the figures need nothing but the reduce outputs.

use std::path::Path;
use std::process::Command;

const CAMPAIGN: &str = r#"name = "tiny"
[template.jet]
grains = 160
r_jet = 3.0
[template.run]
t_end = 16.0
[template.output]
frame_interval = 4.0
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

fn granjet(args: &[&str], cwd: &Path) -> String {
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(args)
        .current_dir(cwd)
        .output()
        .unwrap();
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(o.status.success(), "granjet {args:?}: {text}");
    text
}

fn files(dir: &Path) -> Vec<(String, Vec<u8>)> {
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

#[test]
fn run_reduce_figures_end_to_end_and_again_identically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), CAMPAIGN).unwrap();
    granjet(&["run", "c.toml", "--jobs", "2", "--quiet"], d);
    let out = granjet(&["reduce", "c.toml"], d);
    assert!(out.contains("reduced 4 jobs in 2 cells"), "{out}");
    let reduce = d.join("results/tiny/reduce");

    // The ensemble table: 2 cells × 3 layers × 10 bins, every seed counted.
    let meshes = std::fs::read_to_string(reduce.join("meshes.csv")).unwrap();
    assert_eq!(meshes.lines().count(), 1 + 60);
    assert!(meshes
        .lines()
        .skip(1)
        .all(|l| l.split(',').nth(10) == Some("2")));
    // The fits: 4 laws × 3 layer sets, and the frictionless power law fixes μs = 0.
    let fits: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(reduce.join("fits.json")).unwrap()).unwrap();
    let fits = fits.as_array().unwrap();
    assert_eq!(fits.len(), 12);
    let power = fits
        .iter()
        .find(|f| f["fit"] == "mu_power" && f["layers"] == "ab")
        .unwrap();
    if power["status"] == "ok" {
        assert_eq!(power["fixed"][0]["name"], "mu_s");
        assert_eq!(power["fixed"][0]["value"], 0.0);
    }
    let report = std::fs::read_to_string(reduce.join("REPORT.md")).unwrap();
    assert!(report.contains("4 finished jobs of 4 reduced"), "{report}");
    // The snapshot: the densest cell's frame at the end, with the wall.
    let snap = std::fs::read_to_string(reduce.join("snapshot.json")).unwrap();
    assert!(
        snap.contains("\"phi0\": 0.9") && snap.contains("\"t\": 16"),
        "{snap}"
    );
    let grains = std::fs::read_to_string(reduce.join("snapshot_grains.csv")).unwrap();
    assert!(grains.lines().filter(|l| l.ends_with(",wall")).count() > 10);

    // Burst counts: one row per job, each a whole number.
    let bursts = std::fs::read_to_string(reduce.join("bursts.csv")).unwrap();
    assert_eq!(bursts.lines().count(), 1 + 4, "{bursts}");
    assert!(bursts
        .lines()
        .skip(1)
        .all(|l| l.rsplit(',').next().unwrap().parse::<u64>().is_ok()));
    assert!(report.contains("## Bursts of Tg(t)"), "{report}");

    // Reduce again: the same bytes.
    let first = files(&reduce);
    granjet(&["reduce", "c.toml"], d);
    assert_eq!(first, files(&reduce), "reduce is deterministic");

    // A finished job whose frames are damaged in place (same size, one byte
    // changed near the end) is left out and named, not reduced.
    let jobs = d.join("results/tiny/jobs");
    let mut ids: Vec<String> = std::fs::read_dir(&jobs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    ids.sort();
    let frames = jobs.join(&ids[0]).join("frames.h5");
    let mut bytes = std::fs::read(&frames).unwrap();
    let at = bytes.len() - 100;
    bytes[at] ^= 0x40;
    std::fs::write(&frames, &bytes).unwrap();
    // Without the archive, whose entries would stand for the job directories.
    std::fs::remove_dir_all(d.join("results/archive")).unwrap();
    let out = granjet(&["reduce", "c.toml"], d);
    assert!(out.contains("reduced 3 jobs in 2 cells"), "{out}");
    assert!(
        out.contains("left out 1 finished jobs whose products are damaged")
            && out.contains(&format!(
                "{0}: results/tiny/jobs/{0}/frames.h5 does not match the SHA-256",
                ids[0]
            )),
        "{out}"
    );
    let report = std::fs::read_to_string(reduce.join("REPORT.md")).unwrap();
    assert!(report.contains(&format!("- `{}`: ", ids[0])), "{report}");
    // `granjet run` runs it again, and the reduce outputs are those of before.
    granjet(&["run", "c.toml", "--jobs", "2", "--quiet"], d);
    granjet(&["reduce", "c.toml"], d);
    assert_eq!(
        first,
        files(&reduce),
        "the rerun job gives the same products"
    );

    // Figures from the reduce outputs alone: remove the jobs first.
    std::fs::remove_dir_all(d.join("results/tiny/jobs")).unwrap();
    let out = granjet(&["figures", "c.toml"], d);
    let figs = d.join("results/tiny/figures");
    let made = files(&figs);
    for stem in [
        "fig01_snapshot",
        "fig02_profiles_tg_phi_bi_mu0_soft",
        "fig03_stress_profiles_bi_mu0_soft",
        "fig04_eos_bi_mu0_soft",
        "fig05_dxy_tg_bi_mu0_soft",
        "fig06_mu_bi_mu0_soft",
        "fig07_shear_bi_mu0_soft",
        "fig10_tg_series",
        "fig11_velocity_profiles_bi_mu0_soft",
    ] {
        for ext in ["svg", "png", "csv"] {
            let name = format!("{stem}.{ext}");
            assert!(
                made.iter().any(|(n, _)| *n == name),
                "{name} missing: {out}"
            );
        }
    }
    assert!(
        out.contains("skipped fig08"),
        "one μp: no per-μp figure: {out}"
    );
    // And again: CSV and SVG the same bytes, PNG the same pixels.
    std::fs::remove_dir_all(&figs).unwrap();
    granjet(&["figures", "c.toml"], d);
    let again = files(&figs);
    assert_eq!(made.len(), again.len());
    for ((n, a), (m, b)) in made.iter().zip(&again) {
        assert_eq!(n, m);
        if n.ends_with(".png") {
            let px = |bytes: &[u8]| granjet::figures::plot::decode_png_rgb(bytes).unwrap();
            assert!(px(a) == px(b), "{n}: pixels differ");
        } else {
            assert!(a == b, "{n}: bytes differ");
        }
    }
}

#[test]
fn reduce_without_finished_jobs_says_what_to_run() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    std::fs::write(d.join("c.toml"), CAMPAIGN).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(["reduce", "c.toml"])
        .current_dir(d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("no finished job") && err.contains("granjet run c.toml"),
        "{err}"
    );
    assert!(!d.join("results/tiny/reduce").exists(), "nothing written");
    let o = Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(["figures", "c.toml"])
        .current_dir(d)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(err.contains("granjet reduce c.toml"), "{err}");
}

/// The committed figures of the reference campaign are what its committed
/// reduce outputs give: CSV and SVG byte for byte, PNG pixel for pixel.
#[test]
fn committed_reference_figures_regenerate_from_the_committed_reduce_outputs() {
    let base = Path::new(env!("CARGO_MANIFEST_DIR")).join("results/paper-frictionless-bi");
    let out = tempfile::tempdir().unwrap();
    let r = granjet::figures::write_all(&base.join("reduce"), out.path()).unwrap();
    assert!(r.written.len() >= 10, "{:?}", r.written);
    let committed = files(&base.join("figures"));
    let made = files(out.path());
    assert_eq!(
        committed.iter().map(|f| &f.0).collect::<Vec<_>>(),
        made.iter().map(|f| &f.0).collect::<Vec<_>>()
    );
    for ((n, a), (_, b)) in committed.iter().zip(&made) {
        if n.ends_with(".png") {
            let px = |bytes: &[u8]| granjet::figures::plot::decode_png_rgb(bytes).unwrap();
            assert!(
                px(a) == px(b),
                "{n}: pixels differ from the committed figure"
            );
        } else {
            assert!(
                a == b,
                "{n}: differs from the committed file; rerun granjet figures and commit"
            );
        }
    }
}
