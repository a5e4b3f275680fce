//! `granjet export lammps`: the data file's counts and masses and the
//! script's coefficients against values computed here from the job's
//! material; refused jobs write nothing; and, when `lmp` is installed, LAMMPS
//! reads and runs a tiny export.

use std::f64::consts::PI;
use std::path::{Path, PathBuf};
use std::process::Command;

fn granjet() -> Command {
    Command::new(env!("CARGO_BIN_EXE_granjet"))
}

const KN: f64 = 500.0;
const ETA_N: f64 = 3.0;
const GRAINS: usize = 120;

/// A tiny bi-disperse jet with an explicit (kn, eta_n), about 500 steps.
fn job_text(mu_p: f64) -> String {
    format!(
        r#"
name = "tiny"
seed = 2
[scene.jet]
phi0 = 0.8
grains = {GRAINS}
r_jet = 3.0
[material]
kn = {KN}
eta_n = {ETA_N}
mu_p = {mu_p}
[run]
t_end = 0.5
[measure]
interval = 0.1
"#
    )
}

fn export(dir: &Path, name: &str, text: &str, extra: &[&str]) -> (std::process::Output, PathBuf) {
    let job = dir.join(name);
    std::fs::write(&job, text).unwrap();
    let out = dir.join(format!("{name}.out"));
    let o = granjet()
        .args(["export", "lammps"])
        .arg(&job)
        .arg("--out")
        .arg(&out)
        .args(extra)
        .output()
        .unwrap();
    (o, out)
}

/// The numbers after `key` on the first line of `script` starting with it.
fn numbers_after(script: &str, key: &str) -> Vec<f64> {
    let line = script
        .lines()
        .find(|l| l.starts_with(key))
        .unwrap_or_else(|| panic!("no line starting with {key:?} in\n{script}"));
    line[key.len()..]
        .split_whitespace()
        .take_while(|w| !w.starts_with('#'))
        .filter_map(|w| w.parse().ok())
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs())
}

struct Data {
    atoms: usize,
    types: usize,
    bonds: usize,
    /// (id, type, diameter, density) of each atom line.
    lines: Vec<(u32, usize, f64, f64)>,
    velocities: usize,
}

fn parse_data(text: &str) -> Data {
    let header = |what: &str| -> usize {
        text.lines()
            .find_map(|l| l.strip_suffix(what).and_then(|n| n.trim().parse().ok()))
            .unwrap_or(0)
    };
    let section = |name: &str| -> Vec<&str> {
        let mut it = text.lines().skip_while(|l| !l.starts_with(name)).skip(1);
        let mut out = Vec::new();
        for l in it.by_ref().skip_while(|l| l.trim().is_empty()) {
            if l.trim().is_empty() {
                break;
            }
            out.push(l);
        }
        out
    };
    let hybrid = text.contains("Atoms # hybrid sphere bond");
    let lines = section("Atoms")
        .iter()
        .map(|l| {
            let w: Vec<&str> = l.split_whitespace().collect();
            // sphere: id type diameter density x y z; hybrid: id type x y z diameter density mol.
            let (d, rho) = if hybrid { (w[5], w[6]) } else { (w[2], w[3]) };
            (
                w[0].parse().unwrap(),
                w[1].parse().unwrap(),
                d.parse().unwrap(),
                rho.parse().unwrap(),
            )
        })
        .collect();
    Data {
        atoms: header(" atoms"),
        types: header(" atom types"),
        bonds: header(" bonds"),
        lines,
        velocities: section("Velocities").len(),
    }
}

