//! The AB2 update in groups of four grains. The translations come in two
//! forms with the same bits: AVX vector instructions where the build has
//! them (a host-CPU or x86-64-v3 build), and portable code elsewhere. Both
//! apply the per-grain formulas of `System::ab2_update` component by
//! component, and track the same running extrema (`Lane`) in eight slots,
//! one per component of the four grains. The rotations keep four NaN sums,
//! one per grain of a group, so that no sum chains every grain to the last.

use super::lane::{larger, smaller, Lane};
use crate::math::{Real, V2};

/// Four grains' [`Lane`]s side by side, as eight slots in the layout of
/// four [`V2`]s (`x0 y0 x1 y1 …`). A grain's squared length is formed in
/// both of its slots (`x² + y²` and `y² + x²`, the same number), so that
/// every update is one operation on all eight slots.
#[derive(Clone, Copy, Debug)]
pub(super) struct Wide {
    max_dx2: [Real; 8],
    nan: [Real; 8],
    lo: [Real; 8],
    hi: [Real; 8],
    pos_nan: [Real; 8],
}

impl Wide {
    const EMPTY: Wide = Wide {
        max_dx2: [0.0; 8],
        nan: [0.0; 8],
        lo: [Real::INFINITY; 8],
        hi: [Real::NEG_INFINITY; 8],
        pos_nan: [0.0; 8],
    };

    /// The four grains' lanes folded into one.
    pub(super) fn fold(self) -> Lane {
        let mut l = Lane::EMPTY;
        for g in 0..4 {
            let (x, y) = (2 * g, 2 * g + 1);
            l.merge(Lane {
                max_dx2: self.max_dx2[x],
                nan: self.nan[x],
                lo: V2::new(self.lo[x], self.lo[y]),
                hi: V2::new(self.hi[x], self.hi[y]),
                pos_nan: self.pos_nan[x],
            });
        }
        l
    }
}

/// The AB2 translational update of the first `4 ⌊n/4⌋` grains of the flat
/// components (`x0 y0 x1 y1 …`) of positions, velocities, accelerations and
/// their previous values: returns the number of grains done and their
/// running extrema.
pub(super) fn ab2_fours(
    h: Real,
    pos: &mut [Real],
    vel: &mut [Real],
    acc: &[Real],
    prev_vel: &mut [Real],
    prev_acc: &mut [Real],
) -> (usize, Wide) {
    let n = pos.len() / 2;
    assert!(vel.len() == 2 * n && acc.len() == 2 * n);
    assert!(prev_vel.len() == 2 * n && prev_acc.len() == 2 * n);
    let fours = n / 4;
    #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
    // SAFETY: the build enables AVX, and every array holds `8 fours` reals.
    let wide = unsafe { avx::ab2(h, fours, pos, vel, acc, prev_vel, prev_acc) };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx")))]
    let wide = portable::ab2(h, fours, pos, vel, acc, prev_vel, prev_acc);
    (4 * fours, wide)
}

/// The AB2 update of the rotations of all grains (angles, angular
/// velocities and their previous values, accelerations): returns a sum that
/// is NaN exactly when some new angular velocity is not finite.
pub(super) fn ab2_spin(
    h: Real,
    angle: &mut [Real],
    omega: &mut [Real],
    alpha: &[Real],
    prev_omega: &mut [Real],
    prev_alpha: &mut [Real],
) -> Real {
    let n = omega.len();
    let (angle, alpha) = (&mut angle[..n], &alpha[..n]);
    let (pw, pal) = (&mut prev_omega[..n], &mut prev_alpha[..n]);
    // Four sums, one per grain of a group of four, so that no sum chains
    // every grain to the last.
    let mut nan = [0.0; 4];
    let mut one = |k: usize, nan: &mut Real| {
        let (w0, al) = (omega[k], alpha[k]);
        angle[k] += h * (3.0 * w0 - pw[k]);
        let w = w0 + h * (3.0 * al - pal[k]);
        omega[k] = w;
        pw[k] = w0;
        pal[k] = al;
        *nan += w * 0.0;
    };
    let fours = n / 4;
    for c in 0..fours {
        for (e, s) in nan.iter_mut().enumerate() {
            one(4 * c + e, s);
        }
    }
    for k in 4 * fours..n {
        one(k, &mut nan[0]);
    }
    nan.iter().sum()
}

