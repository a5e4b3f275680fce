use super::*;

fn parse(text: &str) -> Result<JobSpec> {
    let p = Path::new("job.toml");
    let s: JobSpec = crate::scene::parse_toml(p, text)?;
    s.validate().map_err(|m| Error::input(p, None, m))?;
    Ok(s)
}

#[test]
fn defaults_are_the_source() {
    let s = parse("[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\ne = 0.75\n").unwrap();
    assert_eq!(s.integrator.dt_over_tc, 0.02);
    assert_eq!(s.run.t_end, 300.0);
    let m = s.material();
    assert!((m.kn - 497.6).abs() < 0.1 && (m.kt / m.kn - 0.2).abs() < 1e-12);
}

#[test]
fn unknown_key_names_line_and_field() {
    let e = parse("[scene.jet]\nphi0 = 0.9\nphi = 1\n[material]\ntc = 0.1\ne = 0.75\n")
        .unwrap_err()
        .to_string();
    assert!(e.starts_with("job.toml:3:1"), "{e}");
    assert!(e.contains("unknown field `phi`"), "{e}");
}

#[test]
fn wrong_type_names_field() {
    let e = parse("[scene.jet]\nphi0 = \"high\"\n[material]\ntc = 0.1\ne = 0.75\n")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("job.toml:2:8") && e.contains("scene.jet.phi0"),
        "{e}"
    );
}

#[test]
fn material_needs_one_pair() {
    let e = parse("[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\nkn = 5\n").unwrap_err();
    assert!(e.to_string().contains("exactly one pair"), "{e}");
    let e = parse("[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\ne = 1.5\n").unwrap_err();
    assert!(e.to_string().contains("outside (0, 1]"), "{e}");
}

#[test]
fn unstable_step_is_refused() {
    let e = parse(
        "[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\ne = 0.75\n[integrator]\ndt_over_tc = 0.3\n",
    )
    .unwrap_err();
    let e = e.to_string();
    for w in [
        "dt_over_tc",
        "bound 0.1",
        "3.3 steps",
        "17.3 %",
        "allow_dt_over_tc_above_bound",
    ] {
        assert!(e.contains(w), "{w}: {e}");
    }
    let ok = parse("[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\ne = 0.75\n[integrator]\ndt_over_tc = 0.3\nallow_dt_over_tc_above_bound = true\n")
            .unwrap();
    assert!(ok.integrator.allow_dt_over_tc_above_bound);
}

#[test]
fn the_override_is_left_out_of_the_serialised_job_when_unset() {
    let s = parse("[scene.jet]\nphi0 = 0.9\n[material]\ntc = 0.1\ne = 0.75\n").unwrap();
    let text = serde_json::to_string(&s).unwrap();
    assert!(!text.contains("allow_dt_over_tc_above_bound"), "{text}");
    let mut t = s.clone();
    t.integrator.allow_dt_over_tc_above_bound = true;
    assert!(serde_json::to_string(&t)
        .unwrap()
        .contains("\"allow_dt_over_tc_above_bound\":true"));
}

#[test]
fn the_bonds_dashpot_can_differ_from_the_tethers() {
    let base =
        "[scene.jet]\nphi0 = 0.9\ngrains = 40\nr_jet = 3.0\n[material]\nkn = 500\neta_n = 2\n";
    let dashpots = |text: &str| {
        let s = parse(text).unwrap();
        let scene = crate::scene::build::Scene::build(&s, Path::new("job.toml")).unwrap();
        let sys = &scene.system;
        assert!(!sys.tethers.is_empty() && !sys.bonds.is_empty());
        let t: Vec<Real> = sys.tethers.iter().map(|t| t.eta).collect();
        let b: Vec<Real> = sys.bonds.iter().map(|b| b.eta).collect();
        (s, t, b)
    };
    // by default both are eta_w = 5 eta_n, and the job says nothing of the bonds'
    let (s, t, b) = dashpots(base);
    assert!(t.iter().chain(&b).all(|&e| e == 10.0), "{t:?} {b:?}");
    assert!(!serde_json::to_string(&s).unwrap().contains("eta_bond"));
    // set apart: the bonds take it, the tethers keep theirs
    let (s, t, b) = dashpots(&format!("{base}[wall]\neta_bond_over_eta_n = 0.5\n"));
    assert!(
        t.iter().all(|&e| e == 10.0) && b.iter().all(|&e| e == 1.0),
        "{t:?} {b:?}"
    );
    assert!(serde_json::to_string(&s)
        .unwrap()
        .contains("\"eta_bond_over_eta_n\":0.5"));
    let e = parse(&format!("{base}[wall]\neta_bond_over_eta_n = -1.0\n")).unwrap_err();
    assert!(
        e.to_string().contains("`wall.eta_bond_over_eta_n` = -1"),
        "{e}"
    );
}
