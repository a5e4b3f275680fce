//! The running extrema of the update loops: the largest displacement, the
//! NaN flags and the bounding box of the moved positions, accumulated
//! without branches ([`Lane`]), and what a position update reports
//! ([`Moved`]).

use crate::dem::exits::ExitBox;
use crate::math::{Real, V2};

/// The larger of `a` and `b`, as one compare and select; `a` when `b` is NaN.
#[inline(always)]
pub(super) fn larger(a: Real, b: Real) -> Real {
    if b > a {
        b
    } else {
        a
    }
}

/// The smaller of `a` and `b`, as one compare and select; `a` when `b` is NaN.
#[inline(always)]
pub(super) fn smaller(a: Real, b: Real) -> Real {
    if b < a {
        b
    } else {
        a
    }
}

/// One lane of an update loop's accumulators. All of them are floating
/// point, so that the loop body needs neither branches nor moves to integer
/// registers: `x · 0` is `0` for a finite `x` and NaN otherwise, and a sum
/// of such terms is NaN exactly when one of them is.
#[derive(Clone, Copy, Debug)]
pub(super) struct Lane {
    /// Largest squared displacement (non-finite ones are left to `nan`).
    pub(super) max_dx2: Real,
    /// NaN once a squared displacement plus squared speed was not finite.
    pub(super) nan: Real,
    /// Bounding box of the moved positions (NaN coordinates skipped).
    pub(super) lo: V2,
    pub(super) hi: V2,
    /// NaN once a moved position may have been not finite.
    pub(super) pos_nan: Real,
}

impl Lane {
    pub(super) const EMPTY: Lane = Lane {
        max_dx2: 0.0,
        nan: 0.0,
        lo: V2::new(Real::INFINITY, Real::INFINITY),
        hi: V2::new(Real::NEG_INFINITY, Real::NEG_INFINITY),
        pos_nan: 0.0,
    };

    /// Account for one grain's squared displacement and squared speed.
    #[inline(always)]
    pub(super) fn add(&mut self, dx2: Real, v2: Real) {
        self.max_dx2 = larger(self.max_dx2, dx2);
        self.nan += (dx2 + v2) * 0.0;
    }

    /// Account for one more value that must stay finite.
    #[inline(always)]
    pub(super) fn check(&mut self, x: Real) {
        self.nan += x * 0.0;
    }

    /// Account for one grain's new position.
    #[inline(always)]
    pub(super) fn place(&mut self, p: V2) {
        self.lo = V2::new(smaller(self.lo.x, p.x), smaller(self.lo.y, p.y));
        self.hi = V2::new(larger(self.hi.x, p.x), larger(self.hi.y, p.y));
        self.pos_nan += (p.x + p.y) * 0.0;
    }

    #[inline(always)]
    pub(super) fn merge(&mut self, o: Lane) {
        self.max_dx2 = larger(self.max_dx2, o.max_dx2);
        self.nan += o.nan;
        self.lo = V2::new(smaller(self.lo.x, o.lo.x), smaller(self.lo.y, o.lo.y));
        self.hi = V2::new(larger(self.hi.x, o.hi.x), larger(self.hi.y, o.hi.y));
        self.pos_nan += o.pos_nan;
    }

    /// The record of the loop. Some grain may be outside `keep` when the box
    /// of the positions is not inside it (the box holds `|y| ≤ Y` for all
    /// its points when it holds it for both corners), or when a position may
    /// not be finite (it is in no box).
    pub(super) fn moved(self, keep: &ExitBox) -> Moved {
        let placed = self.lo.x <= self.hi.x;
        Moved {
            max_dx2: self.max_dx2,
            bad: self.nan.is_nan(),
            outside: self.pos_nan.is_nan()
                || (placed && !(keep.contains(self.lo) && keep.contains(self.hi))),
        }
    }
}

/// What a position update reports, accumulated without branches so that
/// the update loops stay straight-line code.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct Moved {
    /// Largest squared displacement (non-finite ones are left to `bad`).
    pub(super) max_dx2: Real,
    /// Some displacement or speed is not finite.
    pub(super) bad: bool,
    /// Some grain may be outside the exit box.
    pub(super) outside: bool,
}

impl Moved {
    /// Take in another record.
    #[inline(always)]
    pub(super) fn merge(&mut self, o: Moved) {
        self.max_dx2 = larger(self.max_dx2, o.max_dx2);
        self.bad |= o.bad;
        self.outside |= o.outside;
    }
}
