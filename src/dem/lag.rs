//! The cruising block's owed moves.
//!
//! Every step moves each grain of the cruising block by the same `dx`
//! ([`crate::dem::neighbor`]). The moves are owed, not made, and made later
//! as the same additions in the same order, so the bits are those of moving
//! every step. A rebuild reads only the block's front (where the jet meets
//! the pile) and its rear's box, which moves with the block; it brings the
//! entries it reads up to date ([`Lag::catch_up_from`]), and the rear keeps
//! owing. The rest is made at the end of each run of steps
//! ([`Lag::catch_up`]), before anything else reads the positions.

use crate::math::{Real, V2};

/// Moves owed by the block's entries: `0..front` owe `count + extra` times
/// `dx`, `front..` owe `count` times. `extra == 0` implies `front == 0`.
#[derive(Clone, Copy, Debug, Default)]
pub struct Lag {
    dx: V2,
    count: u32,
    front: usize,
    extra: u32,
}

impl Lag {
    /// Owe one more move `dx` of every entry. The caller makes the owed
    /// moves first ([`Lag::catch_up`]) when [`Lag::takes`] refuses `dx`.
    pub fn push(&mut self, dx: V2) {
        debug_assert!(self.takes(dx));
        self.dx = dx;
        self.count += 1;
    }

    /// Whether [`Lag::push`] may add `dx`: nothing is owed, or the owed
    /// moves are `dx` bit for bit and one more does not overflow.
    pub fn takes(&self, dx: V2) -> bool {
        let bits = |v: V2| (v.x.to_bits(), v.y.to_bits());
        let owed = self.count.saturating_add(self.extra);
        owed == 0 || (bits(self.dx) == bits(dx) && owed < u32::MAX)
    }

    /// Make every owed move of `block` (the positions of the block's entries).
    pub fn catch_up(&mut self, block: &mut [V2], threads: usize) {
        let Lag {
            dx,
            count,
            front,
            extra,
        } = std::mem::take(self);
        debug_assert!(
            front <= block.len(),
            "the block lost an entry that owed moves"
        );
        let (rear, rest) = block.split_at_mut(front);
        owe(rear, dx, count + extra, threads);
        owe(rest, dx, count, threads);
    }

    /// Make the owed moves of the entries `from..` of `block` (and perhaps
    /// of some before): the rear keeps owing.
    pub fn catch_up_from(&mut self, block: &mut [V2], from: usize, threads: usize) {
        let from = from.min(block.len());
        // Entries `f..mid` owe `count + extra`, `mid..` owe `count`.
        let f = if self.extra == 0 {
            from
        } else {
            from.min(self.front)
        };
        let mid = self.front.max(f);
        debug_assert!(
            mid <= block.len(),
            "the block lost an entry that owed moves"
        );
        let (dx, count) = (self.dx, self.count);
        owe(&mut block[f..mid], dx, count + self.extra, threads);
        owe(&mut block[mid..], dx, count, threads);
        self.count = 0;
        let extra = self.extra + count;
        (self.front, self.extra) = if f == 0 || extra == 0 {
            (0, 0)
        } else {
            (f, extra)
        };
    }

    /// The first entry whose position is current: `front` after a
    /// [`Lag::catch_up_from`], 0 when nothing is owed, `None` while every
    /// entry owes.
    pub fn current_from(&self) -> Option<usize> {
        match (self.count, self.extra) {
            (0, 0) => Some(0),
            (0, _) => Some(self.front),
            _ => None,
        }
    }

    /// The position entry `k` of `block` has once its owed moves are made.
    pub fn position(&self, block: &[V2], k: usize) -> V2 {
        let owed = if k < self.front {
            self.count + self.extra
        } else {
            self.count
        };
        let p = block[k];
        V2::new(
            repeated_sum(p.x, self.dx.x, owed),
            repeated_sum(p.y, self.dx.y, owed),
        )
    }
}

/// `count` times `p += dx` for every `p` of `block`, on the current rayon
/// pool's threads with `threads > 1` (each grain's additions are its own).
fn owe(block: &mut [V2], dx: V2, count: u32, threads: usize) {
    if count == 0 {
        return;
    }
    if threads > 1 {
        use rayon::prelude::*;
        block
            .par_chunks_mut(1 << 14)
            .for_each(|c| owe_serial(c, dx, count));
    } else {
        owe_serial(block, dx, count);
    }
}

/// [`owe`] on this thread, one coordinate at a time.
fn owe_serial(block: &mut [V2], dx: V2, count: u32) {
    owe_coordinate(block, |p| &mut p.x, dx.x, count);
    owe_coordinate(block, |p| &mut p.y, dx.y, count);
}

/// Grains per run that [`owe_coordinate`] moves with one addition each.
const RUN: usize = 16;

