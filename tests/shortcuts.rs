//! Exact shortcuts give bit-identical results to the full path (model.md,
//! "What the scene does not need").

mod common;

use granjet::measure::{sample_sums, Accumulators};
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;

/// The scene of a job file with the given text.
fn scene(toml: &str) -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(&job, toml).unwrap();
    let spec = JobSpec::load(&job).unwrap();
    Scene::build(&spec, &job).unwrap()
}

fn small_jet(scheme: &str) -> Scene {
    scene(&format!(
        "[scene.jet]\nphi0 = 0.8\ngrains = 400\nr_jet = 5.0\n[material]\ntc = 0.1\ne = 0.75\n[integrator]\nscheme = \"{scheme}\"\n"
    ))
}

#[test]
fn frictionless_shortcut_equals_the_full_law_at_zero_friction() {
    // The frictionless loop keeps no history and does no rotation; the full
    // frictional law at μp = 0 caps every tangential force at ±0. Through the
    // impact (t ≈ 0 to 12), every position and velocity must agree exactly.
    for scheme in ["ab2", "velocity-verlet"] {
        let mut fast = small_jet(scheme).system;
        // Without friction the arrays only rotation needs are not kept.
        let g = &fast.grains;
        assert!(
            g.angle.is_empty()
                && g.alpha.is_empty()
                && g.prev_omega.is_empty()
                && g.prev_alpha.is_empty()
        );
        assert_eq!(g.omega.len(), g.len(), "frames store ω");
        let mut full = fast.clone();
        fast.run(6000);
        full.run_full_path(6000);
        assert!(fast.monitor.contacts > 30, "the jet must be on the target");
        assert_eq!(fast.grains.id, full.grains.id, "{scheme}: same order");
        assert!(
            fast.grains.pos == full.grains.pos,
            "{scheme}: positions differ"
        );
        assert!(
            fast.grains.vel == full.grains.vel,
            "{scheme}: velocities differ"
        );
        assert!(full.grains.omega.iter().all(|&w| w == 0.0));
    }
}

fn jet_with(scheme: &str, mu_p: f64) -> Scene {
    scene(&format!(
        "seed = 3\n[scene.jet]\nphi0 = 0.9\ngrains = 600\nr_jet = 5.0\n[material]\ntc = 0.1\ne = 0.75\nmu_p = {mu_p}\n[integrator]\nscheme = \"{scheme}\"\n"
    ))
}

#[test]
fn cruising_shortcut_equals_doing_all_the_work() {
    // Grains in rigid free flight skip the neighbour search, the contact
    // loop and the integrator's arithmetic (model.md: work whose result is
    // zero). Doing that work instead — a brute-force search of the cruising
    // grains for pairs, their force evaluation and the general update —
    // must give the same bits, frictionless and frictional, with both
    // integrators, while the block is handed over to the pile grain by grain.
    for (scheme, mu_p) in [
        ("ab2", 0.0),
        ("velocity-verlet", 0.0),
        ("ab2", 0.4),
        ("velocity-verlet", 0.4),
    ] {
        let mut fast = jet_with(scheme, mu_p).system;
        let mut full = fast.clone();
        let mut handed_over = 0;
        let mut last = None;
        for _ in 0..20 {
            fast.run(500);
            full.run_without_cruise_shortcut(500);
            let len = fast.nlist.cruising();
            if let Some(l) = last {
                if len < l {
                    handed_over += l - len;
                }
            }
            last = Some(len);
            let what = format!("{scheme}, mu_p = {mu_p}, step {}", fast.step);
            assert_eq!(
                fast.nlist.cruising(),
                full.nlist.cruising(),
                "{what}: block"
            );
            assert_eq!(fast.grains.id, full.grains.id, "{what}: order");
            assert!(fast.grains == full.grains, "{what}: grains differ");
            assert!(fast.nlist.pairs == full.nlist.pairs, "{what}: pairs differ");
            assert_eq!(fast.monitor, full.monitor, "{what}: monitor");
        }
        assert!(fast.monitor.contacts > 30, "the jet must be on the target");
        assert!(
            handed_over > 100,
            "{scheme}: only {handed_over} grains left the block"
        );
        assert!(
            fast.nlist.cruising() > 0,
            "{scheme}: the block emptied too soon"
        );
    }
}

#[test]
fn measuring_passes_over_the_cruising_block_with_the_same_sums() {
    // A sample visits, of the cruising block (which has no contacts), only
    // the grains whose x may put them in a mesh: the sums must be the bits
    // of visiting every grain, before the impact and through it, while the
    // block's front is inside the meshes.
    let text = "seed = 3\n[scene.jet]\nphi0 = 0.9\ngrains = 600\nr_jet = 5.0\n\
                [material]\ntc = 0.1\ne = 0.75\n[measure]\nwindow = [0.0, 70.0]\n";
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(&job, text).unwrap();
    let spec = JobSpec::load(&job).unwrap();
    let mut sys = Scene::build(&spec, &job).unwrap().system;
    let mut passing = spec.measurement().expect("a jet scene is measured");
    let reach = 4.0 * passing.geometry.dx;
    let mut full = Accumulators::default();
    let (mut passed, mut visited) = (0, 0);
    for _ in 0..40 {
        sys.run(250);
        let contacts = sys.contact_forces();
        let block = sys.nlist.cruising();
        let x = |k: usize| sys.grains.pos[k].x;
        passed += (0..block).filter(|&k| x(k) > reach).count();
        visited += (0..block).filter(|&k| x(k) > 0.0 && x(k) <= reach).count();
        full = full.merged(&sample_sums(&passing.geometry, &sys.grains, &contacts));
        passing.sample(&sys.grains, &contacts, block);
        assert_eq!(
            format!("{:?}", passing.whole()),
            format!("{full:?}"),
            "step {}",
            sys.step
        );
    }
    let contacts: u64 = full.main.iter().map(|m| m.contacts).sum();
    assert!(contacts > 100, "the jet must be on the target");
    assert!(
        passed > 1000 && visited > 100,
        "block grains passed over {passed}, visited {visited}"
    );
}

#[test]
fn cruising_grains_leave_as_they_would_without_the_shortcut() {
    // The block's exit check goes through its bounding box, moved with it.
    // An exit box that cuts the jet's sides and back makes those grains
    // leave from the block, which the whole jet is in at the first step;
    // the rest must then go on exactly as without the shortcut.
    for scheme in ["ab2", "velocity-verlet"] {
        let toml = format!(
            "seed = 4\n[scene.jet]\nphi0 = 0.9\ngrains = 600\nr_jet = 5.0\n\
             exit_box = {{ x_min = -20.0, x_max = 30.0, y_abs_max = 3.0 }}\n\
             [material]\ntc = 0.1\ne = 0.75\nmu_p = 0.0\n[integrator]\nscheme = \"{scheme}\"\n"
        );
        let mut fast = scene(&toml).system;
        let mut full = fast.clone();
        for _ in 0..10 {
            fast.run(300);
            full.run_without_cruise_shortcut(300);
            let what = format!("{scheme}, step {}", fast.step);
            assert!(fast.grains == full.grains, "{what}: grains differ");
            assert_eq!(fast.exits, full.exits, "{what}: exits differ");
        }
        let sides = fast.exits.iter().filter(|e| e.pos.y.abs() > 3.0).count();
        let back = fast.exits.iter().filter(|e| e.pos.x > 30.0).count();
        assert!(
            sides > 50 && back > 50,
            "{scheme}: {sides} left sideways, {back} at the back"
        );
        assert!(
            fast.nlist.cruising() > 0,
            "{scheme}: the block must still cruise"
        );
    }
}
