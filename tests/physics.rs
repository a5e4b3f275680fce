//! The analytic physics tests of model.md, each against a formula with a
//! stated tolerance. Scenes are grain lists, through the same path users take.

mod common;

use common::collision::{two_jump_bound, worst_errors};
use common::{grain, grain_scene, state};
use granjet::dem::material::tc_e_from_kn_eta;
use granjet::math::V2;

#[test]
fn binary_collisions_every_species_pair_ab2() {
    // model.md: over the phase of contact start at Δt = 0.02 tc, the worst
    // |Δe/e| ≤ ηn Δt / M (1.15 %); the duration is within 0.5 % of tc.
    for (da, db, label) in [
        (1.0, 1.0, "large-large"),
        (1.0, 0.8, "large-small"),
        (0.8, 0.8, "small-small"),
    ] {
        let (we, wt, wb) = worst_errors(da, db, 1.0, "jet", 0.02, false, "ab2");
        assert!(
            wb <= 1.0,
            "{label}: worst |Δe/e| = {we:.5} is {wb:.3} of ηnΔt/M"
        );
        assert!(wt <= 0.005, "{label}: worst |Δtc/tc| = {wt:.5}");
        // Exit phase free as well: the two-jump bound.
        let (we, wt, wb) = worst_errors(da, db, 1.0, "jet", 0.02, true, "ab2");
        assert!(
            wb <= two_jump_bound(0.75),
            "{label}: worst |Δe/e| = {we:.5} is {wb:.3} of ηnΔt/M"
        );
        assert!(wt <= 0.005, "{label}: worst |Δtc/tc| = {wt:.5}");
    }
}

#[test]
fn binary_collision_converges_first_and_second_order() {
    // Worst-case restitution error halves with Δt (first order: the dashpot
    // force jumps at contact); the duration error quarters (second order, AB2).
    let steps = [0.04, 0.02, 0.01, 0.005];
    let errs: Vec<(f64, f64, f64)> = steps
        .iter()
        .map(|&h| worst_errors(1.0, 1.0, 1.0, "jet", h, true, "ab2"))
        .collect();
    for (h, e) in steps.iter().zip(&errs) {
        eprintln!(
            "dt/tc = {h}: worst |de/e| = {:.5} ({:.3} of eta_n dt/M), worst |dtc/tc| = {:.6}",
            e.0, e.2, e.1
        );
    }
    for w in errs.windows(2) {
        let re = w[0].0 / w[1].0;
        let rt = w[0].1 / w[1].1;
        assert!(
            (1.6..2.5).contains(&re),
            "restitution error ratio {re:.3} ({errs:?})"
        );
        assert!(
            (3.0..5.5).contains(&rt),
            "duration error ratio {rt:.3} ({errs:?})"
        );
    }
}

#[test]
fn jet_grain_hits_a_free_wall_grain() {
    // Tether and bonds off (none listed): a wall grain of mass 2 is a free
    // partner, so the formulas hold with M = 2/3.
    let (tc, _) = tc_e_from_kn_eta(498.0, 2.88, 2.0 / 3.0);
    assert!(
        tc > 0.11,
        "the heavier partner lengthens the contact: tc = {tc}"
    );
    let (we, wt, wb) = worst_errors(1.0, 1.0, 2.0, "wall", 0.02, false, "ab2");
    assert!(wb <= 1.0, "worst |Δe/e| = {we} is {wb:.3} of ηnΔt/M");
    assert!(wt <= 0.005, "worst |Δtc/tc| = {wt}");
    let (we, _, wb) = worst_errors(1.0, 1.0, 2.0, "wall", 0.02, true, "ab2");
    assert!(
        wb <= two_jump_bound(0.75),
        "worst |Δe/e| = {we} is {wb:.3} of ηnΔt/M"
    );
}

/// A jet grain held between two fixed grains, always in contact on both sides:
/// an undamped oscillator with ω² = 2 kn / m.
fn caged_oscillator(scheme: &str) -> granjet::scene::build::Scene {
    let delta0 = 0.05;
    let omega = (2.0f64 * 498.0).sqrt();
    // Amplitude 0.1 δ0: it may grow 20-fold (AB2) before a contact could open.
    let v = 0.1 * delta0 * omega;
    let list = format!(
        "{}{}{}",
        grain(0, 0.0, 0.0, v, 0.0, 1.0, 1.0, "jet"),
        grain(1, -(1.0 - delta0), 0.0, 0.0, 0.0, 1.0, 1.0, "fixed"),
        grain(2, 1.0 - delta0, 0.0, 0.0, 0.0, 1.0, 1.0, "fixed")
    );
    let job = format!(
        "[material]\nkn = 498.0\neta_n = 0.0\n[integrator]\nscheme = \"{scheme}\"\n[run]\nt_end = 1e9\n"
    );
    grain_scene(&list, &job).1
}

