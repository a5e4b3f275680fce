//! Exact shortcuts give bit-identical results to the full path (model.md,
//! "What the scene does not need").

mod common;

use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;

fn small_jet(scheme: &str) -> Scene {
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(
        &job,
        format!(
            "[scene.jet]\nphi0 = 0.8\ngrains = 400\nr_jet = 5.0\n[material]\ntc = 0.1\ne = 0.75\n[integrator]\nscheme = \"{scheme}\"\n"
        ),
    )
    .unwrap();
    let spec = JobSpec::load(&job).unwrap();
    Scene::build(&spec, &job).unwrap()
}

#[test]
fn frictionless_shortcut_equals_the_full_law_at_zero_friction() {
    // The frictionless loop keeps no history and does no rotation; the full
    // frictional law at μp = 0 caps every tangential force at ±0. Through the
    // impact (t ≈ 0 to 12), every position and velocity must agree exactly.
    for scheme in ["ab2", "velocity-verlet"] {
        let mut fast = small_jet(scheme).system;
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