/// `count` times `v += d` for the coordinate `at` of every grain of `block`.
///
/// The block is ordered along its velocity, so the grains of a short run
/// are close together and mostly share the binade of their coordinate.
/// When every one of them lies where the `count` additions stay in that
/// binade ([`Ulps::window`]), all of them are one addition of the whole
/// move, which is exact there; otherwise each grain takes
/// [`repeated_sum`]. Adding ±0 changes a coordinate at most once (−0 to +0).
fn owe_coordinate(block: &mut [V2], at: impl Fn(&mut V2) -> &mut Real, d: Real, count: u32) {
    if d == 0.0 {
        block.iter_mut().for_each(|p| *at(p) += d);
        return;
    }
    for run in block.chunks_mut(RUN) {
        let first = *at(&mut run[0]);
        let window = Ulps::of(first, d).and_then(|u| u.window(count));
        match window {
            Some((lo, hi, shift))
                if run
                    .iter_mut()
                    .fold(true, |ok, p| ok & (*at(p) >= lo) & (*at(p) <= hi)) =>
            {
                run.iter_mut().for_each(|p| *at(p) += shift);
            }
            _ => run.iter_mut().for_each(|p| {
                let v = at(p);
                *v = repeated_sum(*v, d, count);
            }),
        }
    }
}

/// Mantissas of the binade `[2^52, 2^53)` (in its own ulps) that
/// [`Ulps`] lets a step land on: one short of each end, so that the exact
/// sum before rounding, within half an ulp of the landing, is inside the
/// binade, where the doubles are the whole ulps and nothing finer.
const LANDING: std::ops::RangeInclusive<i64> = (1 << 52) + 1..=(1 << 53) - 1;

/// A coordinate and its step `d` in the ulps of the coordinate's binade.
///
/// Inside one binade of magnitudes `[2^e, 2^(e+1))` every double is a whole
/// number of its ulp `u = 2^(e−52)`. While the exact sum `v + d` stays in
/// the binade, the rounded sum is `v + k u` with `k` the whole number of
/// ulps nearest to `d/u`: the same `k` for every step, so `n` steps are the
/// one exact addition of `n k u`. A step of exactly half an ulp past a
/// whole number is a tie, whose rounding depends on the last bit of `v`:
/// there is no such `k`.
#[derive(Clone, Copy, Debug)]
struct Ulps {
    /// `v < 0`: the magnitudes are mirrored (rounding to nearest is symmetric).
    negative: bool,
    /// Biased exponent of `|v|`.
    exponent: u64,
    /// `|v| = mantissa · u`, `2^52 ≤ mantissa < 2^53`.
    mantissa: i64,
    /// The step in ulps, towards larger magnitudes when positive.
    k: i64,
}

impl Ulps {
    /// `None` for a `v` that is zero, subnormal or not finite, for a `d`
    /// that is not finite, is a tie, or is 2^63 ulps or more (it leaves the
    /// binade in one step), and for exponents where `n k u` could be
    /// subnormal.
    fn of(v: Real, d: Real) -> Option<Ulps> {
        const MANT: u64 = (1 << 52) - 1;
        if !v.is_normal() || !d.is_finite() {
            return None;
        }
        let bits = v.abs().to_bits();
        let exponent = bits >> 52;
        if exponent < 64 {
            return None;
        }
        let mantissa = ((bits & MANT) | (1 << 52)) as i64;
        let dbits = d.abs().to_bits();
        let (dm, de) = match dbits >> 52 {
            0 => (dbits & MANT, 1),
            e => ((dbits & MANT) | (1 << 52), e),
        };
        // |d| = dm · 2^(de − 1075) = dm · 2^(de − exponent) ulps.
        let shift = exponent as i64 - de as i64;
        let k = if shift <= 0 {
            if shift < -10 {
                return None;
            }
            (dm << -shift) as i64
        } else if shift >= 55 {
            0 // |d| < u/4
        } else {
            let (whole, rest, half) = (dm >> shift, dm & ((1 << shift) - 1), 1 << (shift - 1));
            if rest == half {
                return None;
            }
            (whole + u64::from(rest > half)) as i64
        };
        let negative = v < 0.0;
        let outwards = (d > 0.0) != negative;
        Some(Ulps {
            negative,
            exponent,
            mantissa,
            k: if outwards { k } else { -k },
        })
    }

    /// The value of the mantissa `m` in this binade, with the sign of `v`.
    fn value(&self, m: i64) -> Real {
        let v = Real::from_bits((self.exponent << 52) | (m as u64 & ((1 << 52) - 1)));
        if self.negative {
            -v
        } else {
            v
        }
    }

