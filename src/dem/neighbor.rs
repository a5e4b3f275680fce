//! Cell-list neighbour search, the Verlet pair list, and the cruising block.
//!
//! Grains are binned into square cells no smaller than the largest
//! interaction range (`2 R_max + skin`), the arrays are sorted by cell
//! (row-major, stable) for locality, and every pair closer than
//! `Ri + Rj + skin` in which at least one grain is a jet grain is listed once,
//! `i < j`, in cell order. The list stays valid until the grains have moved,
//! together, more than the skin; the caller tracks that bound.
//!
//! Tangential histories live beside the pairs and are carried from one list
//! to the next by the pair's grains, followed through the re-ordering, so a
//! rebuild never changes physics.
//!
//! **Cruising grains** (model.md, "What the scene does not need"): jet grains
//! in rigid free flight — all with one velocity, no force, no neighbour within
//! `Ri + Rj + skin` — are kept at the front of the arrays, `0..cruise.len`,
//! ordered along their velocity with the most advanced last. Their relative
//! positions never change, so they need no neighbour search and no contact
//! work among themselves; a rebuild only looks for active grains near them
//! and hands those cruising grains over to the active part (from the end of
//! the block, which is where the jet meets the pile, so the block itself
//! rarely moves in memory). Everything is exact: a cruising grain has no
//! listed pair, its force is zero, and the caller's integrator takes for it
//! the one step every such grain takes. The rounding of `x + Δx` moves two
//! cruising grains apart by at most an ulp of their coordinates per step,
//! some 1e-13 d: the skin is never at risk.

use crate::dem::grains::{Grains, Kind, PermuteScratch};
use crate::dem::lag::Lag;
use crate::math::{Real, V2};
use near::{near_pairs, Probe};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

mod near;

/// Most cells along one axis; beyond, cells grow, which keeps the search
/// correct (a cell is never smaller than the interaction range).
const MAX_CELLS_PER_AXIS: usize = 8192;

/// Fewest cruising candidates for which a block is formed.
const MIN_CRUISE: usize = 64;

/// The grains in rigid free flight: array entries `0..len`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Cruise {
    /// Number of cruising grains, at the front of the arrays.
    pub len: u32,
    /// Their common velocity (bit for bit).
    pub vel: V2,
    /// Largest radius the block ever held.
    pub rmax: Real,
}

/// The pair list and its build state.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct NeighborList {
    /// Extra range beyond contact within which pairs are listed.
    pub skin: Real,
    /// Candidate pairs `(i, j)`, `i < j`, as current array indices.
    pub pairs: Vec<[u32; 2]>,
    /// Tangential history `ξ` per pair (empty for frictionless scenes).
    pub xi: Vec<Real>,
    /// Upper bound on how far any grain moved since the last build.
    pub drift: Real,
    /// Number of builds so far.
    pub builds: u64,
    /// The cruising block.
    pub cruise: Cruise,
    #[serde(skip)]
    scratch: Scratch,
}

/// What a [`NeighborList::rebuild`] tells its caller besides the list.
#[derive(Clone, Copy, Debug)]
pub struct Rebuilt {
    /// The arrays' entries before `from` hold the grains they held before.
    pub from: usize,
    /// `[lo, hi]` corners of the box of the block's positions before the
    /// hand-over, so a box around every grain left in it (NaN corners when a
    /// position was NaN); `None` without a block.
    pub block_box: Option<[V2; 2]>,
}

/// Reusable buffers of a build (never part of the state).
#[derive(Clone, Debug, Default)]
struct Scratch {
    cell: Vec<u32>,
    count: Vec<u32>,
    start: Vec<u32>,
    order: Vec<u32>,
    active: Vec<u32>,
    keep: Vec<u32>,
    /// The new order from the block's first lost entry on.
    tail: Vec<u32>,
    /// Active grains near enough to the block to reach one of its grains.
    reach: Vec<u32>,
    gone: Vec<bool>,
    near: Vec<bool>,
    /// Touching pairs of the old list and their histories.
    old: Vec<([u32; 2], Real)>,
    /// New index of each old one (`u32::MAX`: dropped).
    new_of: Vec<u32>,
    /// Old histories grouped by their pair's lower new index: (higher, ξ).
    by_low: Vec<(u32, Real)>,
    /// Pairs of each run of rows, when they are listed on several threads.
    row_pairs: Vec<Vec<[u32; 2]>>,
    /// The box of the block's rear, moved with it ([`NeighborList::block_moved`]).
    rear: Option<Rear>,
    /// The block's first entry measured for the hand-over at the last build.
    first_measured: usize,
    /// Calls that changed the list ([`NeighborList::edits`]).
    edits: u64,
}

