//! The mesh measurement on hand-built grain configurations, against values
//! worked out by hand: uniform flow, simple shear in both directions, and
//! static compressed chains whose virial is known.

mod common;

use common::{grain, grain_scene};
use granjet::measure::{derive, sample_sums, Accumulators, MeshGeometry, MeshValues, BINS};

/// `R_tar = 10`, so `Δy = 2` and `Δx = 5`.
fn geometry() -> MeshGeometry {
    MeshGeometry::new(10.0)
}

/// Mesh values of one sample of `lines` (grain lines), with the contact forces the engine computes.
fn measure(lines: &str, material: &str) -> (Vec<MeshValues>, Accumulators) {
    let (_case, mut scene) = grain_scene(lines, material);
    let contacts = scene.system.contact_forces();
    let acc = sample_sums(&geometry(), &scene.system.grains, &contacts);
    (derive(&geometry(), &acc), acc)
}

fn mesh(v: &[MeshValues], layer: usize, k: i64) -> &MeshValues {
    &v[layer * BINS + (k + 5) as usize]
}

const SOFT: &str = "[material]\nkn = 1000.0\neta_n = 0.0\n";

/// Grains on a lattice covering layers (a)–(c) and every bin, symmetric
/// inside each main bin, shifted bin and half-layer; velocity from `v(x, y)`.
fn lattice(v: impl Fn(f64, f64) -> (f64, f64)) -> (String, Vec<(f64, f64)>) {
    let mut s = String::new();
    let mut at = Vec::new();
    let mut id = 0;
    for i in 0..12 {
        let x = 0.625 + 1.25 * i as f64;
        for j in -11..11 {
            let y = j as f64 + 0.5;
            let (vx, vy) = v(x, y);
            s += &grain(id, x, y, vx, vy, 0.9, 1.0, "jet");
            at.push((x, y));
            id += 1;
        }
    }
    (s, at)
}

#[test]
fn uniform_flow_has_its_velocity_no_temperature_no_stress() {
    let (lines, _) = lattice(|_, _| (-0.3, 0.2));
    let (v, _) = measure(&lines, SOFT);
    let area = 0.25 * std::f64::consts::PI * 0.81;
    for m in v.iter().filter(|m| m.layer < 3) {
        // 2 columns × 2 rows of the lattice per mesh.
        assert_eq!(m.n, 8, "mesh {} {}", m.layer, m.bin);
        assert!((m.vx + 0.3).abs() < 1e-15 && (m.vy - 0.2).abs() < 1e-15);
        assert!(m.tg.abs() < 1e-28, "tg {}", m.tg);
        assert!(m.sxx.abs() < 1e-28 && m.syy.abs() < 1e-28 && m.sxy.abs() < 1e-28);
        assert!(m.dxy.abs() < 1e-14);
        assert!((m.phi - 8.0 * area / 10.0).abs() < 1e-14, "phi {}", m.phi);
        assert_eq!(m.z, 0.0);
        assert_eq!(m.no_contact, 1.0);
    }
}

#[test]
fn shear_along_y_gives_the_strain_rate_and_the_temperature_of_the_profile() {
    let rate = 0.04;
    let (lines, _) = lattice(|_, y| (rate * y, 0.0));
    let (v, _) = measure(&lines, SOFT);
    for l in 0..3 {
        for k in -5..5 {
            let m = mesh(&v, l, k);
            // v̄x at the bin centre, ∂v̄x/∂y from the shifted bins, Dxy half of it.
            assert!(
                (m.vx - rate * m.y).abs() < 1e-15,
                "vx {} at y {}",
                m.vx,
                m.y
            );
            assert!((m.dvx_dy - rate).abs() < 1e-14, "dvx_dy {}", m.dvx_dy);
            assert!(m.dvy_dx.abs() < 1e-15);
            assert!((m.dxy - rate / 2.0).abs() < 1e-14);
            // u = ±rate/2 about the mesh mean: Tg = Σ u²/(2N) = rate²/8;
            // kinetic σxx = Σ u²/A = 8 (rate/2)²/10.
            assert!((m.tg - rate * rate / 8.0).abs() < 1e-17, "tg {}", m.tg);
            assert!((m.sxx - 8.0 * rate * rate / 4.0 / 10.0).abs() < 1e-17);
            assert!(m.syy.abs() < 1e-30 && m.sxy.abs() < 1e-30);
        }
    }
}

#[test]
fn shear_along_x_uses_the_half_layers() {
    let rate = -0.02;
    let (lines, _) = lattice(|x, _| (0.0, rate * x));
    let (v, _) = measure(&lines, SOFT);
    for l in 0..3 {
        for k in -5..5 {
            let m = mesh(&v, l, k);
            assert!((m.dvy_dx - rate).abs() < 1e-14, "dvy_dx {}", m.dvy_dx);
            assert!(m.dvx_dy.abs() < 1e-15);
            assert!((m.dxy - rate / 2.0).abs() < 1e-14);
            assert!((m.vy - rate * m.x).abs() < 1e-15);
        }
    }
}