    /// Steps, at most `n`, that land inside [`LANDING`] from here.
    fn steps(&self, n: u32) -> u32 {
        let room = match self.k.signum() {
            1 => (LANDING.end() - self.mantissa) / self.k,
            -1 => (self.mantissa - LANDING.start()) / -self.k,
            _ if LANDING.contains(&self.mantissa) => i64::MAX,
            _ => 0,
        };
        room.clamp(0, i64::from(n)) as u32
    }

    /// The values `[lo, hi]` of this binade (the sign of `v`'s) from which
    /// all `n` steps land inside [`LANDING`], and the move `n k u` they
    /// make, exact there: `None` when there are none.
    fn window(&self, n: u32) -> Option<(Real, Real, Real)> {
        // The mantissas from which [`Ulps::steps`] takes all `n`.
        let total = i64::from(n).checked_mul(self.k)?;
        let (lo, hi) = match self.k.signum() {
            1 => (1 << 52, LANDING.end().checked_sub(total)?),
            -1 => (LANDING.start().checked_sub(total)?, (1 << 53) - 1),
            _ => (*LANDING.start(), *LANDING.end()),
        };
        if lo > hi {
            return None;
        }
        // `total` is below 2^53 here and u a power of two: exact.
        let u = Real::from_bits((self.exponent - 52) << 52);
        let shift = total as Real * u;
        let shift = if self.negative { -shift } else { shift };
        let (a, b) = (self.value(lo), self.value(hi));
        Some((a.min(b), a.max(b), shift))
    }
}