/// The bounding box of the block's entries `0..end`.
#[derive(Clone, Copy, Debug)]
struct Rear {
    end: usize,
    bounds: PointBox,
}

/// The bounding box of some points, and whether one was NaN.
#[derive(Clone, Copy, Debug)]
struct PointBox {
    bounds: Bounds,
    nan: bool,
}

impl PointBox {
    const EMPTY: PointBox = PointBox {
        bounds: Bounds::EMPTY,
        nan: false,
    };

    #[inline]
    fn add(&mut self, p: V2) {
        self.bounds.add(p);
        self.nan |= p.x.is_nan() | p.y.is_nan();
    }

    fn of(pts: &[V2]) -> PointBox {
        let mut b = PointBox::EMPTY;
        for &p in pts {
            b.add(p);
        }
        b
    }

    /// `[lo, hi]`, or NaN corners (in no box) after a NaN point.
    fn corners(&self) -> [V2; 2] {
        let b = &self.bounds;
        if self.nan {
            [V2::new(Real::NAN, Real::NAN); 2]
        } else {
            [V2::new(b.x0, b.y0), V2::new(b.x1, b.y1)]
        }
    }
}

/// `[lo, hi]` corners of the points' bounding box; NaN corners if a
/// coordinate is NaN, so that no containment test passes.
pub fn bounding_box(pts: &[V2]) -> [V2; 2] {
    PointBox::of(pts).corners()
}

/// Scratch is not state: it never makes two lists differ.
impl PartialEq for Scratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// What step 5 of [`NeighborList::rebuild`] lists pairs from: the sorted
/// active grains and their cells.
struct Rows<'a> {
    grid: &'a Grid,
    /// First grain of each cell (and the end of the last).
    start: &'a [u32],
    pos: &'a [V2],
    rad: &'a [Real],
    kind: &'a [Kind],
    skin: Real,
}

impl Rows<'_> {
    /// Append the pairs of the cells of rows `rows` to `buf`, half stencil:
    /// the rest of the same cell and the +x cell (contiguous in the sorted
    /// arrays), then the three cells of the next row (contiguous too). Every
    /// candidate is written and kept by advancing the length, so the loop
    /// has no unpredictable branch; a jet grain's candidates are tested four
    /// at a time where the build has AVX2 ([`near_pairs`]).
    fn list(&self, rows: std::ops::Range<usize>, buf: &mut Vec<[u32; 2]>) {
        let Rows {
            grid,
            start,
            pos,
            rad,
            kind,
            skin,
        } = *self;
        let (ncx, ncy) = (grid.ncx, grid.ncy);
        let mut len = buf.len();
        for cy in rows {
            for cx in 0..ncx {
                let c = cy * ncx + cx;
                let (a0, a1) = (start[c] as usize, start[c + 1] as usize);
                if a0 == a1 {
                    continue;
                }
                let same_end = if cx + 1 < ncx {
                    start[c + 2] as usize
                } else {
                    a1
                };
                let (r0, r1) = if cy + 1 < ncy {
                    let row = (cy + 1) * ncx;
                    let (lo, hi) = (cx.saturating_sub(1), (cx + 1).min(ncx - 1));
                    (start[row + lo] as usize, start[row + hi + 1] as usize)
                } else {
                    (0, 0)
                };
                for i in a0..a1 {
                    // Room for every candidate of grain `i` and the three
                    // slots `near_pairs` may write beyond (per grain, not
                    // per cell: one crowded cell must not ask for its square).
                    let most = len + (same_end - i - 1) + (r1 - r0) + 3;
                    if buf.len() < most {
                        buf.resize(most.max(2 * buf.len()), [0, 0]);
                    }
                    let probe = Probe {
                        i,
                        pos: pos[i],
                        reach: rad[i] + skin,
                    };
                    for js in [i + 1..same_end, r0..r1] {
                        if kind[i] == Kind::Jet {
                            len = near_pairs(probe, pos, rad, js, buf, len);
                        } else {
                            // Not between two grains of the target.
                            for j in js {
                                let cut = probe.reach + rad[j];
                                let near = (probe.pos - pos[j]).norm2() < cut * cut;
                                buf[len] = [i as u32, j as u32];
                                len += (near & (kind[j] == Kind::Jet)) as usize;
                            }
                        }
                    }
                }
            }
        }
        buf.truncate(len);
    }
}

/// The first index of `0..n` at which `pred` is false, for a predicate that
/// is true up to some index and false from there (binary search; for one
/// that is not, some index at which it is false, with `pred` true at the one
/// before).
fn partition_point(n: usize, pred: impl Fn(usize) -> bool) -> usize {
    let (mut lo, mut hi) = (0, n);
    while lo < hi {
        let mid = lo + (hi - lo) / 2;
        if pred(mid) {
            lo = mid + 1;
        } else {
            hi = mid;
        }
    }
    lo
}