#[test]
fn velocity_verlet_elastic_energy_is_bounded() {
    let mut scene = caged_oscillator("velocity-verlet");
    let sys = &mut scene.system;
    let w_dt = (2.0f64 * 498.0).sqrt() * sys.dt;
    let e0 = oscillation_energy(sys);
    let mut worst: f64 = 0.0;
    let (mut first, mut last) = (0.0, 0.0);
    // 10⁶ steps, sampled every 37 steps (incommensurate with the period of
    // about 100 steps) in 100 blocks.
    let (blocks, per_block) = (100, 270);
    for b in 0..blocks {
        let mut mean = 0.0;
        for _ in 0..per_block {
            sys.run(37);
            let e = oscillation_energy(sys);
            worst = worst.max((e - e0).abs() / e0);
            mean += e / per_block as f64;
        }
        if b == 0 {
            first = mean;
        }
        last = mean;
    }
    // Verlet conserves a shadow energy: the energy fluctuates by O((ωΔt)²)
    // and does not drift.
    assert!(
        worst < w_dt * w_dt,
        "max |ΔE/E| = {worst:e}, (ωΔt)² = {:e}",
        w_dt * w_dt
    );
    assert!(
        ((last - first) / e0).abs() < 1e-4,
        "drift {:e}",
        (last - first) / e0
    );
}

/// Energy of the caged oscillation: the total less the prestress `kn δ0²` of
/// the two springs at rest.
fn oscillation_energy(sys: &mut granjet::dem::system::System) -> f64 {
    sys.energy().total() - 498.0 * 0.05 * 0.05
}

#[test]
fn ab2_elastic_energy_grows_at_the_predicted_rate() {
    // AB2's principal root has |ζ| ≈ 1 + θ⁴/4 (θ = ωΔt): that is model.md's
    // factor, and it applies to the amplitude; the energy, quadratic in it,
    // grows by |ζ|² ≈ 1 + θ⁴/2 per step. Assert the measured rate against the
    // exact root, and the root against its leading term.
    let mut scene = caged_oscillator("ab2");
    let sys = &mut scene.system;
    let theta = (2.0f64 * 498.0).sqrt() * sys.dt;
    let predicted = common::ab2::energy_factor(theta).ln();
    assert!(((predicted / (theta.powi(4) / 2.0)) - 1.0).abs() < 0.02);
    sys.run(1000);
    let (n1, e1) = (sys.step, oscillation_energy(sys));
    sys.run(100_000);
    let (n2, e2) = (sys.step, oscillation_energy(sys));
    // Energy oscillates within a period by O(θ²) of itself; 10⁵ steps apart
    // that moves the rate by < 1e-8 relative to the growth measured.
    let rate = (e2 / e1).ln() / (n2 - n1) as f64;
    assert!(
        ((rate - predicted) / predicted).abs() < 0.01,
        "measured {rate:e} per step, predicted {predicted:e}"
    );
}

#[test]
fn closed_cluster_conserves_momentum_and_torque_balance() {
    // 25 jet grains of both sizes on a tight grid with random velocities and
    // spins, frictional and damped: pair forces only.
    let mut rng = granjet::dem::rng::Rng::new(11);
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    let mut list = String::new();
    for k in 0..25u64 {
        let (i, j) = (k % 5, k / 5);
        let d = if k % 2 == 0 { 1.0 } else { 0.8 };
        list += &format!(
            "{{\"grain\": {{\"id\": {k}, \"x\": {}, \"y\": {}, \"vx\": {}, \"vy\": {}, \"omega\": {}, \"diameter\": {d}, \"mass\": 1, \"kind\": \"jet\"}}}}\n",
            0.92 * i as f64 + 0.02 * u(),
            0.92 * j as f64 + 0.02 * u(),
            u(),
            u(),
            4.0 * u()
        );
    }
    let (_c, mut scene) = grain_scene(&list, "[material]\ntc = 0.1\ne = 0.75\nmu_p = 0.4\n");
    let sys = &mut scene.system;
    let p0 = sys.momentum();
    let scale: f64 = sys.grains.vel.iter().map(|v| v.norm()).sum();
    let mut checked = 0;
    for _ in 0..40 {
        sys.run(50);
        let p = sys.momentum();
        assert!((p - p0).norm() <= 1e-13 * scale, "ΔP = {:?}", p - p0);
        // Torque balance at this state: Σ(r × F + τ) over all grains equals Σ −δ Ft.
        let mut probe = sys.clone();
        probe.evaluate_forces();
        let (f, torque) = probe.force_and_torque_totals();
        let lever = probe.contact_lever_torque();
        if lever != 0.0 {
            checked += 1;
        }
        assert!(f.norm() <= 1e-11, "net force {f:?}");
        assert!(
            (torque - lever).abs() <= 1e-10 * (1.0 + lever.abs()),
            "torque {torque:e} vs −δFt sum {lever:e}"
        );
    }
    assert!(
        checked > 10,
        "the cluster must have frictional contacts ({checked})"
    );
}

