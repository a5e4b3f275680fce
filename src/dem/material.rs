//! Contact material: the linear spring–dashpot law and its two descriptions,
//! `(kn, ηn)` or `(tc, e)`, related through the reduced mass of two grains.

use crate::math::Real;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// The reduced mass `M = m/2` of two grains of unit mass, in which the
/// contact time and restitution of a material are quoted.
pub const REFERENCE_REDUCED_MASS: Real = 0.5;

/// Fully resolved contact coefficients of a scene (all in reduced units).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Normal spring stiffness `kn` (m u0²/d²).
    pub kn: Real,
    /// Normal dashpot coefficient `ηn` (m u0/d).
    pub eta_n: Real,
    /// Tangential spring stiffness `kt` (model: `0.2 kn`).
    pub kt: Real,
    /// Tangential dashpot coefficient `ηt` (model: `0.5 ηn`).
    pub eta_t: Real,
    /// Grain friction coefficient `μp`; 0 selects the frictionless law.
    pub mu_p: Real,
}

impl Material {
    /// A material from `(kn, ηn)`, with the model's ratios `kt = 0.2 kn`, `ηt = 0.5 ηn`.
    pub fn from_kn_eta(kn: Real, eta_n: Real, mu_p: Real) -> Self {
        Material {
            kn,
            eta_n,
            kt: 0.2 * kn,
            eta_t: 0.5 * eta_n,
            mu_p,
        }
    }

    /// A material from the binary-collision time `tc` and restitution `e`
    /// for two grains of unit mass.
    pub fn from_tc_e(tc: Real, e: Real, mu_p: Real) -> Self {
        let (kn, eta_n) = kn_eta_from_tc_e(tc, e, REFERENCE_REDUCED_MASS);
        Self::from_kn_eta(kn, eta_n, mu_p)
    }

    /// True when the scene needs tangential history and rotation.
    pub fn is_frictional(&self) -> bool {
        self.mu_p > 0.0
    }

    /// Contact time and restitution of two unit-mass grains.
    pub fn tc_e(&self) -> (Real, Real) {
        tc_e_from_kn_eta(self.kn, self.eta_n, REFERENCE_REDUCED_MASS)
    }
}

/// `(tc, e)` of a linear spring–dashpot for reduced mass `m_red`:
/// `ω0² = kn/M`, `γ = ηn/(2M)`, `tc = π/√(ω0² − γ²)`, `e = exp(−γ tc)`.
/// Returns `(inf, 0)` for an overdamped contact.
pub fn tc_e_from_kn_eta(kn: Real, eta_n: Real, m_red: Real) -> (Real, Real) {
    let w02 = kn / m_red;
    let g = eta_n / (2.0 * m_red);
    let w2 = w02 - g * g;
    if w2 <= 0.0 {
        return (Real::INFINITY, 0.0);
    }
    let tc = PI / w2.sqrt();
    (tc, (-g * tc).exp())
}

/// The inverse of [`tc_e_from_kn_eta`]: `γ = −ln e / tc`,
/// `kn = M ((π/tc)² + γ²)`, `ηn = 2 M γ`.
pub fn kn_eta_from_tc_e(tc: Real, e: Real, m_red: Real) -> (Real, Real) {
    let g = -e.ln() / tc;
    let w = PI / tc;
    (m_red * (w * w + g * g), 2.0 * m_red * g)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn source_rows_round_trip() {
        // The first row of the source: kn = 4.98e2, ηn = 2.88 gives tc = 0.10, e = 0.75.
        let (tc, e) = tc_e_from_kn_eta(4.98e2, 2.88, 0.5);
        assert!((tc - 0.1).abs() < 1e-3, "tc = {tc}");
        assert!((e - 0.75).abs() < 1e-3, "e = {e}");
        let (kn, eta) = kn_eta_from_tc_e(0.1, 0.75, 0.5);
        assert!((kn - 497.6).abs() < 0.1 && (eta - 2.877).abs() < 1e-3);
        let (tc2, e2) = tc_e_from_kn_eta(kn, eta, 0.5);
        assert!((tc2 - 0.1).abs() < 1e-12 && (e2 - 0.75).abs() < 1e-12);
    }

    #[test]
    fn inconsistent_row_of_the_source() {
        // The printed μp = 1.0 pair does not give its stated tc = 0.01, e = 0.75.
        let (tc, e) = tc_e_from_kn_eta(7.96e2, 10.15, 0.5);
        assert!((tc - 0.081).abs() < 1e-3, "tc = {tc}");
        assert!((e - 0.44).abs() < 0.01, "e = {e}");
        let (kn, eta) = kn_eta_from_tc_e(0.01, 0.75, 0.5);
        assert!((kn / 4.98e4 - 1.0).abs() < 2e-3 && (eta - 28.8).abs() < 0.05);
    }
}