/// The portable form, also the reference the AVX one is tested against.
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx"), allow(dead_code))]
mod portable {
    use super::*;

    pub(super) fn ab2(
        h: Real,
        fours: usize,
        pos: &mut [Real],
        vel: &mut [Real],
        acc: &[Real],
        prev_vel: &mut [Real],
        prev_acc: &mut [Real],
    ) -> Wide {
        let mut w = Wide::EMPTY;
        for c in 0..fours {
            let r = 8 * c..8 * c + 8;
            let (p, v, a) = (&mut pos[r.clone()], &mut vel[r.clone()], &acc[r.clone()]);
            let (q, qa) = (&mut prev_vel[r.clone()], &mut prev_acc[r]);
            let (mut dx, mut vn) = ([0.0; 8], [0.0; 8]);
            for e in 0..8 {
                dx[e] = h * (3.0 * v[e] - q[e]);
                vn[e] = v[e] + h * (3.0 * a[e] - qa[e]);
                p[e] += dx[e];
                q[e] = v[e];
                qa[e] = a[e];
                v[e] = vn[e];
            }
            let (dx2, v2) = (norms2(&dx), norms2(&vn));
            for e in 0..8 {
                w.max_dx2[e] = larger(w.max_dx2[e], dx2[e]);
                w.nan[e] += (dx2[e] + v2[e]) * 0.0;
                w.lo[e] = smaller(w.lo[e], p[e]);
                w.hi[e] = larger(w.hi[e], p[e]);
                w.pos_nan[e] += (p[e] + p[e ^ 1]) * 0.0;
            }
        }
        w
    }

    /// Each grain's squared length in both of its slots.
    fn norms2(a: &[Real; 8]) -> [Real; 8] {
        let mut s = [0.0; 8];
        for e in 0..8 {
            s[e] = a[e] * a[e] + a[e ^ 1] * a[e ^ 1];
        }
        s
    }
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
mod avx {
    use super::*;
    use std::arch::x86_64::*;

    /// Four reals, one grain pair's components.
    type F4 = __m256d;

    /// `s + swap(s)`: a grain's `x² + y²` in both its slots, for `s` the
    /// squared components (a swap within each 128-bit half).
    #[inline(always)]
    unsafe fn pair_sum(s: F4) -> F4 {
        _mm256_add_pd(s, _mm256_permute_pd::<0b0101>(s))
    }

    /// A [`Wide`] for two grains, in vector registers.
    #[derive(Clone, Copy)]
    struct Acc {
        max_dx2: F4,
        nan: F4,
        lo: F4,
        hi: F4,
        pos_nan: F4,
    }

