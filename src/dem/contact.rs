//! The contact law of the model: linear spring–dashpot in the normal
//! direction, Cundall–Strack spring with Coulomb cap in the tangential one.
//!
//! The law is split in two parts, chosen once per scene through the
//! [`Tangential`] type parameter: a frictionless scene compiles the force
//! loop with [`NoFriction`], which keeps no history and produces no torque.
//!
//! Sign conventions (model.md): for grains `i`, `j`, `n = (ri − rj)/|ri − rj|`,
//! `t = ẑ × n`, `g = vi − vj`; the force returned is the force on `i`.

use crate::dem::material::Material;
use crate::math::{Real, V2};

/// The tangential part of the law, selected at compile time.
pub trait Tangential: Copy + Send + Sync + 'static {
    /// True when the part does any work (history, torque, rotation).
    const ON: bool;
}

/// Frictionless grains: no tangential force, no history, no rotation.
#[derive(Clone, Copy, Debug)]
pub struct NoFriction;
impl Tangential for NoFriction {
    const ON: bool = false;
}

/// Frictional grains: Cundall–Strack spring and dashpot, Coulomb cap `μp|Fn|`,
/// LAMMPS reset of the spring on sliding.
#[derive(Clone, Copy, Debug)]
pub struct Coulomb;
impl Tangential for Coulomb {
    const ON: bool = true;
}

/// Coefficients of the law, copied out of [`Material`] for the hot loop,
/// with the time step the history advances by.
#[derive(Clone, Copy, Debug)]
pub struct LawCoefficients {
    /// `kn`.
    pub kn: Real,
    /// `ηn`.
    pub eta_n: Real,
    /// `kt`.
    pub kt: Real,
    /// `ηt`.
    pub eta_t: Real,
    /// `μp`.
    pub mu_p: Real,
    /// `Δt` (the history advances by `vt Δt`).
    pub dt: Real,
}

impl LawCoefficients {
    /// Coefficients of `m` at time step `dt`.
    pub fn new(m: &Material, dt: Real) -> Self {
        LawCoefficients {
            kn: m.kn,
            eta_n: m.eta_n,
            kt: m.kt,
            eta_t: m.eta_t,
            mu_p: m.mu_p,
            dt,
        }
    }
}

/// What one contact produces.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ContactForce {
    /// Force on `i` (on `j`: the opposite).
    pub force: V2,
    /// Normal force magnitude `Fn` (signed: negative in the tensile end of a contact).
    pub fn_: Real,
    /// Tangential force `Ft` along `t` (0 without friction).
    pub ft: Real,
    /// Overlap `δ`.
    pub delta: Real,
    /// Unit normal `n`.
    pub normal: V2,
}

/// Kinematics of one side of a contact.
#[derive(Clone, Copy, Debug)]
pub struct Side {
    /// Centre.
    pub pos: V2,
    /// Velocity.
    pub vel: V2,
    /// Angular velocity.
    pub omega: Real,
    /// Radius.
    pub radius: Real,
}

/// The force between two grains, or `None` when they do not touch (`δ ≤ 0`),
/// in which case the caller forgets the history (`ξ = 0`).
///
/// `xi` is the tangential history, advanced in place by `vt Δt` and reset by
/// the LAMMPS rule when the Coulomb cap is hit. Torques on `i` and `j` are
/// both `−R (n × Ft)·ẑ = −R Ft` (same sign).
#[inline(always)]
pub fn pair<T: Tangential>(
    c: &LawCoefficients,
    i: &Side,
    j: &Side,
    xi: &mut Real,
) -> Option<ContactForce> {
    let d = i.pos - j.pos;
    let r2 = d.norm2();
    let rs = i.radius + j.radius;
    if r2 >= rs * rs {
        return None;
    }
    let r = r2.sqrt();
    let n = (1.0 / r) * d;
    let g = i.vel - j.vel;
    Some(law::<T>(
        c,
        rs - r,
        n,
        g,
        i.radius * i.omega + j.radius * j.omega,
        xi,
    ))
}

/// The law itself, given the geometry: overlap `delta`, normal `n`, relative
/// velocity `g` and the rolling term `Ri ωi + Rj ωj`.
#[inline(always)]
pub fn law<T: Tangential>(
    c: &LawCoefficients,
    delta: Real,
    n: V2,
    g: V2,
    spin: Real,
    xi: &mut Real,
) -> ContactForce {
    let fn_ = c.kn * delta - c.eta_n * g.dot(n);
    let mut force = fn_ * n;
    let mut ft = 0.0;
    if T::ON {
        let t = n.perp();
        let vt = g.dot(t) - spin;
        let mut x = *xi + vt * c.dt;
        ft = -c.kt * x - c.eta_t * vt;
        let cap = c.mu_p * fn_.abs();
        if ft.abs() > cap {
            ft = cap.copysign(ft);
            x = -(ft + c.eta_t * vt) / c.kt;
        }
        *xi = x;
        force += ft * t;
    }
    ContactForce {
        force,
        fn_,
        ft,
        delta,
        normal: n,
    }
}