#[test]
fn compressed_chains_have_the_virial_of_their_springs() {
    let kn = 1000.0;
    let (s, delta) = (0.95, 0.05);
    let f = kn * delta;
    let mut lines = String::new();
    // Five grains in a row inside mesh (a, k = 0): four contacts, all inside.
    for i in 0..5 {
        lines += &grain(i, 0.6 + s * i as f64, 0.5, 0.0, 0.0, 1.0, 1.0, "jet");
    }
    // A pair across the boundary between (a) and (b) at k = 2: half to each.
    lines += &grain(10, 4.5, 4.5, 0.0, 0.0, 1.0, 1.0, "jet");
    lines += &grain(11, 4.5 + s, 4.5, 0.0, 0.0, 1.0, 1.0, "jet");
    // A diagonal pair in mesh (b, k = −3): off-diagonal virial.
    let c = s / 2f64.sqrt();
    lines += &grain(20, 7.0, -5.0, 0.0, 0.0, 1.0, 1.0, "jet");
    lines += &grain(21, 7.0 + c, -5.0 + c, 0.0, 0.0, 1.0, 1.0, "jet");
    // A jet grain pressed on a fixed grain at x < 0: only the jet grain's half counts.
    lines += &grain(30, -0.3, -3.0, 0.0, 0.0, 1.0, 1.0, "fixed");
    lines += &grain(31, -0.3 + s, -3.0, 0.0, 0.0, 1.0, 1.0, "jet");
    let (v, acc) = measure(&lines, SOFT);
    let area = 10.0;
    let tol = 1e-9 * f * s / area;

    let a0 = mesh(&v, 0, 0);
    assert!((a0.sxx - 4.0 * f * s / area).abs() < tol, "sxx {}", a0.sxx);
    assert!(a0.syy.abs() < tol && a0.sxy.abs() < tol);
    assert!((a0.p - 2.0 * f * s / area).abs() < tol);
    assert!((a0.z - 8.0 / 5.0).abs() < 1e-15);
    assert_eq!(a0.no_contact, 0.0);

    let (a2, b2) = (mesh(&v, 0, 2), mesh(&v, 1, 2));
    for m in [a2, b2] {
        assert!((m.sxx - 0.5 * f * s / area).abs() < tol, "sxx {}", m.sxx);
        assert_eq!(m.z, 1.0);
    }

    // Along the diagonal n = (1, 1)/√2: F = f n, r = s n, so every
    // component of F ⊗ r is f s / 2.
    let b3 = mesh(&v, 1, -3);
    for comp in [b3.sxx, b3.syy, b3.sxy, b3.syx] {
        assert!((comp - 0.5 * f * s / area).abs() < tol, "{comp}");
    }

    let wall = mesh(&v, 0, -2);
    assert_eq!(wall.n, 1, "the fixed grain belongs to no mesh");
    assert!((wall.sxx - 0.5 * f * s / area).abs() < tol);
    assert_eq!(wall.z, 1.0);

    // Grain count over all meshes: every jet grain, not the fixed one.
    let n: u64 = acc.main.iter().map(|m| m.n).sum();
    assert_eq!(n, 10);
}

#[test]
fn mesh_edges_follow_the_half_open_intervals() {
    let g = geometry();
    assert_eq!(g.layer(0.0), None);
    assert_eq!(g.layer(5.0), Some(0));
    assert_eq!(g.layer(5.0 + 1e-12), Some(1));
    assert_eq!(g.layer(15.0), Some(2));
    assert_eq!(g.layer(15.1), None);
    assert_eq!(g.bin(0.0), Some(4), "y = 0 is in −Δy < y ≤ 0");
    assert_eq!(g.bin(-10.0), None);
    assert_eq!(g.bin(-9.99), Some(0));
    assert_eq!(g.bin(10.0), Some(9));
    assert_eq!(g.shifted_bin(0.0), Some(5));
    assert_eq!(g.shifted_bin(1.0), Some(5), "(−Δy/2, Δy/2] holds Δy/2");
    assert_eq!(g.shifted_bin(1.0 + 1e-12), Some(6));
    assert_eq!(g.shifted_bin(11.0), Some(10));
    assert_eq!(g.shifted_bin(-11.0), None);
    assert_eq!(g.half_layer(2.5), Some(0));
    assert_eq!(g.half_layer(2.6), Some(1));
}

/// Sampling reads the state and never changes the trajectory: a job run with
/// its measurement ends in exactly the state of the bare integration.
#[test]
fn measuring_leaves_the_trajectory_untouched() {
    use granjet::engine::run::{run_in_dir, RunContext};
    use granjet::engine::state::JobState;
    use granjet::scene::build::Scene;
    use granjet::scene::job::JobSpec;
    use granjet::store::checkpoint::CheckpointDir;
    let dir = tempfile::tempdir().unwrap();
    let job = dir.path().join("j.toml");
    std::fs::write(
        &job,
        "seed = 3\n[scene.jet]\nphi0 = 0.8\ngrains = 200\nr_jet = 4.0\n[material]\ntc = 0.1\ne = 0.75\nmu_p = 0.4\n[run]\nt_end = 12.0\n[measure]\nwindow = [4.0, 12.0]\ninterval = 0.25\n",
    )
    .unwrap();
    let spec = JobSpec::load(&job).unwrap();
    let scene = Scene::build(&spec, &job).unwrap();
    let mut bare = scene.system.clone();
    bare.run(scene.steps);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let out = dir.path().join("out");
    let ctx = RunContext {
        dir: &out,
        id: "test",
        stop: &stop,
        progress: &|_, _, _| {},
        pool: None,
        checkpoint_every: None,
    };
    run_in_dir(&spec, &scene, &ctx).unwrap();
    let st: JobState = CheckpointDir::new(out.join("checkpoints"))
        .load_latest(granjet::PHYSICS_VERSION, "test")
        .unwrap()
        .unwrap()
        .state;
    assert_eq!(st.system.step, bare.step);
    assert_eq!(
        st.system.grains, bare.grains,
        "same grains, same order, same bits"
    );
    assert_eq!(st.system.nlist.xi, bare.nlist.xi);
    let m = st.measure.expect("a jet job measures");
    assert_eq!(
        m.halves[0].samples + m.halves[1].samples,
        32,
        "8 d/u0 every 0.25"
    );
    assert_eq!(m.halves[0].samples, 16);
    assert_eq!(m.tg_series.len(), 49, "t = 0, 0.25, …, 12");
}
