//! The contact loop in three passes over a run of listed pairs (the whole
//! list in the serial step, one chunk of it per task in the threaded one).
//!
//! About four in five listed pairs do not touch, in no order a branch
//! predictor could learn, so a loop that tests and then works on each pair
//! loses its pipeline at most pairs. Here the work is split:
//!
//! 1. [`find`] tests every pair of the run without a branch, writes the
//!    numbers of the touching ones one after the other into [`Touching`],
//!    and forgets the history of the others. It reads two positions and
//!    the pair's `Ri + Rj`, kept per pair while the list stays the same
//!    ([`Reach`]).
//! 2. [`sums`] applies the contact law to the touching pairs, four at a
//!    time, with no branch (the Coulomb cap is a select),
//! 3. and hands each pair's force and torques to a [`Sink`] pair by pair
//!    in list order: [`Totals`] adds them into the grains' arrays (serial
//!    step), the threaded step's sink adds those of the grains its chunk
//!    owns and defers the rest.
//!
//! Both passes come in two forms with the same bits: AVX2 vector
//! instructions where the build has them (a host-CPU or x86-64-v3 build),
//! and portable code elsewhere. Each lane of the vector form makes the
//! operations of [`contact::pair`] in the same order: IEEE 754 rounds each
//! operation alike in every lane, and no multiply-add is fused, so a lane's
//! results are the scalar code's bits. The sums of pass 3 take the pairs in
//! list order, as a loop of one pass does, so the forces and the histories
//! are that loop's bits (`tests::three_passes_match_one`).

use crate::dem::contact::{self, LawCoefficients, Side, Tangential};
use crate::math::{Real, V2};

/// The grain state the contact loop reads.
#[derive(Clone, Copy)]
pub(super) struct Kinematics<'a> {
    pub(super) pos: &'a [V2],
    pub(super) vel: &'a [V2],
    pub(super) rad: &'a [Real],
    pub(super) omega: &'a [Real],
}

impl Kinematics<'_> {
    /// Grain `k` as one side of a contact (no spin without friction).
    #[inline(always)]
    pub(super) fn side<T: Tangential>(&self, k: usize) -> Side {
        Side {
            pos: self.pos[k],
            vel: self.vel[k],
            omega: if T::ON { self.omega[k] } else { 0.0 },
            radius: self.rad[k],
        }
    }
}

/// What is kept per listed pair while the list stays the same: `Ri + Rj`
/// and `2 min(Ri, Rj)`, for the list of `kept_for`
/// ([`NeighborList::edits`](crate::dem::neighbor::NeighborList::edits) and
/// length).
#[derive(Clone, Debug, Default)]
pub(super) struct Reach {
    reach: Vec<Real>,
    dmin: Vec<Real>,
    kept_for: Option<(u64, usize)>,
}

impl Reach {
    /// The numbers of `pairs`, list `edits`, over grains of radii `rad`
    /// (kept when they are already those of that list); on the current
    /// rayon pool when `threads > 1`.
    pub(super) fn prepare(&mut self, pairs: &[[u32; 2]], edits: u64, rad: &[Real], threads: usize) {
        if self.kept_for == Some((edits, pairs.len())) {
            return;
        }
        let grains = rad.len();
        let reach = |&[i, j]: &[u32; 2]| {
            let (i, j) = (i as usize, j as usize);
            check(i, j, grains);
            rad[i] + rad[j]
        };
        let dmin = |&[i, j]: &[u32; 2]| 2.0 * rad[i as usize].min(rad[j as usize]);
        self.reach.clear();
        self.dmin.clear();
        if threads > 1 {
            use rayon::prelude::*;
            self.reach.par_extend(pairs.par_iter().map(reach));
            self.dmin.par_extend(pairs.par_iter().map(dmin));
        } else {
            self.reach.extend(pairs.iter().map(reach));
            self.dmin.extend(pairs.iter().map(dmin));
        }
        self.kept_for = Some((edits, pairs.len()));
    }

    /// The numbers of the pairs `from..` of the prepared list.
    pub(super) fn span(&self, from: usize) -> Span<'_> {
        Span {
            reach: &self.reach[from..],
            dmin: &self.dmin[from..],
        }
    }
}

