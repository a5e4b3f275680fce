//! Head-on binary collisions of two free grains, measured from interpolated
//! `δ = 0` crossings, and their worst errors over a scan of the contact's
//! phase between steps. Shared by `tests/physics.rs` and
//! `benches/accuracy.rs`.
//!
//! Material: kn = 498, ηn = 2.88 (tc = 0.1, e = 0.75 for two unit masses).
#![allow(dead_code)]

use super::{grain, grain_scene, state};
use granjet::dem::material::tc_e_from_kn_eta;

/// A head-on collision measured from interpolated `δ = 0` crossings.
pub struct Collision {
    /// Contact duration (d/u0).
    pub duration: f64,
    /// Restitution coefficient.
    pub restitution: f64,
}

/// Two grains (diameters `da`, `db`; masses 1, `mb`) on the x axis approaching at relative speed 1; contact starts a
/// fraction `phase` of a step after step 5. `kind_b` is `jet` or `wall`.
pub fn collide(
    da: f64,
    db: f64,
    mb: f64,
    kind_b: &str,
    dt_over_tc: f64,
    phase: f64,
    scheme: &str,
) -> Collision {
    let ma = 1.0;
    let rs = 0.5 * (da + db);
    // kn = 498, eta_n = 2.88: tc = 0.1 for two unit masses; dt from dt/tc.
    let (tc0, _) = tc_e_from_kn_eta(498.0, 2.88, 0.5);
    let dt = dt_over_tc * tc0;
    let gap = (5.0 + phase) * dt;
    // Grain a moves at +1/2, b at −1/2 (momentum zero for equal masses; otherwise fine too).
    let list = format!(
        "{}{}",
        grain(0, -0.5 * (rs + gap), 0.0, 0.5, 0.0, da, ma, "jet"),
        grain(1, 0.5 * (rs + gap), 0.0, -0.5, 0.0, db, mb, kind_b)
    );
    // The exit-phase scan of `worst_errors` lengthens Δt a little: past the
    // job bound at Δt/tc = 0.1 (benches/accuracy.rs), allow it explicitly.
    let allow = dt_over_tc > granjet::scene::job::MAX_DT_OVER_TC;
    let job = format!(
        "[material]\nkn = 498.0\neta_n = 2.88\n[integrator]\nscheme = \"{scheme}\"\ndt_over_tc = {dt_over_tc}\nallow_dt_over_tc_above_bound = {allow}\n[run]\nt_end = 1.0\n"
    );
    let (_case, mut scene) = grain_scene(&list, &job);
    let sys = &mut scene.system;
    assert!((sys.dt - dt).abs() < 1e-15);
    let overlap = |sys: &mut granjet::dem::system::System| {
        let (pa, _, _) = state(sys, 0);
        let (pb, _, _) = state(sys, 1);
        rs - (pb - pa).norm()
    };
    let mut prev = overlap(sys);
    let (mut t_in, mut t_out) = (None, None);
    let mut g_before = None;
    for _ in 0..100_000 {
        let (_, va, _) = state(sys, 0);
        let (_, vb, _) = state(sys, 1);
        let t = sys.time();
        sys.run(1);
        let d = overlap(sys);
        if t_in.is_none() && prev <= 0.0 && d > 0.0 {
            t_in = Some(t + dt * (-prev) / (d - prev));
            g_before = Some((va - vb).x);
        }
        if t_in.is_some() && prev > 0.0 && d <= 0.0 {
            t_out = Some(t + dt * prev / (prev - d));
            break;
        }
        prev = d;
    }
    sys.run(2);
    let (_, va, _) = state(sys, 0);
    let (_, vb, _) = state(sys, 1);
    Collision {
        duration: t_out.expect("contact ended") - t_in.expect("contact started"),
        restitution: -(va - vb).x / g_before.unwrap(),
    }
}

/// Worst relative errors of e and tc over a scan of where the contact starts
/// between two steps (16 phases). With `sweep_exit`, also over where it ends:
/// the exit phase is the entry phase plus the fractional part of `tc/Δt`, so
/// the scan repeats for 8 time steps with `tc/Δt` lowered by `j/8`
/// (`Δt` at most 2.5 % larger than nominal at `h = 0.02`). Returns the worst
/// `|Δe/e|`, the worst `|Δtc/tc|` and the worst `|Δe/e| / (ηn Δt/M)`.
/// `scheme` is a job file's `integrator.scheme` (`ab2`, `velocity-verlet`).
pub fn worst_errors(
    da: f64,
    db: f64,
    mb: f64,
    kind: &str,
    h: f64,
    sweep_exit: bool,
    scheme: &str,
) -> (f64, f64, f64) {
    let m_red = mb / (1.0 + mb);
    let (tc, e) = tc_e_from_kn_eta(498.0, 2.88, m_red);
    let (tc2, _) = tc_e_from_kn_eta(498.0, 2.88, 0.5);
    let (mut we, mut wt, mut wb) = (0.0f64, 0.0f64, 0.0f64);
    for j in 0..if sweep_exit { 8 } else { 1 } {
        // Δt_j/tc2 such that tc/Δt_j = tc/(h tc2) − j/8 (tc2: the material's tc, unit masses).
        let steps = tc / (h * tc2) - j as f64 / 8.0;
        let hj = tc / steps / tc2;
        let bound = 2.88 * hj * tc2 / m_red;
        for k in 0..16 {
            let c = collide(da, db, mb, kind, hj, (k as f64 + 0.5) / 16.0, scheme);
            let err = (c.restitution - e).abs() / e;
            we = we.max(err);
            wb = wb.max(err / bound);
            wt = wt.max((c.duration - tc).abs() / tc);
        }
    }
    (we, wt, wb)
}

/// The worst `|Δe/e|` in units of `ηn Δt/M` when entry and exit phases are
/// free: each dashpot jump (`ηn v` at entry, `ηn e v` at exit) is integrated
/// by AB2 with an impulse error of up to `±Δt/2` times the jump, so
/// `|Δe/e| ≤ (ηn Δt / 2M)(1/e + 1)` to first order.
pub fn two_jump_bound(e: f64) -> f64 {
    0.5 * (1.0 / e + 1.0)
}
