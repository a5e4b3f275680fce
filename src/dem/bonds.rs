//! The target's springs: tethers of wall grains to fixed anchors, and
//! central bonds between neighbouring wall grains.
//!
//! Both are addressed by stable grain ids; the indices they act on are
//! resolved after every re-ordering of the grain arrays.

use crate::math::{Real, V2};
use serde::{Deserialize, Serialize};

/// An isotropic spring from a grain to a fixed anchor, with a dashpot on the
/// grain's absolute velocity: `F = −k (x − a) − η v`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Tether {
    /// Stable id of the grain.
    pub grain: u32,
    /// Anchor point.
    pub anchor: V2,
    /// Spring constant.
    pub k: Real,
    /// Dashpot coefficient on the absolute velocity.
    pub eta: Real,
}

/// A central spring between two grains, rest length `rest`, with a dashpot
/// on their relative velocity along the line of centres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Bond {
    /// Stable id of the first grain.
    pub a: u32,
    /// Stable id of the second grain.
    pub b: u32,
    /// Rest length.
    pub rest: Real,
    /// Spring constant.
    pub k: Real,
    /// Dashpot coefficient.
    pub eta: Real,
}

/// Force of a tether on its grain at position `x`, velocity `v`.
#[inline]
pub fn tether_force(t: &Tether, x: V2, v: V2) -> V2 {
    -t.k * (x - t.anchor) - t.eta * v
}

/// Force of a bond on grain `a` (on `b`: the opposite), given the centres and velocities.
#[inline]
pub fn bond_force(b: &Bond, xa: V2, xb: V2, va: V2, vb: V2) -> V2 {
    let d = xa - xb;
    let r = d.norm();
    let n = (1.0 / r) * d;
    let f = -b.k * (r - b.rest) - b.eta * (va - vb).dot(n);
    f * n
}

/// Elastic energy of a tether.
#[inline]
pub fn tether_energy(t: &Tether, x: V2) -> Real {
    0.5 * t.k * (x - t.anchor).norm2()
}

/// Elastic energy of a bond.
#[inline]
pub fn bond_energy(b: &Bond, xa: V2, xb: V2) -> Real {
    let s = (xa - xb).norm() - b.rest;
    0.5 * b.k * s * s
}
