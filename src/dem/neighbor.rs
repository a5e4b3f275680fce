//! Cell-list neighbour search and the Verlet pair list.
//!
//! Grains are binned into square cells no smaller than the largest
//! interaction range (`2 R_max + skin`), the arrays are sorted by cell
//! (row-major, stable) for locality, and every pair closer than
//! `Ri + Rj + skin` in which at least one grain is a jet grain is listed once,
//! `i < j`, in cell order. The list stays valid until the grains have moved,
//! together, more than the skin; the caller tracks that bound.
//!
//! Tangential histories live beside the pairs and are carried from one list
//! to the next by the pair's stable ids, so a rebuild never changes physics.

use crate::dem::grains::{Grains, Kind};
use crate::math::Real;
use serde::{Deserialize, Serialize};

/// Most cells along one axis; a grain beyond is clamped into the edge cell,
/// which keeps the search correct (clamping never separates neighbours).
const MAX_CELLS_PER_AXIS: usize = 8192;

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
    #[serde(skip)]
    scratch: Scratch,
}

/// Reusable buffers of a build (never part of the state).
#[derive(Clone, Debug, Default)]
struct Scratch {
    cell: Vec<u32>,
    count: Vec<u32>,
    start: Vec<u32>,
    order: Vec<u32>,
    old: Vec<(u64, Real)>,
}

/// Scratch is not state: it never makes two lists differ.
impl PartialEq for Scratch {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// Key of a pair of stable ids, independent of their order.
#[inline]
fn pair_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

impl NeighborList {
    /// An empty list with the given skin; `frictional` decides whether histories are kept.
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