/// A bounding box that grows point by point.
#[derive(Clone, Copy, Debug)]
struct Bounds {
    x0: Real,
    y0: Real,
    x1: Real,
    y1: Real,
}

impl Bounds {
    const EMPTY: Bounds = Bounds {
        x0: Real::MAX,
        y0: Real::MAX,
        x1: Real::MIN,
        y1: Real::MIN,
    };
    #[inline]
    fn add(&mut self, p: V2) {
        self.x0 = self.x0.min(p.x);
        self.y0 = self.y0.min(p.y);
        self.x1 = self.x1.max(p.x);
        self.y1 = self.y1.max(p.y);
    }
    fn is_empty(&self) -> bool {
        self.x0 > self.x1
    }
    /// The box grown by `h` on every side.
    fn widened(&self, h: Real) -> Bounds {
        Bounds {
            x0: self.x0 - h,
            y0: self.y0 - h,
            x1: self.x1 + h,
            y1: self.y1 + h,
        }
    }
    /// True when `p` is in the closed box (false for NaN).
    #[inline]
    fn holds(&self, p: V2) -> bool {
        (p.x >= self.x0) & (p.x <= self.x1) & (p.y >= self.y0) & (p.y <= self.y1)
    }
}

/// A row-major grid of cells at least `h` wide over a box.
struct Grid {
    x0: Real,
    y0: Real,
    inv_hx: Real,
    inv_hy: Real,
    ncx: usize,
    ncy: usize,
}

impl Grid {
    /// Cells of side `h` over `b` (at least one cell); an axis that would
    /// need more than [`MAX_CELLS_PER_AXIS`] cells gets wider ones, so a
    /// grain flung far away (or a span beyond `usize`) still gives a valid,
    /// if coarse, grid.
    fn new(b: &Bounds, h: Real) -> Grid {
        if b.is_empty() {
            return Grid {
                x0: 0.0,
                y0: 0.0,
                inv_hx: 0.0,
                inv_hy: 0.0,
                ncx: 1,
                ncy: 1,
            };
        }
        let axis = |span: Real| {
            let cap = (MAX_CELLS_PER_AXIS - 1) as Real;
            let inv = if span / h > cap { cap / span } else { 1.0 / h };
            let inv = if inv.is_finite() { inv } else { 0.0 };
            let n = ((span * inv).min(cap) as usize + 1).min(MAX_CELLS_PER_AXIS);
            (inv, n)
        };
        let (inv_hx, ncx) = axis(b.x1 - b.x0);
        let (inv_hy, ncy) = axis(b.y1 - b.y0);
        Grid {
            x0: b.x0,
            y0: b.y0,
            inv_hx,
            inv_hy,
            ncx,
            ncy,
        }
    }

    fn len(&self) -> usize {
        self.ncx * self.ncy
    }

    /// Cell coordinates of a point inside the box (clamped at the edges).
    #[inline]
    fn coords(&self, p: V2) -> (usize, usize) {
        let cx = (((p.x - self.x0) * self.inv_hx) as usize).min(self.ncx - 1);
        let cy = (((p.y - self.y0) * self.inv_hy) as usize).min(self.ncy - 1);
        (cx, cy)
    }

    /// Cell of a point anywhere, or `None` outside the box.
    #[inline]
    fn cell_of(&self, p: V2) -> Option<usize> {
        let fx = (p.x - self.x0) * self.inv_hx;
        let fy = (p.y - self.y0) * self.inv_hy;
        if fx >= 0.0 && fy >= 0.0 && fx < self.ncx as Real && fy < self.ncy as Real {
            Some(fy as usize * self.ncx + fx as usize)
        } else {
            None
        }
    }
}

impl NeighborList {
    /// An empty list with the given skin.
    pub fn new(skin: Real) -> Self {
        NeighborList {
            skin,
            ..Default::default()
        }
    }

    /// True when the list must be rebuilt before the next force evaluation.
    pub fn stale(&self) -> bool {
        self.builds == 0 || 2.0 * self.drift >= self.skin
    }

    /// The block moved by `dx` (every position `p` became `p + dx`), or, with
    /// `None`, in some other way. Rounding is monotonic, so the box of the
    /// moved positions is the moved box: it stays exact.
    pub fn block_moved(&mut self, dx: Option<V2>) {
        let s = &mut self.scratch;
        match (dx, &mut s.rear) {
            (Some(dx), Some(r)) => {
                let b = &mut r.bounds.bounds;
                (b.x0, b.y0, b.x1, b.y1) = (b.x0 + dx.x, b.y0 + dx.y, b.x1 + dx.x, b.y1 + dx.y);
            }
            (None, _) => s.rear = None,
            (Some(_), None) => {}
        }
    }

