//! Exit boundaries: grains that left the scene for good are deleted, and
//! each deletion is recorded.

use crate::math::{Real, V2};
use serde::{Deserialize, Serialize};

/// An axis-aligned box; a jet grain whose centre leaves it is deleted.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExitBox {
    /// Smallest `x` kept.
    pub x_min: Real,
    /// Largest `x` kept.
    pub x_max: Real,
    /// Largest `|y|` kept.
    pub y_abs_max: Real,
}

impl ExitBox {
    /// True when `p` is inside (kept). Without short-circuits, so that the
    /// update loops that call it stay branch-free.
    #[inline(always)]
    pub fn contains(&self, p: V2) -> bool {
        (p.x >= self.x_min) & (p.x <= self.x_max) & (p.y.abs() <= self.y_abs_max)
    }

    /// The box that holds every finite point.
    pub const EVERYWHERE: ExitBox = ExitBox {
        x_min: Real::NEG_INFINITY,
        x_max: Real::INFINITY,
        y_abs_max: Real::INFINITY,
    };
}

/// The record of one deleted grain.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExitRecord {
    /// Stable id.
    pub id: u32,
    /// Simulated time of the step at whose end it was found outside.
    pub time: Real,
    /// Position then.
    pub pos: V2,
    /// Velocity then.
    pub vel: V2,
}

impl ExitRecord {
    /// Ejecta angle `atan2(vy, vx)` in radians.
    pub fn ejecta_angle(&self) -> Real {
        self.vel.y.atan2(self.vel.x)
    }
}
