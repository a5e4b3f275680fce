//! Kinetic-theory comparison functions for 2D frictionless disks with normal
//! restitution coefficient `e`.
//!
//! All functions are dimensionless: `phi` is the area fraction, `e` the restitution
//! coefficient (physically `0 <= e <= 1`). Stress and dissipation coefficients are
//! normalised with the particle mass `m`, diameter `d` and granular temperature `Tg`
//! as usual (pressure-like quantities scale as `rho_p Tg`, dissipation as
//! `rho_p Tg^(3/2)/d`).
//!
//! The radial distribution function at contact, [`g`], follows the 2D form
//! `(1 - 0.436 phi)/(1 - phi)^2` below `PHI_F` and is continued with a divergence at
//! the random-close-packing fraction `PHI_C` above it. For `phi >= PHI_C` (and for
//! `phi < 0` or non-finite `phi`) [`g`] returns **NaN**, which propagates through all
//! other functions.

use std::f64::consts::PI;

/// Area fraction at which the radial distribution function diverges (random close packing in 2D).
pub const PHI_C: f64 = 0.82;
/// Area fraction above which `g` switches to the form diverging at `PHI_C` (freezing point).
pub const PHI_F: f64 = 0.69;

/// Radial distribution function at contact, `g(phi)` (dimensionless).
///
/// * `0 <= phi < PHI_F`: `(1 - 0.436 phi)/(1 - phi)^2`
/// * `PHI_F <= phi < PHI_C`: `(1 - 0.436 phi)(PHI_C - PHI_F)/((1 - PHI_F)^2 (PHI_C - phi))`
/// * otherwise (`phi >= PHI_C`, `phi < 0`, NaN): returns `f64::NAN`.
///
/// The two branches coincide at `phi = PHI_F`, so `g` is continuous there; `g(0) = 1`.
pub fn g(phi: f64) -> f64 {
    if !(0.0..PHI_C).contains(&phi) {
        f64::NAN
    } else if phi < PHI_F {
        (1.0 - 0.436 * phi) / ((1.0 - phi) * (1.0 - phi))
    } else {
        (1.0 - 0.436 * phi) * (PHI_C - PHI_F) / ((1.0 - PHI_F) * (1.0 - PHI_F) * (PHI_C - phi))
    }
}

/// Dimensionless shear-viscosity coefficient (without the collisional-transfer
/// `g`-proportional term):
/// `f_sigma0 = 2 (1 + (1+e) phi g/2)(1 + (3e-1)(1+e) phi g/4) / (sqrt(pi) (7-3e) g)`.
pub fn f_sigma0(phi: f64, e: f64) -> f64 {
    let gg = g(phi);
    let q = phi * gg;
    2.0 * (1.0 + 0.5 * (1.0 + e) * q) * (1.0 + 0.25 * (3.0 * e - 1.0) * (1.0 + e) * q)
        / (PI.sqrt() * (7.0 - 3.0 * e) * gg)
}

/// Full dimensionless shear-viscosity coefficient
/// `f_sigma = f_sigma0 + 2 (1+e) g / pi^(3/2)`.
pub fn f_sigma(phi: f64, e: f64) -> f64 {
    f_sigma0(phi, e) + 2.0 * (1.0 + e) * g(phi) / PI.powf(1.5)
}

/// Dimensionless collisional dissipation-rate coefficient
/// `f_Tg = 16 (1 - e^2) phi^2 g / pi^(3/2)`.
pub fn f_tg(phi: f64, e: f64) -> f64 {
    16.0 * (1.0 - e * e) * phi * phi * g(phi) / PI.powf(1.5)
}

/// `m d^2 Dxy^2 / Tg = f_Tg / f_sigma`, from the steady energy balance
/// `eta Dxy^2 = Gamma` (viscous heating equals collisional dissipation), where
/// `Dxy` is the shear rate.
pub fn dxy2_over_tg(phi: f64, e: f64) -> f64 {
    f_tg(phi, e) / f_sigma(phi, e)
}

