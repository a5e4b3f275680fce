//! Scalar and vector types of the engine, kept in one place.
//!
//! The engine is two-dimensional: a vector has two components and an angle
//! or angular velocity is a scalar (the `z` component).

use serde::{Deserialize, Serialize};
use std::ops::{Add, AddAssign, Mul, Neg, Sub, SubAssign};

/// The floating-point type of the physics.
pub type Real = f64;

/// A 2D vector: two reals in a row (`repr(C)`), so that a slice of them is
/// a slice of reals in the order `x0 y0 x1 y1 …` ([`flat`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[repr(C)]
pub struct V2 {
    /// x component.
    pub x: Real,
    /// y component.
    pub y: Real,
}

/// The components of `v` as one slice, `x0 y0 x1 y1 …`.
#[inline(always)]
pub fn flat(v: &[V2]) -> &[Real] {
    // SAFETY: `V2` is `repr(C)` with two `Real` fields and no padding, so
    // `v` is `2 v.len()` initialised reals at an alignment that suits them,
    // borrowed for the same lifetime.
    unsafe { std::slice::from_raw_parts(v.as_ptr().cast::<Real>(), 2 * v.len()) }
}

/// The components of `v` as one mutable slice, `x0 y0 x1 y1 …`.
#[inline(always)]
pub fn flat_mut(v: &mut [V2]) -> &mut [Real] {
    // SAFETY: as for `flat`, with the unique borrow passed on.
    unsafe { std::slice::from_raw_parts_mut(v.as_mut_ptr().cast::<Real>(), 2 * v.len()) }
}

impl V2 {
    /// The zero vector.
    pub const ZERO: V2 = V2 { x: 0.0, y: 0.0 };

    /// A vector from its components.
    #[inline(always)]
    pub const fn new(x: Real, y: Real) -> Self {
        V2 { x, y }
    }

    /// Dot product.
    #[inline(always)]
    pub fn dot(self, o: V2) -> Real {
        self.x * o.x + self.y * o.y
    }

    /// The z component of the cross product `self × o`.
    #[inline(always)]
    pub fn cross(self, o: V2) -> Real {
        self.x * o.y - self.y * o.x
    }

    /// Squared length.
    #[inline(always)]
    pub fn norm2(self) -> Real {
        self.dot(self)
    }

    /// Length.
    #[inline(always)]
    pub fn norm(self) -> Real {
        self.norm2().sqrt()
    }

    /// `ẑ × self`: the vector turned by +90°.
    #[inline(always)]
    pub fn perp(self) -> V2 {
        V2::new(-self.y, self.x)
    }

    /// True when both components are finite.
    #[inline(always)]
    pub fn is_finite(self) -> bool {
        self.x.is_finite() && self.y.is_finite()
    }
}

impl Add for V2 {
    type Output = V2;
    #[inline(always)]
    fn add(self, o: V2) -> V2 {
        V2::new(self.x + o.x, self.y + o.y)
    }
}

impl Sub for V2 {
    type Output = V2;
    #[inline(always)]
    fn sub(self, o: V2) -> V2 {
        V2::new(self.x - o.x, self.y - o.y)
    }
}

impl Neg for V2 {
    type Output = V2;
    #[inline(always)]
    fn neg(self) -> V2 {
        V2::new(-self.x, -self.y)
    }
}

impl Mul<V2> for Real {
    type Output = V2;
    #[inline(always)]
    fn mul(self, v: V2) -> V2 {
        V2::new(self * v.x, self * v.y)
    }
}

impl AddAssign for V2 {
    #[inline(always)]
    fn add_assign(&mut self, o: V2) {
        self.x += o.x;
        self.y += o.y;
    }
}

impl SubAssign for V2 {
    #[inline(always)]
    fn sub_assign(&mut self, o: V2) {
        self.x -= o.x;
        self.y -= o.y;
    }
}