    /// Number of cruising grains (the first entries of the arrays).
    pub fn cruising(&self) -> usize {
        self.cruise.len as usize
    }

    /// How many calls changed the list's pairs in this process (not state,
    /// and not kept in checkpoints): data kept per listed pair elsewhere is
    /// valid while this and the list's length stay the same. The methods of
    /// the list count their changes; code that writes `pairs` itself must
    /// drop such data.
    pub fn edits(&self) -> u64 {
        self.scratch.edits
    }

    /// Rebuild: drop the grains whose index is in `remove` (sorted, unique),
    /// hand the cruising grains that active grains may reach over to the
    /// active part, sort the active grains by cell, list their pairs and
    /// carry histories over. `keep_history` is true for frictional scenes.
    /// The block's positions may owe moves (`lag`): the build makes those of
    /// the entries it reads, from the rear's end on, and the rear keeps owing
    /// (the block's box comes from the rear's box, moved with it, and the
    /// entries after it). The grains in `remove` must be current.
    /// With `check_cruise`, the cruising grains are also searched for pairs
    /// (by brute force; for tests of the shortcut): any found is appended.
    /// With `threads > 1` (on the current rayon pool) the pairs and their
    /// histories are found in parallel; the list is the same.
    #[allow(clippy::too_many_arguments)]
    pub fn rebuild(
        &mut self,
        grains: &mut Grains,
        remove: &[u32],
        keep_history: bool,
        permute: &mut PermuteScratch,
        lag: &mut Lag,
        check_cruise: bool,
        threads: usize,
    ) -> Rebuilt {
        let s = &mut self.scratch;
        s.edits += 1;
        // 1. Histories of touching pairs, by their grains' current indices.
        s.old.clear();
        if keep_history {
            s.old.extend(
                self.pairs
                    .iter()
                    .zip(&self.xi)
                    .filter(|e| *e.1 != 0.0)
                    .map(|(&p, &x)| (p, x)),
            );
        }

        let n = grains.len();
        let nb0 = self.cruise.len as usize;
        // All false between builds: only the entries of `remove` are set,
        // and cleared again once read (not a pass over every grain).
        if s.gone.len() < n {
            s.gone.resize(n, false);
        }
        for &k in remove {
            s.gone[k as usize] = true;
        }

        // 2. The active grains kept, and the range of interaction.
        let mut bounds = Bounds::EMPTY;
        let mut rmax: Real = 0.0;
        for k in nb0..n {
            if !s.gone[k] {
                bounds.add(grains.pos[k]);
                rmax = rmax.max(grains.radius[k]);
            }
        }
        let h = 2.0 * rmax.max(self.cruise.rmax) + self.skin;

        // 3. Cruising grains within reach of an active grain (closer than
        //    `Ri + Rj + skin`, which is less than `h`) become active. Only
        //    the active grains within `h` of the block's bounding box can
        //    reach one; they are binned on a grid one cell wider than they
        //    reach, the 3 × 3 cells around each are marked, and only a
        //    cruising grain in a marked cell is measured against the active
        //    grains of its neighbourhood.
        s.active.clear();
        s.reach.clear();
        // The block's kept entries: `0..prefix` (up to its first grain that
        // left, or that is measured below), then those in `keep`. The prefix
        // is not written out: on a wide jet it is most of the block.
        s.keep.clear();
        let mut prefix = remove.first().map_or(nb0, |&k| (k as usize).min(nb0));
        let mut reach_bounds = Bounds::EMPTY;
        let mut block_box = None;
        // The box of the block's rear, `0..rear.end`: the one kept from an
        // earlier build while those entries are the same grains, else
        // measured anew up to some way behind the last build's first
        // measured entry (the front, past it, is where the block changes).
        // Every build reads the margin; a rear measured anew reads the whole
        // block, once the front has moved back by the margin. A 64th of the
        // block balances the two on wide jets (at 512k grains the bench's
        // instructions fell 1.1 % from a 16th; a 256th gave no fewer).
        let margin = nb0 / 64 + 256;
        let end = s.first_measured.min(prefix).saturating_sub(margin);
        let kept = s
            .rear
            .take()
            .filter(|r| !check_cruise && r.end <= prefix && r.end + margin >= end);
        let block_pos = &mut grains.pos[..nb0];
        let rear = match kept {
            Some(r) => {
                lag.catch_up_from(block_pos, r.end, threads);
                r
            }
            None => {
                lag.catch_up(block_pos, threads);
                Rear {
                    end,
                    bounds: PointBox::of(&block_pos[..end]),
                }
            }
        };
        if nb0 > 0 {
            let mut block = rear.bounds;
            for k in rear.end..nb0 {
                if !s.gone[k] {
                    block.add(grains.pos[k]);
                }
            }
            #[cfg(debug_assertions)]
            {
                // The kept rear box is exact: the box of the block measured anew.
                let mut fresh = PointBox::EMPTY;
                for k in (0..nb0).filter(|&k| !s.gone[k]) {
                    fresh.add(lag.position(&grains.pos[..nb0], k));
                }
                let (a, b) = (block.bounds, fresh.bounds);
                debug_assert!(
                    block.nan == fresh.nan
                        && (block.nan || (a.x0, a.y0, a.x1, a.y1) == (b.x0, b.y0, b.x1, b.y1)),
                    "block box {block:?}, measured {fresh:?}"
                );
            }
            block_box = Some(block.corners());
            let block = block.bounds;
            let near_block = block.widened(h);
            for k in nb0..n {
                let p = grains.pos[k];
                if !s.gone[k] && near_block.holds(p) {
                    s.reach.push(k as u32);
                    reach_bounds.add(p);
                }
            }
        }
        if !s.reach.is_empty() {
            let grid = Grid::new(&reach_bounds.widened(h), h);
            let ncell = grid.len();
            s.near.clear();
            s.near.resize(ncell, false);
            s.cell.clear();
            s.count.clear();
            s.count.resize(ncell + 1, 0);
            for &k in &s.reach {
                let (cx, cy) = grid.coords(grains.pos[k as usize]);
                for y in cy.saturating_sub(1)..=(cy + 1).min(grid.ncy - 1) {
                    let row = y * grid.ncx;
                    for x in cx.saturating_sub(1)..=(cx + 1).min(grid.ncx - 1) {
                        s.near[row + x] = true;
                    }
                }
                let c = cy * grid.ncx + cx;
                s.cell.push(c as u32);
                s.count[c + 1] += 1;
            }
            for c in 0..ncell {
                s.count[c + 1] += s.count[c];
            }
            s.start.clear();
            s.start.extend_from_slice(&s.count);
            s.order.clear();
            s.order.resize(s.reach.len(), 0);
            for (&k, &c) in s.reach.iter().zip(&s.cell) {
                let slot = &mut s.count[c as usize];
                s.order[*slot as usize] = k;
                *slot += 1;
            }
            // The block is ordered by advance `x · V`, and a grain closer than
            // `h` to an active one is less than `h |V|` behind it; the
            // entries behind the least advanced grain of `reach` by more than
            // that (with a margin far beyond the rounding of the rigid moves
            // and of the products) are kept unmeasured.
            let v = self.cruise.vel;
            let least = s
                .reach
                .iter()
                .map(|&k| grains.pos[k as usize].dot(v))
                .fold(Real::INFINITY, Real::min);
            let behind = least - 1.001 * h * v.norm2().sqrt();
            // The entries before `c` owe moves. When the last of them is
            // behind once moved, all are (the order is by advance), and the
            // search looks at current entries only; otherwise every entry is
            // made current first.
            let c = lag.current_from().expect("caught up above");
            if c > 0 && lag.position(&grains.pos[..nb0], c - 1).dot(v) >= behind {
                lag.catch_up(&mut grains.pos[..nb0], threads);
            }
            let c = lag.current_from().expect("caught up above");
            let advance = |k: usize| grains.pos[k].dot(v);
            let first = c + partition_point(nb0 - c, |q| advance(c + q) < behind);
            s.first_measured = first;
            prefix = prefix.min(first);
            s.keep
                .extend((prefix..first).filter(|&k| !s.gone[k]).map(|k| k as u32));
            let skin = self.skin;
            for k in first..nb0 {
                if s.gone[k] {
                    continue;
                }
                let p = grains.pos[k];
                let reached = grid.cell_of(p).is_some_and(|c| {
                    if !s.near[c] {
                        return false;
                    }
                    let (cx, cy) = (c % grid.ncx, c / grid.ncx);
                    let reach = grains.radius[k] + skin;
                    (cy.saturating_sub(1)..=(cy + 1).min(grid.ncy - 1)).any(|y| {
                        let lo = y * grid.ncx + cx.saturating_sub(1);
                        let hi = y * grid.ncx + (cx + 1).min(grid.ncx - 1);
                        s.order[s.start[lo] as usize..s.start[hi + 1] as usize]
                            .iter()
                            .any(|&j| {
                                let cut = reach + grains.radius[j as usize];
                                (p - grains.pos[j as usize]).norm2() < cut * cut
                            })
                    })
                });
                if reached {
                    s.active.push(k as u32);
                    bounds.add(p);
                } else {
                    s.keep.push(k as u32);
                }
            }
        } else {
            s.first_measured = nb0;
            s.keep
                .extend((prefix..nb0).filter(|&k| !s.gone[k]).map(|k| k as u32));
        }
        let nb1 = prefix + s.keep.len();
        // The block's entries before the first one it lost stay in place
        // (`keep` is ascending, so `keep[q] == prefix + q` up to there); the
        // hand-over takes grains near the front, which is the block's end.
        let first_lost = prefix
            + s.keep
                .iter()
                .enumerate()
                .position(|(q, &k)| k as usize != prefix + q)
                .unwrap_or(s.keep.len());
        s.active
            .extend((nb0..n).filter(|&k| !s.gone[k]).map(|k| k as u32));
        for &k in remove {
            s.gone[k as usize] = false;
        }

        // 4. Stable counting sort of the active grains by cell.
        let grid = Grid::new(&bounds, h);
        let ncell = grid.len();
        s.cell.clear();
        s.cell.extend(s.active.iter().map(|&k| {
            let (cx, cy) = grid.coords(grains.pos[k as usize]);
            (cy * grid.ncx + cx) as u32
        }));
        s.count.clear();
        s.count.resize(ncell + 1, 0);
        for &c in &s.cell {
            s.count[c as usize + 1] += 1;
        }
        for c in 0..ncell {
            s.count[c + 1] += s.count[c];
        }
        s.start.clear();
        s.start.extend(s.count.iter().map(|&c| c + nb1 as u32));
        s.order.clear();
        s.order.resize(s.active.len(), 0);
        for (&k, &c) in s.active.iter().zip(&s.cell) {
            let slot = &mut s.count[c as usize];
            s.order[*slot as usize] = k;
            *slot += 1;
        }
        s.tail.clear();
        s.tail.extend_from_slice(&s.keep[first_lost - prefix..]);
        s.tail.extend_from_slice(&s.order);
        grains.permute_from(first_lost, &s.tail, permute, threads);
        self.cruise.len = nb1 as u32;

        // 5. Pairs, row by row of cells; on several threads, balanced runs
        //    of rows each into a buffer of its own, joined in row order.
        let rows = Rows {
            grid: &grid,
            start: &s.start,
            pos: &grains.pos,
            rad: &grains.radius,
            kind: &grains.kind,
            skin: self.skin,
        };
        self.pairs.clear();
        let ncy = grid.ncy;
        if threads <= 1 {
            rows.list(0..ncy, &mut self.pairs);
        } else {
            let parts = 4 * threads;
            let active = s.order.len();
            let first = |r: usize| s.start[r * grid.ncx] as usize - nb1;
            // Run `q` starts at the first row holding grain `q · active / parts`;
            // the last one ends with the grid, empty rows included.
            let mut cut: Vec<usize> = (0..parts)
                .map(|q| partition_point(ncy, |r| first(r) < q * active / parts))
                .collect();
            cut.push(ncy);
            s.row_pairs.resize_with(parts, Vec::new);
            s.row_pairs.par_iter_mut().enumerate().for_each(|(q, buf)| {
                buf.clear();
                rows.list(cut[q]..cut[q + 1], buf);
            });
            for buf in &s.row_pairs {
                self.pairs.extend_from_slice(buf);
            }
        }
        let (pos, rad, skin) = (&grains.pos, &grains.radius, self.skin);
        if check_cruise {
            for i in 0..nb1 {
                for j in 0..grains.len() {
                    let cut = rad[i] + skin + rad[j];
                    if j != i && (j > i || j >= nb1) && (pos[i] - pos[j]).norm2() < cut * cut {
                        self.pairs.push([i as u32, j as u32]);
                    }
                }
            }
        }

        // 6. Histories: each old pair's grains at their new indices, grouped
        //    by the lower one (a counting sort), then looked up pair by pair.
        self.xi.clear();
        if keep_history {
            // Entries before `first_lost` kept their index; the others' new
            // indices are in `new_of`, from `first_lost` on (MAX: gone). Only
            // the grains from the first changed entry on are visited, not the
            // whole block.
            let base = first_lost;
            s.new_of.clear();
            s.new_of.resize(n - base, u32::MAX);
            for (q, &k) in s.tail.iter().enumerate() {
                s.new_of[k as usize - base] = (base + q) as u32;
            }
            let new_of = &s.new_of;
            let new = |k: u32| {
                if (k as usize) < base {
                    k
                } else {
                    new_of[k as usize - base]
                }
            };
            let mut w = 0;
            let mut lo0 = u32::MAX;
            for q in 0..s.old.len() {
                let ([a, b], x) = s.old[q];
                let (a, b) = (new(a), new(b));
                if a != u32::MAX && b != u32::MAX {
                    s.old[w] = ([a.min(b), a.max(b)], x);
                    lo0 = lo0.min(a.min(b));
                    w += 1;
                }
            }
            s.old.truncate(w);
            // Counting sort by the lower grain, over the lower grains' range
            // `lo0..` only.
            let n_new = grains.len();
            let lo0 = (lo0 as usize).min(n_new);
            s.count.clear();
            s.count.resize(n_new - lo0 + 1, 0);
            for &([lo, _], _) in &s.old {
                s.count[lo as usize - lo0 + 1] += 1;
            }
            for k in 0..n_new - lo0 {
                s.count[k + 1] += s.count[k];
            }
            s.start.clear();
            s.start.extend_from_slice(&s.count);
            s.by_low.clear();
            s.by_low.resize(w, (0, 0.0));
            for &([lo, hi], x) in &s.old {
                let slot = &mut s.count[lo as usize - lo0];
                s.by_low[*slot as usize] = (hi, x);
                *slot += 1;
            }
            let (start, by_low) = (&s.start, &s.by_low);
            let find = |&[i, j]: &[u32; 2]| {
                let (lo, hi) = (i.min(j) as usize, i.max(j));
                if lo < lo0 {
                    return 0.0;
                }
                by_low[start[lo - lo0] as usize..start[lo - lo0 + 1] as usize]
                    .iter()
                    .find(|e| e.0 == hi)
                    .map_or(0.0, |e| e.1)
            };
            if threads <= 1 {
                self.xi.extend(self.pairs.iter().map(find));
            } else {
                self.xi.par_extend(self.pairs.par_iter().map(find));
            }
        }
        // The rear's entries are still the same grains when they all come
        // before the first one that changed.
        s.rear = (rear.end <= first_lost && nb1 > 0).then_some(rear);
        self.drift = 0.0;
        self.builds += 1;
        Rebuilt {
            from: first_lost,
            block_box,
        }
    }