/// The `phi -> PHI_C` limit of [`dxy2_over_tg`] (where `g` diverges):
/// `64 (7-3e)(1-e) PHI_C^2 / (PHI_C^2 pi (3e-1)(1+e) + 8 (7-3e))`.
/// Equals about `1.199` at `e = 0.75`.
pub fn dxy2_over_tg_limit(e: f64) -> f64 {
    let p2 = PHI_C * PHI_C;
    64.0 * (7.0 - 3.0 * e) * (1.0 - e) * p2
        / (p2 * PI * (3.0 * e - 1.0) * (1.0 + e) + 8.0 * (7.0 - 3.0 * e))
}

/// Dimensionless conductivity-like coefficient
/// `kappa = 16 (1 + (3/8) phi g (1+e)^2 (2e-1)) / ((1+e)(19-15e) sqrt(pi))`.
pub fn kappa(phi: f64, e: f64) -> f64 {
    16.0 * (1.0 + 0.375 * phi * g(phi) * (1.0 + e) * (1.0 + e) * (2.0 * e - 1.0))
        / ((1.0 + e) * (19.0 - 15.0 * e) * PI.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    #[test]
    fn limit_value_at_e_075() {
        assert!(
            (dxy2_over_tg_limit(0.75) - 1.199).abs() < 1e-3,
            "{}",
            dxy2_over_tg_limit(0.75)
        );
    }

    #[test]
    fn approaches_limit_near_phi_c() {
        for e in [0.5, 0.75, 0.9, 0.99] {
            let v = dxy2_over_tg(PHI_C - 1e-9, e);
            assert!(rel(v, dxy2_over_tg_limit(e)) < 1e-6, "e={e}: {v}");
        }
    }

    #[test]
    fn g_properties() {
        assert_eq!(g(0.0), 1.0);
        let below = (1.0 - 0.436 * PHI_F) / (1.0 - PHI_F).powi(2);
        assert!(rel(g(PHI_F), below) < 1e-12);
        let just_below = g(PHI_F - 1e-15);
        assert!(rel(just_below, g(PHI_F)) < 1e-12);
        assert!(g(PHI_C).is_nan() && g(0.9).is_nan() && g(-0.1).is_nan() && g(f64::NAN).is_nan());
        assert!(g(PHI_C - 1e-6) > 1e4);
        assert_eq!(f_tg(0.0, 0.7), 0.0);
    }

    #[test]
    fn spot_values() {
        let (phi, e) = (0.5_f64, 0.8_f64);
        // g = (1 - 0.218)/0.25 = 3.128
        let gv = 0.782 / 0.25;
        assert!(rel(g(phi), gv) < 1e-12);
        // Dense branch spot value at phi = 0.75: 0.673 * 0.13 / (0.0961 * 0.07)
        assert!(rel(g(0.75), 0.673 * 0.13 / (0.0961 * 0.07)) < 1e-12);

        let sp = std::f64::consts::PI.sqrt();
        let p32 = std::f64::consts::PI * sp;
        let q = phi * gv; // 1.564
                          // Expanded: (1 + A q)(1 + B q) = 1 + (A+B) q + A B q^2, A = (1+e)/2, B = (3e-1)(1+e)/4
        let a = 0.9;
        let b = 1.4 * 1.8 / 4.0;
        let fs0 = 2.0 * (1.0 + (a + b) * q + a * b * q * q) / (sp * 4.6 * gv);
        assert!(rel(f_sigma0(phi, e), fs0) < 1e-12);
        let fs = fs0 + 3.6 * gv / p32;
        assert!(rel(f_sigma(phi, e), fs) < 1e-12);
        let ft = 16.0 * 0.36 * 0.25 * gv / p32;
        assert!(rel(f_tg(phi, e), ft) < 1e-12);
        assert!(rel(dxy2_over_tg(phi, e), ft / fs) < 1e-12);
        // kappa = 16/(1.8 * 7 * sqrt(pi)) + 16 * 0.375 * q * 3.24 * 0.6 / (1.8 * 7 * sqrt(pi))
        let kap = (16.0 + 6.0 * q * 1.944) / (12.6 * sp);
        assert!(rel(kappa(phi, e), kap) < 1e-12);
    }
}