/// The per-pair numbers of a run of listed pairs, from its first.
#[derive(Clone, Copy)]
pub(super) struct Span<'a> {
    reach: &'a [Real],
    dmin: &'a [Real],
}

/// The touching pairs of one sweep over a run of pairs, in list order
/// (entries `0..len`, numbered within the run). `pair` holds four entries
/// more than the run has pairs, so that the vector form can always store
/// four entries where it stands.
#[derive(Clone, Debug, Default)]
pub(super) struct Touching {
    /// Touching pairs found by the last [`find`].
    pub len: usize,
    /// Their numbers in the run.
    pair: Vec<u32>,
}

impl Touching {
    /// The numbers of the touching pairs, in order.
    pub fn entries(&self) -> &[u32] {
        &self.pair[..self.len]
    }
}

/// The largest overlap ratio `δ / (2 min(Ri, Rj))` met so far, and its pair.
#[derive(Clone, Copy, Debug)]
pub(super) struct Worst {
    pub ratio: Real,
    pub pair: Option<[u32; 2]>,
}

impl Worst {
    /// A division only for an overlap that may beat the worst: the filter is
    /// looser than the test by far more than the rounding of either side.
    const FILTER: Real = 1.0 - 1e-9;

    /// Take in the overlap `delta` of `pair`.
    #[inline(always)]
    fn offer(&mut self, delta: Real, dmin: Real, pair: [u32; 2]) {
        if delta > self.ratio * dmin * Self::FILTER {
            let ratio = delta / dmin;
            if ratio > self.ratio {
                self.ratio = ratio;
                self.pair = Some(pair);
            }
        }
    }
}

/// Where the forces of [`sums`] go, pair by pair in list order.
pub(super) trait Sink {
    /// Whether the sink has an entry for every grain below `n` (forces,
    /// and torques when `spin`).
    fn holds(&self, n: usize, spin: bool) -> bool;

    /// Add `f` into grain `i`'s force and subtract it from `j`'s; with
    /// friction (`tq = Some((ti, tj))`), subtract `ti` from `i`'s torque and
    /// `tj` from `j`'s.
    ///
    /// # Safety
    /// `i` and `j` are below the `n` the sink [holds](Sink::holds), torques
    /// included when given.
    unsafe fn add(&mut self, i: usize, j: usize, f: V2, tq: Option<(Real, Real)>);
}

/// The serial sink: forces into `acc` and torques (with friction) into
/// `tq`, one entry per grain.
pub(super) struct Totals<'a> {
    pub acc: &'a mut [V2],
    pub tq: &'a mut [Real],
}

impl Sink for Totals<'_> {
    fn holds(&self, n: usize, spin: bool) -> bool {
        self.acc.len() >= n && (!spin || self.tq.len() >= n)
    }

    #[inline(always)]
    unsafe fn add(&mut self, i: usize, j: usize, f: V2, tq: Option<(Real, Real)>) {
        // SAFETY: as the caller promises.
        unsafe {
            *self.acc.get_unchecked_mut(i) += f;
            *self.acc.get_unchecked_mut(j) -= f;
            if let Some((ti, tj)) = tq {
                *self.tq.get_unchecked_mut(i) -= ti;
                *self.tq.get_unchecked_mut(j) -= tj;
            }
        }
    }
}

/// Pass 1: write the touching pairs of `pairs` (numbers `r`) into `t`,
/// with `δ > 0` as [`contact::pair`] decides it (`|d|² ≥ (Ri + Rj)²`
/// fails, NaN included), and set the history of every other pair to zero.
pub(super) fn find<T: Tangential>(
    pairs: &[[u32; 2]],
    r: Span<'_>,
    k: &Kinematics<'_>,
    xi: &mut [Real],
    t: &mut Touching,
) {
    assert!(r.reach.len() >= pairs.len() && r.dmin.len() >= pairs.len());
    if t.pair.len() < pairs.len() + 4 {
        t.pair.resize(pairs.len() + 4, 0);
    }
    let xi = if T::ON { &mut xi[..pairs.len()] } else { xi };
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    let (done, len) = if pairs.len() < 1 << 31 {
        // SAFETY: the build enables AVX2, the pair numbers fit their
        // 32-bit lanes, `t` has room, `r` covers the pairs, and `xi` holds
        // one history per pair when `T::ON`.
        unsafe { avx2::find::<T>(pairs, r, k, xi, t) }
    } else {
        (0, 0)
    };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    let (done, len) = (0, 0);
    t.len = portable::find::<T>(pairs, r, done, len, k, xi, t);
}