    /// Drop the grains whose index is in `remove` (sorted, unique) without a
    /// rebuild: the arrays close up in order, and the pairs of the grains
    /// left keep their order and histories. The list stays valid: deleting
    /// grains brings no pair closer.
    pub fn remove(&mut self, grains: &mut Grains, remove: &[u32], permute: &mut PermuteScratch) {
        let Some(&first) = remove.first() else {
            return;
        };
        self.scratch.edits += 1;
        let n = grains.len();
        let s = &mut self.scratch;
        s.rear = s.rear.filter(|r| r.end <= first as usize);
        // New index of each old one from `first` on (u32::MAX: removed).
        s.order.clear();
        s.cell.clear();
        let mut r = 0;
        for k in first as usize..n {
            if r < remove.len() && remove[r] as usize == k {
                s.cell.push(u32::MAX);
                r += 1;
            } else {
                s.cell.push((k - r) as u32);
                s.order.push(k as u32);
            }
        }
        grains.permute_from(first as usize, &s.order, permute, 1);
        let new_index = |k: u32| {
            if k < first {
                k
            } else {
                s.cell[(k - first) as usize]
            }
        };
        let keep_history = !self.xi.is_empty();
        let mut w = 0;
        for p in 0..self.pairs.len() {
            let [i, j] = self.pairs[p];
            let (a, b) = (new_index(i), new_index(j));
            if a != u32::MAX && b != u32::MAX {
                self.pairs[w] = [a, b];
                if keep_history {
                    self.xi[w] = self.xi[p];
                }
                w += 1;
            }
        }
        self.pairs.truncate(w);
        if keep_history {
            self.xi.truncate(w);
        }
        let in_block = remove.iter().take_while(|&&k| k < self.cruise.len).count();
        self.cruise.len -= in_block as u32;
    }