/// Elastic energy stored in a contact: `½ kn δ² + ½ kt ξ²`.
#[inline]
pub fn stored_energy(c: &LawCoefficients, delta: Real, xi: Real) -> Real {
    0.5 * c.kn * delta * delta + 0.5 * c.kt * xi * xi
}

/// A flat, immovable test plane: grains touch it from the side `normal` points to.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Plane {
    /// A point of the plane.
    pub point: V2,
    /// Unit normal, pointing into the half-space of the grains.
    pub normal: V2,
}

impl Plane {
    /// The contact of grain `i` with the plane (the plane has zero radius and
    /// zero velocity), or `None` when it does not touch.
    #[inline]
    pub fn contact<T: Tangential>(
        &self,
        c: &LawCoefficients,
        i: &Side,
        xi: &mut Real,
    ) -> Option<ContactForce> {
        let h = (i.pos - self.point).dot(self.normal);
        let delta = i.radius - h;
        if delta <= 0.0 {
            return None;
        }
        Some(law::<T>(
            c,
            delta,
            self.normal,
            i.vel,
            i.radius * i.omega,
            xi,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn coeffs(mu: Real) -> LawCoefficients {
        LawCoefficients::new(&Material::from_kn_eta(498.0, 2.88, mu), 0.002)
    }

    fn side(x: Real, y: Real, vx: Real, vy: Real, w: Real, r: Real) -> Side {
        Side {
            pos: V2::new(x, y),
            vel: V2::new(vx, vy),
            omega: w,
            radius: r,
        }
    }

    proptest! {
        /// Swapping the two grains gives the opposite force, the same Ft along the
        /// (reversed) tangent, and the cap holds; the torques `−R Ft` on both
        /// sides then balance the orbital moment up to `−δ Ft`.
        #[test]
        fn equal_opposite_and_capped(
            dx in -0.89f64..0.89, dy in -0.89f64..0.89,
            vx in -2.0f64..2.0, vy in -2.0f64..2.0, wi in -5.0f64..5.0, wj in -5.0f64..5.0,
            xi0 in -0.05f64..0.05, big in proptest::bool::ANY, mu in 0.0f64..1.5,
        ) {
            let ri = if big { 0.5 } else { 0.4 };
            let rj = 0.45;
            prop_assume!((dx * dx + dy * dy).sqrt() > 1e-3);
            let a = side(dx, dy, vx, vy, wi, ri);
            let b = side(0.0, 0.0, 0.0, 0.0, wj, rj);
            let c = coeffs(mu);
            let (mut x1, mut x2) = (xi0, xi0);
            if let (Some(f1), Some(f2)) = (pair::<Coulomb>(&c, &a, &b, &mut x1), pair::<Coulomb>(&c, &b, &a, &mut x2)) {
                // The swapped contact has n → −n, t → −t, g → −g, so vt and ξ keep their sign.
                prop_assert!((f1.force.x + f2.force.x).abs() <= 1e-12 * (1.0 + f1.force.norm()));
                prop_assert!((f1.force.y + f2.force.y).abs() <= 1e-12 * (1.0 + f1.force.norm()));
                prop_assert!((x1 - x2).abs() <= 1e-12 * (1.0 + x1.abs()));
                prop_assert!(f1.ft.abs() <= mu * f1.fn_.abs() * (1.0 + 1e-12) + 1e-300);
                // Torque balance: ri×F + rj×(−F) − (Ri + Rj) Ft = −δ Ft.
                let orbital = a.pos.cross(f1.force) - b.pos.cross(f1.force);
                let spin = -(ri + rj) * f1.ft;
                let expect = -f1.delta * f1.ft;
                prop_assert!((orbital + spin - expect).abs() <= 1e-9 * (1.0 + f1.force.norm()));
            }
        }

        /// The frictionless part never produces a tangential force and never touches ξ.
        #[test]
        fn frictionless_is_central(dx in 0.1f64..0.89, dy in -0.3f64..0.3, vy in -2.0f64..2.0) {
            let a = side(dx, dy, 0.0, vy, 3.0, 0.5);
            let b = side(0.0, 0.0, 0.0, 0.0, -1.0, 0.45);
            let mut xi = 0.123;
            if let Some(f) = pair::<NoFriction>(&coeffs(0.0), &a, &b, &mut xi) {
                prop_assert_eq!(f.ft, 0.0);
                prop_assert!(f.force.cross(f.normal).abs() < 1e-12 * (1.0 + f.force.norm()));
                prop_assert_eq!(xi, 0.123);
            }
        }
    }

    #[test]
    fn no_contact_when_apart() {
        let mut xi = 0.0;
        let a = side(0.95, 0.0, 0.0, 0.0, 0.0, 0.5);
        let b = side(0.0, 0.0, 0.0, 0.0, 0.0, 0.45);
        assert!(pair::<Coulomb>(&coeffs(0.5), &a, &b, &mut xi).is_none());
        let a = side(0.94, 0.0, 0.0, 0.0, 0.0, 0.5);
        let f = pair::<Coulomb>(&coeffs(0.5), &a, &b, &mut xi).unwrap();
        assert!((f.delta - 0.01).abs() < 1e-12);
        assert!((f.fn_ - 4.98).abs() < 1e-9);
    }
}