    /// Rebuild: drop the grains whose index is in `remove` (sorted, unique),
    /// sort the rest by cell, list the pairs and carry histories over.
    /// `keep_history` is true for frictional scenes.
    pub fn rebuild(
        &mut self,
        grains: &mut Grains,
        remove: &[u32],
        keep_history: bool,
        permute: &mut crate::dem::grains::PermuteScratch,
    ) {
        let s = &mut self.scratch;
        // 1. Histories of touching pairs, keyed by stable ids.
        s.old.clear();
        if keep_history {
            for (p, &x) in self.pairs.iter().zip(&self.xi) {
                if x != 0.0 {
                    s.old.push((
                        pair_key(grains.id[p[0] as usize], grains.id[p[1] as usize]),
                        x,
                    ));
                }
            }
            s.old.sort_unstable_by_key(|e| e.0);
        }

        // 2. Cells of the grains kept.
        let n = grains.len();
        let mut rmax: Real = 0.0;
        let (mut x0, mut y0, mut x1, mut y1) = (Real::MAX, Real::MAX, Real::MIN, Real::MIN);
        for k in 0..n {
            let p = grains.pos[k];
            x0 = x0.min(p.x);
            y0 = y0.min(p.y);
            x1 = x1.max(p.x);
            y1 = y1.max(p.y);
            rmax = rmax.max(grains.radius[k]);
        }
        let h = 2.0 * rmax + self.skin;
        let inv_h = 1.0 / h;
        let (ncx, ncy) = if n == 0 {
            (1, 1)
        } else {
            // Capped as floats, so a grain flung far away (or a span beyond
            // usize) still gives a valid, if coarse, grid.
            let cells = |span: Real| {
                ((span * inv_h).min((MAX_CELLS_PER_AXIS - 1) as Real) as usize + 1)
                    .min(MAX_CELLS_PER_AXIS)
            };
            (cells(x1 - x0), cells(y1 - y0))
        };
        let ncell = ncx * ncy;
        s.cell.clear();
        s.cell.extend(grains.pos.iter().map(|p| {
            let cx = (((p.x - x0) * inv_h) as usize).min(ncx - 1);
            let cy = (((p.y - y0) * inv_h) as usize).min(ncy - 1);
            (cy * ncx + cx) as u32
        }));
        let mut ri = 0;
        for &k in remove {
            s.cell[k as usize] = u32::MAX;
            ri += 1;
        }
        debug_assert_eq!(ri, remove.len());

        // 3. Stable counting sort by cell.
        s.count.clear();
        s.count.resize(ncell + 1, 0);
        for &c in &s.cell {
            if c != u32::MAX {
                s.count[c as usize + 1] += 1;
            }
        }
        for c in 0..ncell {
            s.count[c + 1] += s.count[c];
        }
        s.start.clear();
        s.start.extend_from_slice(&s.count);
        s.order.clear();
        s.order.resize(n - remove.len(), 0);
        for (k, &c) in s.cell.iter().enumerate() {
            if c != u32::MAX {
                let slot = &mut s.count[c as usize];
                s.order[*slot as usize] = k as u32;
                *slot += 1;
            }
        }
        grains.permute(&s.order, permute);

        // 4. Pairs, half stencil: same cell (j > i), +x, and the three cells of the next row.
        self.pairs.clear();
        let skin = self.skin;
        let pos = &grains.pos;
        let rad = &grains.radius;
        let kind = &grains.kind;
        for cy in 0..ncy {
            for cx in 0..ncx {
                let c = cy * ncx + cx;
                let (a0, a1) = (s.start[c] as usize, s.start[c + 1] as usize);
                if a0 == a1 {
                    continue;
                }
                let mut stencil = [(0usize, 0usize); 4];
                let mut ns = 0;
                if cx + 1 < ncx {
                    stencil[ns] = (s.start[c + 1] as usize, s.start[c + 2] as usize);
                    ns += 1;
                }
                if cy + 1 < ncy {
                    let lo = cx.saturating_sub(1);
                    let hi = (cx + 1).min(ncx - 1);
                    let r0 = (cy + 1) * ncx;
                    // Cells lo..=hi of the next row are contiguous in the sorted arrays.
                    stencil[ns] = (s.start[r0 + lo] as usize, s.start[r0 + hi + 1] as usize);
                    ns += 1;
                }
                for i in a0..a1 {
                    let pi = pos[i];
                    let ri_s = rad[i] + skin;
                    let jet_i = kind[i] == Kind::Jet;
                    let scan = |j0: usize, j1: usize, pairs: &mut Vec<[u32; 2]>| {
                        for j in j0..j1 {
                            if !jet_i && kind[j] != Kind::Jet {
                                continue;
                            }
                            let cut = ri_s + rad[j];
                            if (pi - pos[j]).norm2() < cut * cut {
                                pairs.push([i as u32, j as u32]);
                            }
                        }
                    };
                    scan(i + 1, a1, &mut self.pairs);
                    for &(j0, j1) in &stencil[..ns] {
                        scan(j0, j1, &mut self.pairs);
                    }
                }
            }
        }

        // 5. Histories, by stable ids.
        self.xi.clear();
        if keep_history {
            let old = &s.old;
            self.xi.extend(self.pairs.iter().map(|p| {
                let key = pair_key(grains.id[p[0] as usize], grains.id[p[1] as usize]);
                match old.binary_search_by_key(&key, |e| e.0) {
                    Ok(k) => old[k].1,
                    Err(_) => 0.0,
                }
            }));
        }
        self.drift = 0.0;
        self.builds += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::grains::{GrainInit, Grains, Kind, PermuteScratch};
    use crate::math::V2;

    #[test]
    fn a_grain_flung_far_away_leaves_a_valid_grid() {
        let g = |x: Real| GrainInit {
            kind: Kind::Jet,
            species: 0,
            pos: V2::new(x, 0.0),
            vel: V2::ZERO,
            omega: 0.0,
            diameter: 1.0,
            mass: 1.0,
            body_force: V2::ZERO,
        };
        for far in [1e7, 1e300, Real::MAX] {
            let mut grains = Grains::from_inits(&[g(0.0), g(0.99), g(far)], false);
            let mut nl = NeighborList::new(0.08);
            nl.rebuild(&mut grains, &[], false, &mut PermuteScratch::default());
            assert_eq!(nl.pairs.len(), 1, "far = {far:e}");
            let [i, j] = nl.pairs[0];
            let (a, b) = (grains.pos[i as usize].x, grains.pos[j as usize].x);
            assert_eq!(a.min(b), 0.0);
            assert_eq!(a.max(b), 0.99);
        }
    }
}