/// `n` times `v += d`, bit for bit, in a few operations per binade the
/// sum crosses: within one binade every double is a whole number of its
/// ulp `u`, so while the sum stays in it each step rounds to the same whole
/// number `k` of ulps, and the steps are the one exact addition of `n k u`.
/// One addition at a time where that does not hold: a step of exactly half
/// an ulp past a whole number (whose rounding depends on the last bit of
/// `v`), near zero, for subnormal or non-finite values.
pub fn repeated_sum(mut v: Real, d: Real, mut n: u32) -> Real {
    if d == 0.0 {
        return if n == 0 { v } else { v + d };
    }
    while n > 0 {
        match Ulps::of(v, d).map(|u| (u, u.steps(n))) {
            Some((u, s)) if s > 0 => {
                v = u.value(u.mantissa + i64::from(s) * u.k);
                n -= s;
            }
            _ => {
                v += d;
                n -= 1;
            }
        }
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every entry of `block` moved `moves[k]` times by `dx`, one addition at a time.
    fn moved(block: &[V2], dx: V2, moves: &[u32]) -> Vec<V2> {
        block
            .iter()
            .zip(moves)
            .map(|(&p, &m)| (0..m).fold(p, |p, _| p + dx))
            .collect()
    }

    #[test]
    fn partial_catch_ups_give_the_bits_of_moving_every_step() {
        let dx = V2::new(0.1, -1.0 / 3.0);
        let start: Vec<V2> = (0..77)
            .map(|k| V2::new(k as f64 * 0.37 + 1e3, 1.0 / (k as f64 + 1.0)))
            .collect();
        let mut block = start.clone();
        let mut lag = Lag::default();
        let mut moves = vec![0u32; block.len()];
        // Steps, partial catch-ups from entries that move back, and reads
        // of single entries between them.
        for (steps, from) in [(5, 60), (3, 70), (4, 40), (2, 41), (6, 0), (3, 76), (1, 77)] {
            for _ in 0..steps {
                assert!(lag.takes(dx));
                lag.push(dx);
                moves.iter_mut().for_each(|m| *m += 1);
            }
            assert_eq!(lag.current_from(), None);
            let want = moved(&start, dx, &moves);
            for k in [0, 39, 40, 59, 60, 76] {
                assert_eq!(lag.position(&block, k), want[k], "entry {k}");
            }
            lag.catch_up_from(&mut block, from, 1);
            let c = lag.current_from().expect("caught up from some entry");
            assert!(c <= from, "current from {c}, asked {from}");
            assert_eq!(&block[c..], &want[c..]);
            for (k, &w) in want.iter().enumerate() {
                assert_eq!(lag.position(&block, k), w, "entry {k}");
            }
        }
        assert!(
            !lag.takes(V2::new(0.1, 0.0)),
            "another move while some are owed"
        );
        lag.catch_up(&mut block, 1);
        assert_eq!(lag.current_from(), Some(0));
        assert_eq!(block, moved(&start, dx, &moves));
        assert!(lag.takes(V2::new(0.1, 0.0)), "nothing owed: any move");
        // With nothing owed, a partial catch-up leaves no rear behind, and a
        // block that then shrinks owes nothing.
        lag.catch_up_from(&mut block, 30, 1);
        assert_eq!(lag.current_from(), Some(0));
        lag.catch_up(&mut block[..10], 1);
        assert_eq!(block, moved(&start, dx, &moves));
    }

    /// `n` times `v += d`, one addition at a time: what [`repeated_sum`] must equal.
    fn one_by_one(v: Real, d: Real, n: u32) -> Real {
        (0..n).fold(v, |v, _| v + d)
    }

    fn same_bits(v: Real, d: Real, n: u32) {
        let (got, want) = (repeated_sum(v, d, n), one_by_one(v, d, n));
        assert!(
            got.to_bits() == want.to_bits(),
            "{v:e} + {n} × {d:e}: {got:e} against {want:e} one by one"
        );
    }

    #[test]
    fn repeated_sums_are_the_bits_of_adding_one_at_a_time_at_the_edges() {
        let ulp = |v: Real| (v.abs().next_up() - v.abs()).abs();
        for &v in &[
            1.0,
            1.0f64.next_up(),
            1.0f64.next_down(),
            2.0f64.next_down(),
            -1.0,
            -2.0f64.next_down(),
            1e3,
            -7.5,
            0.0,
            -0.0,
            Real::MIN_POSITIVE,
            5e-324,
            1e-300,
            Real::MAX,
            Real::INFINITY,
            Real::NAN,
        ] {
            let u: Real = if v.is_finite() && v != 0.0 {
                ulp(v)
            } else {
                1e-3
            };
            for &d in &[
                0.0,
                -0.0,
                // Ties: half an ulp past a whole number of them.
                0.5 * u,
                -0.5 * u,
                1.5 * u,
                -2.5 * u,
                // Just off a tie, a quarter and a third of an ulp, whole ulps.
                (0.5 * u).next_up(),
                (1.5 * u).next_down(),
                0.25 * u,
                -u / 3.0,
                u,
                -3.0 * u,
                // Steps that cross a binade, zero, or many binades at once.
                -0.002,
                0.002,
                -0.3,
                1e-17,
                -1e-17,
                v.abs() * 0.75,
                -v.abs() * 1.25,
                1e300,
                Real::NAN,
            ] {
                for n in [0, 1, 2, 3, 7, 250, 1000, 4097] {
                    same_bits(v, d, n);
                }
            }
        }
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(4000))]
        /// Any finite coordinate, a step from far below its ulp to far
        /// above it, either sign, up to a few thousand steps.
        #[test]
        fn repeated_sums_are_the_bits_of_adding_one_at_a_time(
            mantissa in 1.0f64..2.0,
            exponent in -30i32..30,
            negative: bool,
            ratio in -60i32..8,
            step in -2.0f64..2.0,
            n in 0u32..3000,
        ) {
            let v = mantissa * (2.0f64).powi(exponent) * if negative { -1.0 } else { 1.0 };
            let d = step * (2.0f64).powi(exponent + ratio);
            same_bits(v, d, n);
        }
    }

    #[test]
    fn a_block_owes_the_bits_of_moving_one_step_at_a_time() {
        let mut rng = crate::dem::rng::Rng::new(3);
        let mut unit = || rng.next_u64() as Real / u64::MAX as Real;
        // A block along its velocity that straddles binades of x (…, 8, 16,
        // 32) and both signs of y, with a few grains at ±0 and near zero.
        let mut block: Vec<V2> = (0..3000)
            .map(|k| V2::new(40.0 - k as Real * 0.0123, 6.0 * (unit() - 0.5)))
            .collect();
        block[17].y = 0.0;
        block[18].y = -0.0;
        block[2999].x = 1e-3;
        for dx in [
            V2::new(-0.002, 0.0),
            V2::new(-0.002, 1e-4),
            V2::new(0.0015, -0.0),
            V2::new(-0.25, 0.5),
        ] {
            for count in [1, 250, 5000] {
                for threads in [1, 2] {
                    let mut got = block.clone();
                    owe(&mut got, dx, count, threads);
                    let want = moved(&block, dx, &vec![count; block.len()]);
                    let bits = |b: &[V2]| -> Vec<(u64, u64)> {
                        b.iter().map(|p| (p.x.to_bits(), p.y.to_bits())).collect()
                    };
                    assert_eq!(bits(&got), bits(&want), "dx {dx:?}, {count} moves");
                }
            }
        }
        // A run of grains at a binade's lower edge whose move is under half
        // an ulp inwards: below the edge the doubles are twice as fine, so
        // the first step moves them although the move rounds to no ulp.
        let edge = vec![V2::new(2.0, -4.0); 40];
        let u = 2.0f64.next_up() - 2.0;
        for dx in [V2::new(-0.3 * u, 0.6 * u), V2::new(0.3 * u, -0.3 * u)] {
            let mut got = edge.clone();
            owe(&mut got, dx, 5, 1);
            assert_eq!(got, moved(&edge, dx, &[5; 40]), "dx {dx:?} at the edge");
        }
    }
}
