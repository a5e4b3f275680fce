//! Mistakes in campaign files: each gives one clear message naming the file,
//! line and column and the key, and `granjet plan` exits non-zero.

use granjet::campaign::Campaign;

const GOOD: &str = r#"name = "c"

[template.jet]
grains = 100
r_jet = 3.0

[template.integrator]
dt_over_tc = 0.02

[materials.soft]
tc = 0.1
e = 0.75
default_for = [0.0, 0.2]

[materials.hard]
tc = 0.01
e = 0.75

[axes]
seeds = [1, 2]
phi0 = [0.5, 0.9]
mu_p = [0.0, 0.2]
dispersity = ["bi", "mono"]
exclude = [{ dispersity = "mono", mu_p = 0.2 }]
"#;

fn load(text: &str) -> Result<Campaign, String> {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, text).unwrap();
    Campaign::load(&p).map_err(|e| e.to_string().replace(&*dir.path().to_string_lossy(), "DIR"))
}

#[test]
fn the_good_file_expands() {
    let c = load(GOOD).unwrap();
    // 2 dispersities × 2 μp × 2 φ̃0 × 2 seeds, less mono at μp = 0.2 (4 jobs).
    assert_eq!(c.jobs.len(), 12);
    let mut ids: Vec<_> = c.jobs.iter().map(|j| j.id.clone()).collect();
    ids.sort();
    ids.dedup();
    assert_eq!(ids.len(), 12, "ids are distinct");
}

/// (what to replace, replacement, the line:col expected, words the message must contain)
const MISTAKES: &[(&str, &str, &str, &[&str])] = &[
    (
        "seeds = [1, 2]",
        "seeds = [1, 2]\nsteps = 3",
        "21:1",
        &["unknown field `steps`"],
    ),
    (
        "grains = 100",
        "grains = \"many\"",
        "4:10",
        &["template.jet.grains"],
    ),
    (
        "phi0 = [0.5, 0.9]",
        "phi0 = [0.5, 1.2]",
        "21:1",
        &["axes.phi0", "1.2", "(0, 1]"],
    ),
    (
        "tc = 0.01\ne = 0.75",
        "kn = -5.0\neta_n = 1.0",
        "15:1",
        &["materials.hard", "kn", "> 0"],
    ),
    (
        "tc = 0.1\ne = 0.75",
        "tc = 0.1\ne = 1.5",
        "10:1",
        &["materials.soft", "(0, 1]"],
    ),
    (
        "seeds = [1, 2]",
        "seeds = []",
        "20:1",
        &["axes.seeds", "empty"],
    ),
    (
        "phi0 = [0.5, 0.9]",
        "phi0 = [0.5, 0.5]",
        "21:14",
        &["axes.phi0[1]", "twice", "first as axes.phi0[0]"],
    ),
    (
        // Regression: the location came from a search of the text, which found this
        // comment's `phi0 =` before the key.
        "phi0 = [0.5, 0.9]",
        "# phi0 = the kept fraction of lattice sites\nphi0 = [0.5, 0.5]",
        "22:14",
        &["axes.phi0[1]", "twice"],
    ),
    (
        "dt_over_tc = 0.02",
        "dt_over_tc = 0.5",
        "8:1",
        &[
            "in [template]: field `integrator.dt_over_tc` = 0.5",
            "above the bound 0.1",
            "2.0 steps",
            "unstable",
            "allow_dt_over_tc_above_bound = true",
        ],
    ),
    (
        "mu_p = [0.0, 0.2]",
        "mu_p = [0.0, 0.3]",
        "22:1",
        &["axes.mu_p", "0.3", "no material"],
    ),
    (
        "mu_p = 0.2 }]",
        "mu_p = 0.4 }]",
        "24:1",
        &["axes.exclude", "matches no job"],
    ),
    (
        "exclude =",
        "material = [\"soft\", \"medium\"]\nexclude =",
        "24:1",
        &["axes.material", "\"medium\"", "not defined"],
    ),
    (
        "tc = 0.01\ne = 0.75",
        "tc = 0.01\ne = 0.75\ndefault_for = [0.2]",
        "23:1",
        &["axes.mu_p", "several materials"],
    ),
    (
        "exclude = [{ dispersity = \"mono\", mu_p = 0.2 }]",
        "include = [{ phi0 = 0.7 }]",
        "24:1",
        &["axes.include", "must give phi0, mu_p and dispersity"],
    ),
    (
        "exclude = [{ dispersity = \"mono\", mu_p = 0.2 }]",
        "include = [{ phi0 = 0.5, mu_p = 0.0, dispersity = \"bi\" }]",
        "24:1",
        &["axes.include", "already in the product"],
    ),
    (
        "tc = 0.1\ne = 0.75",
        "tc = 0.1\ne = 0.75\nkn = 400.0",
        "10:1",
        &["materials.soft", "exactly one pair"],
    ),
    (
        "name = \"c\"",
        "name = \"../elsewhere\"",
        "1:1",
        &["`name`", "directory"],
    ),
    (
        "mu_p = [0.0, 0.2]",
        "mu_p = [-0.1, 0.2]",
        "22:1",
        &["axes.mu_p", "-0.1"],
    ),
    (
        "exclude = [{ dispersity = \"mono\", mu_p = 0.2 }]",
        "exclude = [{}]",
        "24:1",
        &["axes.exclude", "names no axis"],
    ),
    ("[axes]", "[axes", "19:6", &["unclosed table"]),
    (
        "dispersity = [\"bi\", \"mono\"]",
        "dispersity = [\"bi\", \"poly\"]",
        "23:21",
        &["axes.dispersity", "unknown variant `poly`"],
    ),
    (
        "r_jet = 3.0",
        "r_jet = 0.2",
        "5:1",
        &["`jet.r_jet`", "at least 1"],
    ),
    (
        "dt_over_tc = 0.02\n",
        "dt_over_tc = 0.02\n\n[template.measure]\nwindow = [10.0, 400.0]\n",
        "11:1",
        &["`measure.window`", "after the run's end"],
    ),
    (
        "dt_over_tc = 0.02\n",
        "dt_over_tc = 0.02\n\n[template.measure]\nwindow = [10.0, 200.0]\n",
        "11:1",
        &["`measure.window`", "tail reaches the target"],
    ),
    (
        "dt_over_tc = 0.02\n",
        "dt_over_tc = 0.02\n\n[template.measure]\ninterval = 0.0\n",
        "11:1",
        &["`measure.interval`", "> 0"],
    ),
];