/// The overlap `δ = (Ri + Rj) − |d|` of every touching pair of `pairs`
/// (numbers `r`), as `f(p, δ)` in list order: the pairs that [`find`]
/// takes, by the law's touch test, with no history touched (a diagnostic
/// pass: the energy's, between steps).
pub(super) fn overlaps(
    pairs: &[[u32; 2]],
    r: Span<'_>,
    k: &Kinematics<'_>,
    t: &mut Touching,
    mut f: impl FnMut(usize, Real),
) {
    find::<contact::NoFriction>(pairs, r, k, &mut [], t);
    for &p in t.entries() {
        let p = p as usize;
        let [i, j] = pairs[p];
        let d2 = (k.pos[i as usize] - k.pos[j as usize]).norm2();
        f(p, r.reach[p] - d2.sqrt());
    }
}

/// Passes 2 and 3: the law for the touching pairs `t` (entries that
/// [`find`] wrote, in order: [`Touching::entries`] or a run of them),
/// advancing their histories, the forces and torques into `out`, pair by
/// pair in list order, and the overlaps offered to `worst` in the same order.
#[allow(clippy::too_many_arguments)]
pub(super) fn sums<T: Tangential, S: Sink>(
    law: &LawCoefficients,
    pairs: &[[u32; 2]],
    r: Span<'_>,
    k: &Kinematics<'_>,
    xi: &mut [Real],
    t: &[u32],
    out: &mut S,
    worst: &mut Worst,
) {
    let n = k.pos.len();
    assert!(k.vel.len() >= n && k.rad.len() >= n && out.holds(n, T::ON));
    assert!(!T::ON || k.omega.len() >= n);
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    // SAFETY: the build enables AVX2; `find` checked these pairs' indices
    // against `n`, which every array holds (above), and made the room.
    let done = unsafe { avx2::sums::<T, S>(law, pairs, r, k, xi, t, out, worst) };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    let done = 0;
    portable::sums::<T, S>(law, pairs, r, done, k, xi, t, out, worst);
}

/// The panic of a pair that names a grain beyond the arrays, out of line:
/// the loop then keeps its indices in registers.
#[cold]
#[inline(never)]
fn bad_pair(i: usize, j: usize, n: usize) -> ! {
    panic!("pair ({i}, {j}) of {n} grains")
}

/// The panic of a pair that names a grain beyond the arrays.
fn check(i: usize, j: usize, n: usize) {
    if i >= n || j >= n {
        bad_pair(i, j, n);
    }
}

/// The portable form, also the vector form's tail and the reference it is
/// tested against.
mod portable {
    use super::*;

    /// Pass 1 from pair `from` on, with `len` touching pairs found before;
    /// returns the count after all pairs.
    pub(super) fn find<T: Tangential>(
        pairs: &[[u32; 2]],
        r: Span<'_>,
        from: usize,
        mut len: usize,
        k: &Kinematics<'_>,
        xi: &mut [Real],
        t: &mut Touching,
    ) -> usize {
        let n = k.pos.len();
        for (p, &[i, j]) in pairs.iter().enumerate().skip(from) {
            let (i, j) = (i as usize, j as usize);
            check(i, j, n);
            let rs = r.reach[p];
            // Apart: `r2 ≥ rs²`, ordered (a NaN pair goes on to the law).
            let apart = (k.pos[i] - k.pos[j]).norm2() >= rs * rs;
            if T::ON && apart {
                xi[p] = 0.0;
            }
            t.pair[len] = p as u32;
            len += !apart as usize;
        }
        len
    }