    /// Form the cruising block from the grains `candidate` accepts that have
    /// no listed pair (call right after a build, with no block yet): the
    /// largest group of them sharing one velocity, bit for bit, if it has at
    /// least `MIN_CRUISE` (64) grains. They move to the front of the arrays,
    /// ordered along that velocity; the pairs are renumbered. Returns true
    /// when a block was formed (the caller then rebuilds, which hands the
    /// grains near active ones back).
    pub fn form_cruise(
        &mut self,
        grains: &mut Grains,
        permute: &mut PermuteScratch,
        candidate: impl Fn(usize) -> bool,
    ) -> bool {
        let n = grains.len();
        if self.cruise.len != 0 || n < MIN_CRUISE {
            return false;
        }
        self.scratch.edits += 1;
        let mut paired = vec![false; n];
        for p in &self.pairs {
            paired[p[0] as usize] = true;
            paired[p[1] as usize] = true;
        }
        let bits = |v: V2| (v.x.to_bits(), v.y.to_bits());
        let mut cand: Vec<u32> = (0..n)
            .filter(|&k| !paired[k] && candidate(k))
            .map(|k| k as u32)
            .collect();
        if cand.len() < MIN_CRUISE {
            return false;
        }
        // The most common velocity (the smallest bit pattern among equals).
        let mut vels: Vec<(u64, u64)> =
            cand.iter().map(|&k| bits(grains.vel[k as usize])).collect();
        vels.sort_unstable();
        let (mut best, mut best_len, mut run) = (vels[0], 0usize, 0usize);
        for w in 0..vels.len() {
            run = if w > 0 && vels[w] == vels[w - 1] {
                run + 1
            } else {
                1
            };
            if run > best_len {
                (best, best_len) = (vels[w], run);
            }
        }
        if best_len < MIN_CRUISE {
            return false;
        }
        cand.retain(|&k| bits(grains.vel[k as usize]) == best);
        let vel = grains.vel[cand[0] as usize];
        let advance = |k: u32| grains.pos[k as usize].dot(vel);
        cand.sort_by(|&a, &b| advance(a).total_cmp(&advance(b)).then(a.cmp(&b)));
        let mut is_block = vec![false; n];
        for &k in &cand {
            is_block[k as usize] = true;
        }
        let rmax = cand
            .iter()
            .map(|&k| grains.radius[k as usize])
            .fold(0.0, Real::max);
        let mut order = cand;
        let nb = order.len();
        order.extend((0..n as u32).filter(|&k| !is_block[k as usize]));
        let mut new_index = vec![0u32; n];
        for (new, &old) in order.iter().enumerate() {
            new_index[old as usize] = new as u32;
        }
        grains.permute_from(0, &order, permute, 1);
        for p in &mut self.pairs {
            let (a, b) = (new_index[p[0] as usize], new_index[p[1] as usize]);
            *p = [a.min(b), a.max(b)];
        }
        self.cruise = Cruise {
            len: nb as u32,
            vel,
            rmax,
        };
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::grains::{GrainInit, Grains, Kind, PermuteScratch};
    use crate::math::V2;

    /// A jet grain of diameter 1 at rest at `(x, 0)`.
    fn jet_at(x: Real) -> GrainInit {
        GrainInit {
            kind: Kind::Jet,
            species: 0,
            pos: V2::new(x, 0.0),
            vel: V2::ZERO,
            omega: 0.0,
            diameter: 1.0,
            mass: 1.0,
            body_force: V2::ZERO,
        }
    }

    /// A frictionless list (skin 0.08) after its first build.
    fn first_build(grains: &mut Grains) -> NeighborList {
        let mut nl = NeighborList::new(0.08);
        let (permute, lag) = (&mut PermuteScratch::default(), &mut Lag::default());
        nl.rebuild(grains, &[], false, permute, lag, false, 1);
        nl
    }

    #[test]
    fn a_grain_flung_far_away_leaves_a_valid_grid() {
        for far in [1e7, 1e300, Real::MAX] {
            let mut grains = Grains::from_inits(&[jet_at(0.0), jet_at(0.99), jet_at(far)], false);
            let nl = first_build(&mut grains);
            assert_eq!(nl.pairs.len(), 1, "far = {far:e}");
            let [i, j] = nl.pairs[0];
            let (a, b) = (grains.pos[i as usize].x, grains.pos[j as usize].x);
            assert_eq!(a.min(b), 0.0);
            assert_eq!(a.max(b), 0.99);
        }
    }

    #[test]
    fn a_crowded_cell_reserves_per_grain_not_its_square() {
        // A grain far away makes the cells huge: the 3000 others, 2 d apart
        // (no pair), all fall in one cell. The pair buffer must grow by the
        // candidates of one grain at a time (some n), not by n² for the cell.
        let n = 3000;
        let mut inits: Vec<GrainInit> = (0..n).map(|k| jet_at(2.0 * k as Real)).collect();
        inits.push(jet_at(1e300));
        let mut grains = Grains::from_inits(&inits, false);
        let nl = first_build(&mut grains);
        assert!(nl.pairs.is_empty());
        assert!(
            nl.pairs.capacity() < 4 * n,
            "capacity {} for {n} grains",
            nl.pairs.capacity()
        );
    }
}