#[test]
fn each_mistake_has_one_clear_message() {
    for (from, to, at, words) in MISTAKES {
        assert!(GOOD.contains(from), "test case does not apply: {from}");
        let e = load(&GOOD.replacen(from, to, 1)).expect_err(to);
        if std::env::var_os("SHOW").is_some() {
            eprintln!("{to:?} => {e}");
            continue;
        }
        assert!(
            e.starts_with(&format!("DIR/c.toml:{at}")),
            "{to}: wrong place: {e}"
        );
        for w in *words {
            assert!(e.contains(w), "{to}: message lacks {w:?}: {e}");
        }
        assert_eq!(e.lines().count(), 1, "one line: {e}");
    }
}

#[test]
fn the_step_bound_override_is_explicit_and_changes_no_other_id() {
    let above = GOOD.replace("dt_over_tc = 0.02", "dt_over_tc = 0.3");
    assert!(load(&above).is_err());
    let allowed = load(&above.replace(
        "dt_over_tc = 0.3",
        "dt_over_tc = 0.3\nallow_dt_over_tc_above_bound = true",
    ))
    .unwrap();
    assert!(allowed
        .jobs
        .iter()
        .all(|j| j.spec.integrator.allow_dt_over_tc_above_bound));
    // Written out as false, the override leaves the serialised job, hence
    // every id, as it was.
    let a = load(GOOD).unwrap();
    let b = load(&GOOD.replace(
        "dt_over_tc = 0.02",
        "dt_over_tc = 0.02\nallow_dt_over_tc_above_bound = false",
    ))
    .unwrap();
    let ids = |c: &Campaign| c.jobs.iter().map(|j| j.id.clone()).collect::<Vec<_>>();
    assert_eq!(ids(&a), ids(&b));
}

#[test]
fn plan_exits_non_zero_on_a_mistake() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("c.toml");
    std::fs::write(&p, GOOD.replace("phi0 = [0.5, 0.9]", "phi0 = [0.5, 0.5]")).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_granjet"))
        .arg("plan")
        .arg(&p)
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("axes.phi0"));
}

#[test]
fn adding_seeds_keeps_the_ids_of_existing_jobs() {
    let a = load(GOOD).unwrap();
    let b = load(&GOOD.replace("seeds = [1, 2]", "seeds = [1, 2, 3]")).unwrap();
    for j in &a.jobs {
        assert!(b.jobs.iter().any(|k| k.id == j.id), "job {} was lost", j.id);
    }
    assert_eq!(b.jobs.len(), 18);
}

#[test]
fn shipped_campaigns_expand() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("campaigns");
    let n = |f: &str| Campaign::load(&root.join(f)).unwrap().jobs.len();
    assert_eq!(n("paper.toml"), 490);
    assert_eq!(n("paper-frictionless-bi.toml"), 70);
    assert_eq!(n("smoke.toml"), 8);
    assert_eq!(n("bursts.toml"), 7);
}