    /// Passes 2 and 3 from touching pair `from` on.
    #[allow(clippy::too_many_arguments)]
    pub(super) fn sums<T: Tangential, S: Sink>(
        law: &LawCoefficients,
        pairs: &[[u32; 2]],
        r: Span<'_>,
        from: usize,
        k: &Kinematics<'_>,
        xi: &mut [Real],
        t: &[u32],
        out: &mut S,
        worst: &mut Worst,
    ) {
        for &p in &t[from..] {
            let p = p as usize;
            let [i, j] = pairs[p];
            let (iu, ju) = (i as usize, j as usize);
            let (si, sj) = (k.side::<T>(iu), k.side::<T>(ju));
            let d = si.pos - sj.pos;
            let dist = d.norm2().sqrt();
            let mut dummy = 0.0;
            let x = if T::ON { &mut xi[p] } else { &mut dummy };
            let f = contact::law::<T>(
                law,
                r.reach[p] - dist,
                (1.0 / dist) * d,
                si.vel - sj.vel,
                si.radius * si.omega + sj.radius * sj.omega,
                x,
            );
            // SAFETY: `k.side` checked both indices against the grain
            // count, which `out` holds (`sums`).
            unsafe {
                let tq = T::ON.then_some((si.radius * f.ft, sj.radius * f.ft));
                out.add(iu, ju, f.force, tq);
            }
            worst.offer(f.delta, r.dmin[p], [i, j]);
        }
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::*;
    use std::arch::x86_64::*;

    /// For each 4-bit mask, the lanes of its set bits first, in order.
    const fn lanes() -> [[i32; 4]; 16] {
        let mut out = [[0; 4]; 16];
        let mut m = 0;
        while m < 16 {
            let (mut at, mut l) = (0, 0);
            while l < 4 {
                if m & (1 << l) != 0 {
                    out[m][at] = l;
                    at += 1;
                }
                l += 1;
            }
            m += 1;
        }
        out
    }
    static SELECT: [[i32; 4]; 16] = lanes();

    /// `v[k]` for the four `k` of `idx`, in their order. Loads and
    /// inserts: this CPU's gathers are several times slower.
    #[inline(always)]
    unsafe fn load4(v: &[Real], idx: [usize; 4]) -> __m256d {
        let b = v.as_ptr();
        _mm256_setr_pd(
            *b.add(idx[0]),
            *b.add(idx[1]),
            *b.add(idx[2]),
            *b.add(idx[3]),
        )
    }

    /// The `x` and `y` of `v[k]` for the four `k` of `idx`, in their order.
    #[inline(always)]
    unsafe fn load4_v2(v: &[V2], idx: [usize; 4]) -> (__m256d, __m256d) {
        let b = v.as_ptr().cast::<Real>();
        let at = |l: usize| _mm_loadu_pd(b.add(2 * idx[l]));
        // (v0, v2) and (v1, v3): unpacking takes x0 x1 x2 x3 and y0 y1 y2 y3.
        let a = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(at(0)), at(2));
        let c = _mm256_insertf128_pd::<1>(_mm256_castpd128_pd256(at(1)), at(3));
        (_mm256_unpacklo_pd(a, c), _mm256_unpackhi_pd(a, c))
    }

    /// `d = ri − rj` and `|d|²` of four pairs, as [`contact::pair`] forms them.
    #[inline(always)]
    unsafe fn separation(pos: &[V2], iv: [usize; 4], jv: [usize; 4]) -> [__m256d; 3] {
        let (xi, yi) = load4_v2(pos, iv);
        let (xj, yj) = load4_v2(pos, jv);
        let (dx, dy) = (_mm256_sub_pd(xi, xj), _mm256_sub_pd(yi, yj));
        [
            dx,
            dy,
            _mm256_add_pd(_mm256_mul_pd(dx, dx), _mm256_mul_pd(dy, dy)),
        ]
    }