    /// # Safety
    /// AVX must be available and every array must hold `8 fours` reals.
    #[target_feature(enable = "avx")]
    pub(super) unsafe fn ab2(
        h: Real,
        fours: usize,
        pos: &mut [Real],
        vel: &mut [Real],
        acc: &[Real],
        prev_vel: &mut [Real],
        prev_acc: &mut [Real],
    ) -> Wide {
        let (hh, three, zero) = (_mm256_set1_pd(h), _mm256_set1_pd(3.0), _mm256_setzero_pd());
        let empty = Acc {
            max_dx2: zero,
            nan: zero,
            lo: _mm256_set1_pd(Real::INFINITY),
            hi: _mm256_set1_pd(Real::NEG_INFINITY),
            pos_nan: zero,
        };
        let (pp, pv, pa) = (pos.as_mut_ptr(), vel.as_mut_ptr(), acc.as_ptr());
        let (pq, pqa) = (prev_vel.as_mut_ptr(), prev_acc.as_mut_ptr());
        // One grain pair (four reals at offset `o`) into the accumulators `m`.
        let pair = |o: usize, m: &mut Acc| {
            let v0 = _mm256_loadu_pd(pv.add(o));
            let a = _mm256_loadu_pd(pa.add(o));
            let q = _mm256_loadu_pd(pq.add(o));
            let qa = _mm256_loadu_pd(pqa.add(o));
            // dx = h (3 v − v_prev), v' = v + h (3 a − a_prev), as written.
            let dx = _mm256_mul_pd(hh, _mm256_sub_pd(_mm256_mul_pd(three, v0), q));
            let v = _mm256_add_pd(
                v0,
                _mm256_mul_pd(hh, _mm256_sub_pd(_mm256_mul_pd(three, a), qa)),
            );
            let p = _mm256_add_pd(_mm256_loadu_pd(pp.add(o)), dx);
            _mm256_storeu_pd(pp.add(o), p);
            _mm256_storeu_pd(pv.add(o), v);
            _mm256_storeu_pd(pq.add(o), v0);
            _mm256_storeu_pd(pqa.add(o), a);
            let dx2 = pair_sum(_mm256_mul_pd(dx, dx));
            let v2 = pair_sum(_mm256_mul_pd(v, v));
            // `larger(m, x)` is MAXPD(x, m) and `smaller(m, x)` is MINPD(x, m):
            // both give the second operand when the first is NaN, or not beyond.
            m.max_dx2 = _mm256_max_pd(dx2, m.max_dx2);
            m.nan = _mm256_add_pd(m.nan, _mm256_mul_pd(_mm256_add_pd(dx2, v2), zero));
            m.lo = _mm256_min_pd(p, m.lo);
            m.hi = _mm256_max_pd(p, m.hi);
            m.pos_nan = _mm256_add_pd(m.pos_nan, _mm256_mul_pd(pair_sum(p), zero));
        };
        let (mut m0, mut m1) = (empty, empty);
        for c in 0..fours {
            pair(8 * c, &mut m0);
            pair(8 * c + 4, &mut m1);
        }
        let acc2 = [m0, m1];
        let mut w = Wide::EMPTY;
        let out = |s: &mut [Real; 8], r: [F4; 2]| {
            _mm256_storeu_pd(s.as_mut_ptr(), r[0]);
            _mm256_storeu_pd(s.as_mut_ptr().add(4), r[1]);
        };
        out(&mut w.max_dx2, acc2.map(|m| m.max_dx2));
        out(&mut w.nan, acc2.map(|m| m.nan));
        out(&mut w.lo, acc2.map(|m| m.lo));
        out(&mut w.hi, acc2.map(|m| m.hi));
        out(&mut w.pos_nan, acc2.map(|m| m.pos_nan));
        w
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    /// Lanes compared field by field: the same bits, but any NaN for the
    /// two NaN flags (only their being NaN is read).
    fn same(a: &Lane, b: &Lane) -> bool {
        let bits = |x: Real, y: Real| x.to_bits() == y.to_bits();
        bits(a.max_dx2, b.max_dx2)
            && a.nan.is_nan() == b.nan.is_nan()
            && bits(a.lo.x, b.lo.x)
            && bits(a.lo.y, b.lo.y)
            && bits(a.hi.x, b.hi.x)
            && bits(a.hi.y, b.hi.y)
            && a.pos_nan.is_nan() == b.pos_nan.is_nan()
    }

    /// Random components, some of them NaN, infinite, huge or signed zeros
    /// when `wild`.
    fn values(rng: &mut Rng, n: usize, wild: bool) -> Vec<Real> {
        let mut uniform = || (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        (0..n)
            .map(|_| {
                let u = uniform();
                if wild && u < 0.02 {
                    [Real::NAN, Real::INFINITY, Real::NEG_INFINITY, 1e300, -0.0]
                        [(u * 250.0) as usize]
                } else {
                    4.0 * uniform() - 2.0
                }
            })
            .collect()
    }

    /// Both forms of the grouped update give the bits of the per-grain
    /// formulas of `System::ab2_update`, state and extrema, on ordinary and
    /// on non-finite input.
    #[test]
    fn grouped_update_is_the_per_grain_update() {
        let mut rng = Rng::new(7);
        for (n, wild) in [(0, false), (4, false), (37, false), (64, true), (203, true)] {
            let h = 0.001;
            let init: Vec<Vec<Real>> = (0..5).map(|_| values(&mut rng, 2 * n, wild)).collect();
            // The per-grain formulas, on the V2 arrays.
            let v2 = |f: &[Real]| -> Vec<V2> { f.chunks(2).map(|c| V2::new(c[0], c[1])).collect() };
            let (mut pos, mut vel, acc) = (v2(&init[0]), v2(&init[1]), v2(&init[2]));
            let (mut pv, mut pa) = (v2(&init[3]), v2(&init[4]));
            let fours = n / 4;
            let mut expect = Lane::EMPTY;
            for k in 0..4 * fours {
                let (v0, a) = (vel[k], acc[k]);
                let dx = h * (3.0 * v0 - pv[k]);
                let p = pos[k] + dx;
                let v = v0 + h * (3.0 * a - pa[k]);
                (pos[k], vel[k], pv[k], pa[k]) = (p, v, v0, a);
                expect.add(dx.norm2(), v.norm2());
                expect.place(p);
            }
            let flat_of = |v: &[V2]| -> Vec<Real> { v.iter().flat_map(|p| [p.x, p.y]).collect() };
            let state = [flat_of(&pos), flat_of(&vel), flat_of(&pv), flat_of(&pa)];
            let mut forms: Vec<(&str, [Vec<Real>; 4], Lane)> = Vec::new();
            {
                let [mut p, mut v, a, mut q, mut qa] = init.clone().try_into().unwrap();
                let w = portable::ab2(h, fours, &mut p, &mut v, &a, &mut q, &mut qa);
                forms.push(("portable", [p, v, q, qa], w.fold()));
            }
            #[cfg(all(target_arch = "x86_64", target_feature = "avx"))]
            {
                let [mut p, mut v, a, mut q, mut qa] = init.clone().try_into().unwrap();
                // SAFETY: the build enables AVX; the arrays hold 2n >= 8 fours reals.
                let w = unsafe { avx::ab2(h, fours, &mut p, &mut v, &a, &mut q, &mut qa) };
                forms.push(("avx", [p, v, q, qa], w.fold()));
            }
            for (name, got, lane) in &forms {
                for (g, e) in got.iter().zip(&state) {
                    let same_bits = g
                        .iter()
                        .zip(e)
                        .all(|(x, y)| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan()));
                    assert!(same_bits, "{name}, {n} grains: state differs");
                }
                assert!(
                    same(lane, &expect),
                    "{name}, {n} grains: {lane:?} against {expect:?}"
                );
            }
        }
    }

    /// The rotation update gives the per-grain formulas' bits, and its sum
    /// is NaN exactly when a new angular velocity is not finite.
    #[test]
    fn grouped_spin_update_is_the_per_grain_update() {
        let mut rng = Rng::new(11);
        for (n, wild) in [(0, false), (13, false), (40, true), (41, false)] {
            let h = 0.001;
            let init: Vec<Vec<Real>> = (0..5).map(|_| values(&mut rng, n, wild)).collect();
            let [mut th, mut w, al, mut pw, mut pal] = init.clone().try_into().unwrap();
            let sum = ab2_spin(h, &mut th, &mut w, &al, &mut pw, &mut pal);
            let mut any_bad = false;
            for k in 0..n {
                let (w0, a) = (init[1][k], init[2][k]);
                let wn = w0 + h * (3.0 * a - init[4][k]);
                let thn = init[0][k] + h * (3.0 * w0 - init[3][k]);
                let eq =
                    |x: Real, y: Real| x.to_bits() == y.to_bits() || (x.is_nan() && y.is_nan());
                assert!(
                    eq(th[k], thn) && eq(w[k], wn) && eq(pw[k], w0) && eq(pal[k], a),
                    "grain {k} of {n}"
                );
                any_bad |= !wn.is_finite();
            }
            assert_eq!(sum.is_nan(), any_bad, "{n} grains");
        }
    }
}