#[test]
fn sliding_disk_ends_rolling_at_two_thirds() {
    // Disk R = 0.5, m = 1, g = 1 (body force), μp = 0.2 on a flat test plane,
    // resting at its equilibrium overlap mg/kn, launched at v0 = 1 without spin.
    // Coulomb: slip stops at t* = v0 / (3 μ g), then v = 2 v0 / 3.
    let (kn, mu, v0) = (498.0, 0.2, 1.0);
    let y = 0.5 - 1.0 / kn;
    let list = format!(
        "{{\"header\": {{\"version\": 1, \"plane\": {{\"point\": [0, 0], \"normal\": [0, 1]}}}}}}\n\
         {{\"grain\": {{\"id\": 0, \"x\": 0, \"y\": {y}, \"vx\": {v0}, \"diameter\": 1, \"mass\": 1, \"kind\": \"jet\", \"body_force\": [0, -1]}}}}\n"
    );
    let (_c, mut scene) = grain_scene(
        &list,
        &format!("[material]\nkn = {kn}\neta_n = 2.88\nmu_p = {mu}\n"),
    );
    let sys = &mut scene.system;
    let slip = |sys: &mut granjet::dem::system::System| {
        let (_, v, w) = state(sys, 0);
        v.x + 0.5 * w
    };
    let t_star = v0 / (3.0 * mu);
    let mut prev = slip(sys);
    let mut t_stop = None;
    while sys.time() < 2.0 * t_star {
        let t = sys.time();
        sys.run(1);
        let s = slip(sys);
        if t_stop.is_none() && prev > 0.0 && s <= 0.0 {
            t_stop = Some(t + sys.dt * prev / (prev - s));
        }
        prev = s;
    }
    let t_stop = t_stop.expect("slip stops");
    assert!(
        ((t_stop - t_star) / t_star).abs() < 0.01,
        "slip stopped at {t_stop}, Coulomb {t_star}"
    );
    sys.run(5000);
    let (_, v, w) = state(sys, 0);
    assert!(
        (v.x - 2.0 / 3.0).abs() < 0.005 * 2.0 / 3.0,
        "final speed {}",
        v.x
    );
    assert!(
        (v.x + 0.5 * w).abs() < 1e-3,
        "rolling without slip: {}",
        v.x + 0.5 * w
    );
}

#[test]
fn tethered_target_deflects_f_over_kw() {
    // 67 wall grains as the jet scene's target, each pushed by F along −x.
    let (kw, f) = (10.0, 0.3);
    let eta_w = 5.0 * 2.88;
    let mut list = String::new();
    for k in 0..67u64 {
        let y = -33.0 + k as f64;
        list += &format!(
            "{{\"grain\": {{\"id\": {k}, \"x\": -0.5, \"y\": {y}, \"diameter\": 1, \"mass\": 1, \"kind\": \"wall\", \"body_force\": [{}, 0]}}}}\n",
            -f
        );
        list += &format!("{{\"tether\": {{\"grain\": {k}, \"k\": {kw}, \"eta\": {eta_w}}}}}\n");
        if k > 0 {
            list += &format!("{{\"bond\": {{\"a\": {}, \"b\": {k}, \"k\": {kw}, \"eta\": {eta_w}, \"rest\": 1.0}}}}\n", k - 1);
        }
    }
    let (_c, mut scene) = grain_scene(&list, "[material]\nkn = 498.0\neta_n = 2.88\n");
    let sys = &mut scene.system;
    sys.run(40_000); // t = 80: the slowest mode (rate kw/ηw ≈ 0.7) has decayed by e^-55.
    for k in 0..67u32 {
        let (p, _, _) = state(sys, k);
        let want = V2::new(-0.5 - f / kw, -33.0 + k as f64);
        assert!(
            (p - want).norm() < 1e-9,
            "grain {k} at {p:?}, expected {want:?}"
        );
    }
}