    /// The grains of the four pairs numbered `p`.
    #[inline(always)]
    unsafe fn grains(pairs: &[[u32; 2]], p: [usize; 4]) -> ([usize; 4], [usize; 4]) {
        let b = pairs.as_ptr();
        let side = |s: usize| p.map(|p| (*b.add(p))[s] as usize);
        (side(0), side(1))
    }

    /// Pass 1 over the pairs in groups of four; returns the pairs done and
    /// the touching ones found.
    ///
    /// # Safety
    /// AVX2 must be available, there must be fewer than 2³¹ pairs, `t` must
    /// have room for them, `r` must cover them, and `xi` must hold one
    /// history per pair when `T::ON`.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn find<T: Tangential>(
        pairs: &[[u32; 2]],
        r: Span<'_>,
        k: &Kinematics<'_>,
        xi: &mut [Real],
        t: &mut Touching,
    ) -> (usize, usize) {
        let n = k.pos.len();
        let fours = pairs.len() / 4;
        if fours == 0 || n == 0 {
            return (0, 0);
        }
        let last = _mm256_set1_epi32((n - 1) as i32);
        let step = _mm_setr_epi32(0, 1, 2, 3);
        let zero = _mm256_setzero_pd();
        let src = pairs.as_ptr().cast::<__m256i>();
        let mut len = 0;
        for q in 0..fours {
            // Every index at most n − 1 (unsigned), or the panic.
            let v = _mm256_loadu_si256(src.add(q));
            let ok = _mm256_cmpeq_epi32(_mm256_min_epu32(v, last), v);
            if _mm256_movemask_epi8(ok) != -1 {
                for &[i, j] in &pairs[4 * q..4 * q + 4] {
                    check(i as usize, j as usize, n);
                }
            }
            let (iv, jv) = grains(pairs, [0, 1, 2, 3].map(|l| 4 * q + l));
            let [_, _, r2] = separation(k.pos, iv, jv);
            let rs = _mm256_loadu_pd(r.reach.as_ptr().add(4 * q));
            // Apart: `r2 ≥ rs²`, ordered (a NaN pair goes on to the law).
            let apart = _mm256_cmp_pd::<_CMP_GE_OQ>(r2, _mm256_mul_pd(rs, rs));
            if T::ON {
                _mm256_maskstore_pd(xi.as_mut_ptr().add(4 * q), _mm256_castpd_si256(apart), zero);
            }
            let m = !_mm256_movemask_pd(apart) as usize & 0xF;
            let p = _mm_add_epi32(_mm_set1_epi32(4 * q as i32), step);
            let sel = _mm_loadu_si128(SELECT[m].as_ptr().cast());
            let p = _mm_castps_si128(_mm_permutevar_ps(_mm_castsi128_ps(p), sel));
            _mm_storeu_si128(t.pair.as_mut_ptr().add(len).cast(), p);
            len += m.count_ones() as usize;
        }
        (4 * fours, len)
    }

    /// Passes 2 and 3 over the touching pairs in groups of four; returns
    /// the pairs done.
    ///
    /// # Safety
    /// AVX2 must be available, `t` must hold what [`find`] wrote for these
    /// pairs, and every array of `k` and `out` must hold every grain the
    /// pairs name.
    #[target_feature(enable = "avx2")]
    #[allow(clippy::too_many_arguments)]
    pub(super) unsafe fn sums<T: Tangential, S: Sink>(
        law: &LawCoefficients,
        pairs: &[[u32; 2]],
        r: Span<'_>,
        k: &Kinematics<'_>,
        xi: &mut [Real],
        t: &[u32],
        out: &mut S,
        worst: &mut Worst,
    ) -> usize {
        let fours = t.len() / 4;
        let one = _mm256_set1_pd(1.0);
        let sign = _mm256_set1_pd(-0.0);
        let filter = _mm256_set1_pd(Worst::FILTER);
        let (kn, eta_n) = (_mm256_set1_pd(law.kn), _mm256_set1_pd(law.eta_n));
        let (kt, eta_t) = (_mm256_set1_pd(law.kt), _mm256_set1_pd(law.eta_t));
        let (neg_kt, mu, dt) = (
            _mm256_set1_pd(-law.kt),
            _mm256_set1_pd(law.mu_p),
            _mm256_set1_pd(law.dt),
        );
        let mut ti = [0.0; 4];
        let mut tj = [0.0; 4];
        for q in 0..fours {
            let b = t.as_ptr().add(4 * q);
            let pv = [0, 1, 2, 3].map(|l| *b.add(l) as usize);
            let (iv, jv) = grains(pairs, pv);
            // contact::pair: d, r, n = (1/r) d, g = vi − vj; then the law.
            let [dx, dy, r2] = separation(k.pos, iv, jv);
            let dist = _mm256_sqrt_pd(r2);
            let inv = _mm256_div_pd(one, dist);
            let (nx, ny) = (_mm256_mul_pd(inv, dx), _mm256_mul_pd(inv, dy));
            let delta = _mm256_sub_pd(load4(r.reach, pv), dist);
            let (vxi, vyi) = load4_v2(k.vel, iv);
            let (vxj, vyj) = load4_v2(k.vel, jv);
            let (gx, gy) = (_mm256_sub_pd(vxi, vxj), _mm256_sub_pd(vyi, vyj));
            let gn = _mm256_add_pd(_mm256_mul_pd(gx, nx), _mm256_mul_pd(gy, ny));
            let fn_ = _mm256_sub_pd(_mm256_mul_pd(kn, delta), _mm256_mul_pd(eta_n, gn));
            let mut fx = _mm256_mul_pd(fn_, nx);
            let mut fy = _mm256_mul_pd(fn_, ny);
            if T::ON {
                let (ri, rj) = (load4(k.rad, iv), load4(k.rad, jv));
                let (wi, wj) = (load4(k.omega, iv), load4(k.omega, jv));
                let spin = _mm256_add_pd(_mm256_mul_pd(ri, wi), _mm256_mul_pd(rj, wj));
                // t = n⊥ = (−ny, nx).
                let tx = _mm256_xor_pd(ny, sign);
                let vt = _mm256_sub_pd(
                    _mm256_add_pd(_mm256_mul_pd(gx, tx), _mm256_mul_pd(gy, nx)),
                    spin,
                );
                let x = _mm256_add_pd(load4(xi, pv), _mm256_mul_pd(vt, dt));
                let ft = _mm256_sub_pd(_mm256_mul_pd(neg_kt, x), _mm256_mul_pd(eta_t, vt));
                // The cap: |Ft| > μp |Fn| gives Ft = ±μp |Fn| and the spring
                // that makes it, −(Ft + ηt vt) / kt.
                let cap = _mm256_mul_pd(mu, _mm256_andnot_pd(sign, fn_));
                let over = _mm256_cmp_pd::<_CMP_GT_OQ>(_mm256_andnot_pd(sign, ft), cap);
                let ft = _mm256_blendv_pd(ft, _mm256_or_pd(cap, _mm256_and_pd(sign, ft)), over);
                let back = _mm256_div_pd(
                    _mm256_xor_pd(_mm256_add_pd(ft, _mm256_mul_pd(eta_t, vt)), sign),
                    kt,
                );
                let mut lanes = [0.0; 4];
                _mm256_storeu_pd(lanes.as_mut_ptr(), _mm256_blendv_pd(x, back, over));
                for (&p, x) in pv.iter().zip(lanes) {
                    *xi.get_unchecked_mut(p) = x;
                }
                fx = _mm256_add_pd(fx, _mm256_mul_pd(ft, tx));
                fy = _mm256_add_pd(fy, _mm256_mul_pd(ft, nx));
                _mm256_storeu_pd(ti.as_mut_ptr(), _mm256_mul_pd(ri, ft));
                _mm256_storeu_pd(tj.as_mut_ptr(), _mm256_mul_pd(rj, ft));
            }
            // The forces as (x, y) of the pairs 0 and 2, and of 1 and 3.
            let (even, odd) = (_mm256_unpacklo_pd(fx, fy), _mm256_unpackhi_pd(fx, fy));
            let mut f = [V2::ZERO; 4];
            let fp = f.as_mut_ptr().cast::<Real>();
            _mm_storeu_pd(fp, _mm256_castpd256_pd128(even));
            _mm_storeu_pd(fp.add(2), _mm256_castpd256_pd128(odd));
            _mm_storeu_pd(fp.add(4), _mm256_extractf128_pd::<1>(even));
            _mm_storeu_pd(fp.add(6), _mm256_extractf128_pd::<1>(odd));
            for l in 0..4 {
                out.add(iv[l], jv[l], f[l], T::ON.then_some((ti[l], tj[l])));
            }
            // Lanes that may beat the worst so far (a superset: the worst
            // only grows), offered one by one in order.
            let dmin = load4(r.dmin, pv);
            let bar = _mm256_mul_pd(_mm256_mul_pd(_mm256_set1_pd(worst.ratio), dmin), filter);
            let may = _mm256_movemask_pd(_mm256_cmp_pd::<_CMP_GT_OQ>(delta, bar));
            if may != 0 {
                let mut d = [0.0; 4];
                _mm256_storeu_pd(d.as_mut_ptr(), delta);
                for l in 0..4 {
                    if may & (1 << l) != 0 {
                        worst.offer(d[l], r.dmin[pv[l]], *pairs.get_unchecked(pv[l]));
                    }
                }
            }
        }
        4 * fours
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::contact::{Coulomb, NoFriction};
    use crate::dem::material::Material;
    use crate::dem::rng::Rng;

    /// Grains at random around a packing's spacing, so that about one
    /// listed pair in four touches, with some NaN positions and some fast
    /// sliding (the Coulomb cap) among them.
    struct Scene {
        pos: Vec<V2>,
        vel: Vec<V2>,
        rad: Vec<Real>,
        omega: Vec<Real>,
        pairs: Vec<[u32; 2]>,
        xi: Vec<Real>,
    }

    fn scene(n: usize, seed: u64) -> Scene {
        let mut rng = Rng::new(seed);
        let mut u = move |a: Real, b: Real| {
            a + (b - a) * (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real
        };
        let mut s = Scene {
            pos: (0..n).map(|_| V2::new(u(0.0, 6.0), u(0.0, 6.0))).collect(),
            vel: (0..n)
                .map(|_| V2::new(u(-2.0, 2.0), u(-2.0, 2.0)))
                .collect(),
            rad: (0..n)
                .map(|_| if u(0.0, 1.0) < 0.5 { 0.5 } else { 0.7 })
                .collect(),
            omega: (0..n).map(|_| u(-5.0, 5.0)).collect(),
            pairs: Vec::new(),
            xi: Vec::new(),
        };
        for i in 0..n {
            for j in i + 1..n {
                let rs = s.rad[i] + s.rad[j];
                if (s.pos[i] - s.pos[j]).norm() < rs + 0.4 {
                    s.pairs.push([i as u32, j as u32]);
                }
            }
        }
        s.pos[n / 3].x = Real::NAN;
        s.xi = s.pairs.iter().map(|_| u(-0.2, 0.2)).collect();
        s
    }

    /// What the one-pass loop (the engine's before the sweep) computed:
    /// forces, torques, histories, contacts and the worst overlap.
    struct Result {
        acc: Vec<V2>,
        tq: Vec<Real>,
        xi: Vec<Real>,
        contacts: usize,
        worst: (Real, Option<[u32; 2]>),
    }

    fn one_pass<T: Tangential>(law: &LawCoefficients, s: &Scene, k: &Kinematics<'_>) -> Result {
        let n = s.pos.len();
        let mut r = Result {
            acc: vec![V2::ZERO; n],
            tq: vec![0.0; n],
            xi: s.xi.clone(),
            contacts: 0,
            worst: (0.01, None),
        };
        for (p, &[i, j]) in s.pairs.iter().enumerate() {
            let (i, j) = (i as usize, j as usize);
            let mut dummy = 0.0;
            let x = if T::ON { &mut r.xi[p] } else { &mut dummy };
            let Some(c) = contact::pair::<T>(law, &k.side::<T>(i), &k.side::<T>(j), x) else {
                *x = 0.0;
                continue;
            };
            r.acc[i] += c.force;
            r.acc[j] -= c.force;
            if T::ON {
                r.tq[i] -= s.rad[i] * c.ft;
                r.tq[j] -= s.rad[j] * c.ft;
            }
            r.contacts += 1;
            let ratio = c.delta / (2.0 * s.rad[i].min(s.rad[j]));
            if ratio > r.worst.0 {
                r.worst = (ratio, Some([i as u32, j as u32]));
            }
        }
        r
    }

    fn bits(v: &[Real]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    fn bits2(v: &[V2]) -> Vec<[u64; 2]> {
        v.iter().map(|a| [a.x.to_bits(), a.y.to_bits()]).collect()
    }

    /// The sweep's results, with the vector form where built (`wide`) or
    /// the portable one alone.
    fn sweep<T: Tangential>(
        law: &LawCoefficients,
        s: &Scene,
        k: &Kinematics<'_>,
        wide: bool,
    ) -> Result {
        let n = s.pos.len();
        let (mut acc, mut tq, mut xi) = (vec![V2::ZERO; n], vec![0.0; n], s.xi.clone());
        let mut t = Touching::default();
        let mut reach = Reach::default();
        reach.prepare(&s.pairs, 0, &s.rad, 1);
        let r = reach.span(0);
        let mut out = Totals {
            acc: &mut acc,
            tq: &mut tq,
        };
        let mut worst = Worst {
            ratio: 0.01,
            pair: None,
        };
        if wide {
            find::<T>(&s.pairs, r, k, &mut xi, &mut t);
            sums::<T, _>(
                law,
                &s.pairs,
                r,
                k,
                &mut xi,
                t.entries(),
                &mut out,
                &mut worst,
            );
        } else {
            t.pair.resize(s.pairs.len() + 4, 0);
            t.len = portable::find::<T>(&s.pairs, r, 0, 0, k, &mut xi, &mut t);
            let t = t.entries();
            portable::sums::<T, _>(law, &s.pairs, r, 0, k, &mut xi, t, &mut out, &mut worst);
        }
        let worst = (worst.ratio, worst.pair);
        Result {
            acc,
            tq,
            xi,
            contacts: t.len,
            worst,
        }
    }

    fn compare<T: Tangential>(mu: Real, n: usize, seed: u64) -> usize {
        let law = LawCoefficients::new(&Material::from_kn_eta(498.0, 2.88, mu), 0.002);
        let s = scene(n, seed);
        let k = Kinematics {
            pos: &s.pos,
            vel: &s.vel,
            rad: &s.rad,
            omega: &s.omega,
        };
        let want = one_pass::<T>(&law, &s, &k);
        for wide in [true, false] {
            let got = sweep::<T>(&law, &s, &k, wide);
            assert_eq!(got.contacts, want.contacts, "contacts, wide: {wide}");
            assert_eq!(bits2(&got.acc), bits2(&want.acc), "forces, wide: {wide}");
            assert_eq!(bits(&got.tq), bits(&want.tq), "torques, wide: {wide}");
            assert_eq!(bits(&got.xi), bits(&want.xi), "histories, wide: {wide}");
            assert_eq!(got.worst.1, want.worst.1, "worst pair, wide: {wide}");
            assert_eq!(got.worst.0.to_bits(), want.worst.0.to_bits());
        }
        want.contacts
    }

    /// The three passes (vector form where built, and portable alone) give
    /// the one-pass loop's forces, torques, histories, contact count and
    /// worst overlap, bit for bit, for lists of any length (tails of one to
    /// three), with a NaN grain, and with contacts that slide and that stick.
    #[test]
    fn three_passes_match_one() {
        let mut touching = 0;
        for (n, seed) in [(2, 1), (7, 2), (40, 3), (41, 4), (160, 5)] {
            touching += compare::<NoFriction>(0.0, n, seed);
            touching += compare::<Coulomb>(0.3, n, seed);
            touching += compare::<Coulomb>(0.01, n, seed + 10);
            touching += compare::<Coulomb>(5.0, n, seed + 20);
        }
        assert!(touching > 500, "{touching} touching pairs");
    }
}