#[test]
fn data_file_and_coefficients_follow_the_job() {
    let dir = tempfile::tempdir().unwrap();
    let (o, out) = export(dir.path(), "fric.toml", &job_text(0.2), &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let data = parse_data(&std::fs::read_to_string(out.join("data.grains")).unwrap());
    let script = std::fs::read_to_string(out.join("in.granjet")).unwrap();

    // Counts: the jet grains plus a wall whose neighbours are bonded in a row.
    assert_eq!(data.atoms, data.lines.len());
    assert_eq!(data.atoms, data.velocities);
    let wall = data.atoms - GRAINS;
    assert!(wall > 0);
    assert_eq!(data.bonds, wall - 1);
    assert_eq!(data.types, 3);
    let mut ids: Vec<u32> = data.lines.iter().map(|l| l.0).collect();
    ids.sort_unstable();
    assert_eq!(ids, (1..=data.atoms as u32).collect::<Vec<_>>());
    let of_type = |t: usize| data.lines.iter().filter(|l| l.1 == t).count();
    assert_eq!(of_type(1) + of_type(2), GRAINS);
    assert_eq!(of_type(1), GRAINS / 2);
    assert_eq!(of_type(3), wall);
    // Masses: LAMMPS takes m = rho pi d^3/6; every grain of the model has m = 1.
    for &(id, t, d, rho) in &data.lines {
        let want_d = if t == 2 { 0.8 } else { 1.0 };
        assert!(close(d, want_d), "atom {id}: d = {d}");
        let m = rho * PI * d * d * d / 6.0;
        assert!(close(m, 1.0), "atom {id}: mass {m}");
    }

    // Contact law: gamma = eta/meff with meff = m m/(m + m) = 1/2.
    let meff = 0.5;
    let (kt, eta_t) = (0.2 * KN, 0.5 * ETA_N);
    let p = numbers_after(&script, "pair_style      gran/hooke/history");
    assert_eq!(p.len(), 6, "{p:?}");
    assert!(close(p[0], KN) && close(p[1], kt), "{p:?}");
    assert!(close(p[2], ETA_N / meff), "gamma_n {p:?}");
    assert!(close(p[3], eta_t / meff), "gamma_t {p:?}");
    assert!(close(p[4], 0.2) && p[5] == 1.0, "{p:?}");
    // The tether: spring kw = 10, dashpot 5 eta_n; the bonds' springs K = kw/2.
    assert_eq!(
        numbers_after(&script, "fix             tether wall spring/self"),
        vec![10.0]
    );
    let v = numbers_after(&script, "fix             tether_dashpot wall viscous");
    assert!(close(v[0], 5.0 * ETA_N), "{v:?}");
    assert_eq!(numbers_after(&script, "bond_coeff      1"), vec![5.0, 1.0]);
    // Time step 0.02 tc for two unit masses, and the steps from t = -0.5 to 0.5.
    let m_red = 0.5;
    let tc = PI / (KN / m_red - (ETA_N / (2.0 * m_red)).powi(2)).sqrt();
    let dt = numbers_after(&script, "timestep")[0];
    assert!(close(dt, 0.02 * tc), "dt = {dt}, tc = {tc}");
    let steps = numbers_after(&script, "run")[0];
    assert_eq!(steps, (1.0 / dt).round());
    assert!(script.contains("fix             move_jet jet nve/sphere disc"));
    assert!(script.contains("exclude type 3 3"));
    assert!(!script.lines().any(|l| l.starts_with("dump")));

    // Frictionless: gran/hooke, no rotation; the γ are the same.
    let (o, out) = export(
        dir.path(),
        "nofric.toml",
        &job_text(0.0),
        &["--dump-every", "50"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read_to_string(out.join("in.granjet")).unwrap();
    let p = numbers_after(&script, "pair_style      gran/hooke");
    assert!(close(p[2], ETA_N / meff) && p[4] == 0.0, "{p:?}");
    assert!(script.contains("fix             move_jet jet nve\n"));
    assert!(script.contains("dump            grains all custom 50 dump.grains id type x y vx vy"));

    // The bonds' dashpot (5 eta_n, as the tether's) is listed as not matched;
    // a job whose bonds have none matches it, and says so.
    let unmatched = "# - the dashpot of the wall bonds (eta = 15)";
    assert!(script.contains(unmatched), "{script}");
    let undamped = format!("{}[wall]\neta_bond_over_eta_n = 0.0\n", job_text(0.0));
    let (o, out) = export(dir.path(), "undamped.toml", &undamped, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let script = std::fs::read_to_string(out.join("in.granjet")).unwrap();
    assert!(!script.contains("dashpot of the wall bonds"), "{script}");
    assert!(script.contains("(no dashpot, as in the job)"), "{script}");
    let v = numbers_after(&script, "fix             tether_dashpot wall viscous");
    assert!(
        close(v[0], 5.0 * ETA_N),
        "the tether keeps its dashpot: {v:?}"
    );
}

#[test]
fn refused_jobs_write_nothing() {
    let dir = tempfile::tempdir().unwrap();
    // A job file mistake.
    let (o, out) = export(
        dir.path(),
        "bad.toml",
        &job_text(0.2).replace("r_jet", "r_jett"),
        &[],
    );
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("bad.toml") && e.contains("r_jett"), "{e}");
    assert!(!out.exists());
    // A scene LAMMPS would not reproduce: a test plane.
    std::fs::write(
        dir.path().join("plane.jsonl"),
        "{\"header\": {\"version\": 1, \"plane\": {\"point\": [0, 0], \"normal\": [0, 1]}}}\n\
         {\"grain\": {\"id\": 1, \"x\": 0.0, \"y\": 2.0, \"diameter\": 1.0, \"mass\": 1.0, \"kind\": \"jet\"}}\n",
    )
    .unwrap();
    let plane = "[scene.grains]\nfile = \"plane.jsonl\"\n[material]\ntc = 0.1\ne = 0.75\n[run]\nt_end = 1.0\n";
    let (o, out) = export(dir.path(), "plane.toml", plane, &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("plane.toml") && e.contains("plane"), "{e}");
    assert!(!out.exists());
    // Pairs of different effective masses: no single γn matches.
    std::fs::write(
        dir.path().join("masses.jsonl"),
        "{\"grain\": {\"id\": 1, \"x\": 0.0, \"y\": 0.0, \"diameter\": 1.0, \"mass\": 1.0, \"kind\": \"jet\"}}\n\
         {\"grain\": {\"id\": 2, \"x\": 3.0, \"y\": 0.0, \"diameter\": 1.0, \"mass\": 2.0, \"kind\": \"jet\"}}\n",
    )
    .unwrap();
    let masses = plane.replace("plane.jsonl", "masses.jsonl");
    let (o, out) = export(dir.path(), "masses.toml", &masses, &[]);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("effective masses"), "{e}");
    assert!(!out.exists());
    // A bad option.
    let (o, out) = export(
        dir.path(),
        "zero.toml",
        &job_text(0.0),
        &["--exit-every", "0"],
    );
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--exit-every"));
    assert!(!out.exists());
}

#[test]
fn lammps_runs_a_tiny_export() {
    let Ok(lmp) = Command::new("lmp").arg("-h").output() else {
        eprintln!("skipped: `lmp` (LAMMPS) is not installed");
        return;
    };
    assert!(lmp.status.success());
    let dir = tempfile::tempdir().unwrap();
    for mu in [0.0, 0.2] {
        let (o, out) = export(dir.path(), &format!("mu{mu}.toml"), &job_text(mu), &[]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let data = parse_data(&std::fs::read_to_string(out.join("data.grains")).unwrap());
        let script = std::fs::read_to_string(out.join("in.granjet")).unwrap();
        // LAMMPS's own view after the run: atoms, and the masses it computed.
        let wall_id = data.lines.iter().find(|l| l.1 == 3).unwrap().0;
        let small_id = data.lines.iter().find(|l| l.1 == 2).unwrap().0;
        let script = format!(
            "{script}variable ma equal mass[{small_id}]\nvariable mw equal mass[{wall_id}]\n\
             print \"CHECK atoms $(atoms) small ${{ma}} wall ${{mw}}\"\n"
        );
        std::fs::write(out.join("in.test"), script).unwrap();
        let o = Command::new("lmp")
            .args(["-in", "in.test", "-log", "none"])
            .current_dir(&out)
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "LAMMPS failed:\n{text}\n{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!text.contains("ERROR"), "{text}");
        let check = text
            .lines()
            .find(|l| l.starts_with("CHECK"))
            .unwrap_or_else(|| panic!("no CHECK line in\n{text}"));
        let w: Vec<&str> = check.split_whitespace().collect();
        assert_eq!(w[2].parse::<usize>().unwrap(), data.atoms, "{check}");
        for m in [w[4], w[6]] {
            assert!(close(m.parse().unwrap(), 1.0), "{check}");
        }
    }
}
