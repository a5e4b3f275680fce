//! The candidate test of the pair listing: which grains `j` of a run of the
//! sorted arrays lie within `rᵢ + skin + rⱼ` of grain `i`. Two forms with
//! the same result: AVX2 vector code, four candidates at a time, where the
//! build has it (a host-CPU or x86-64-v3 build), and portable code
//! elsewhere. Both make the scalar test's own operations in its order
//! (`d = pᵢ − pⱼ`, `d.x² + d.y² < (rᵢ + skin + rⱼ)²`), so they list the same
//! pairs, in the same (ascending) order.

use crate::math::{Real, V2};
use std::ops::Range;

/// The grain whose candidates are tested.
#[derive(Clone, Copy, Debug)]
pub(super) struct Probe {
    /// Its index.
    pub i: usize,
    /// Its position.
    pub pos: V2,
    /// Its radius plus the skin.
    pub reach: Real,
}

/// Append `[i, j]` to `out` at `len` for every `j` in `js` within reach of
/// grain `i` (the probe); returns the new length.
/// Every slot from `len` to `len + js.len() + 3` may be written (with
/// anything beyond the returned length), so `out` must be that long.
#[inline(always)]
pub(super) fn near_pairs(
    probe: Probe,
    pos: &[V2],
    rad: &[Real],
    js: Range<usize>,
    out: &mut [[u32; 2]],
    len: usize,
) -> usize {
    assert!(js.end <= pos.len() && js.end <= rad.len() && len + js.len() + 3 <= out.len());
    #[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
    // SAFETY: the build enables AVX2; the candidates lie within the arrays
    // and the slots within `out` (both asserted).
    return unsafe { avx2::near_pairs(probe, pos, rad, js, out, len) };
    #[cfg(not(all(target_arch = "x86_64", target_feature = "avx2")))]
    return scalar(probe, pos, rad, js, out, len);
}

/// The one-candidate-at-a-time form: every candidate is written and kept by
/// advancing the length, so the loop has no unpredictable branch.
#[inline(always)]
#[cfg_attr(all(target_arch = "x86_64", target_feature = "avx2"), allow(dead_code))]
fn scalar(
    probe: Probe,
    pos: &[V2],
    rad: &[Real],
    js: Range<usize>,
    out: &mut [[u32; 2]],
    mut len: usize,
) -> usize {
    let Probe { i, pos: pi, reach } = probe;
    for j in js {
        let cut = reach + rad[j];
        out[len] = [i as u32, j as u32];
        len += ((pi - pos[j]).norm2() < cut * cut) as usize;
    }
    len
}

#[cfg(all(target_arch = "x86_64", target_feature = "avx2"))]
mod avx2 {
    use super::*;
    use std::arch::x86_64::*;

    /// For each 4-bit mask of kept candidates, in the lane order of the
    /// tests (`j, j+2, j+1, j+3`, see below): the 32-bit lanes of the four
    /// pairs `[i, j+g]` (two per pair) that bring the kept ones, ascending,
    /// to the front.
    const PICK: [[u32; 8]; 16] = {
        let mut t = [[0u32; 8]; 16];
        let lane_of = [0, 2, 1, 3];
        let mut m = 0;
        while m < 16 {
            let mut w = 0;
            let mut g = 0;
            while g < 4 {
                if m >> lane_of[g] & 1 == 1 {
                    t[m][w] = 2 * g as u32;
                    t[m][w + 1] = 2 * g as u32 + 1;
                    w += 2;
                }
                g += 1;
            }
            m += 1;
        }
        t
    };

    /// Load masks: the first `k` 64-bit lanes of four.
    const FIRST: [[i64; 4]; 5] = [
        [0, 0, 0, 0],
        [-1, 0, 0, 0],
        [-1, -1, 0, 0],
        [-1, -1, -1, 0],
        [-1, -1, -1, -1],
    ];

    /// The test lanes (order `j, j+2, j+1, j+3`) of a short group of `k`.
    const VALID: [usize; 4] = [0, 0b0001, 0b0101, 0b0111];

    /// # Safety
    /// AVX2 must be available, `js.end <= pos.len(), rad.len()`, and `out`
    /// must hold `len + js.len() + 3` slots.
    #[target_feature(enable = "avx2")]
    pub(super) unsafe fn near_pairs(
        probe: Probe,
        pos: &[V2],
        rad: &[Real],
        js: Range<usize>,
        out: &mut [[u32; 2]],
        mut len: usize,
    ) -> usize {
        let Probe { i, pos: pi, reach } = probe;
        let (pp, pr) = (pos.as_ptr().cast::<Real>(), rad.as_ptr());
        let po = out.as_mut_ptr().cast::<__m256i>();
        let p2 = _mm256_setr_pd(pi.x, pi.y, pi.x, pi.y);
        let rs = _mm256_set1_pd(reach);
        // Pairs `[i, j + g]` as 64-bit lanes, `g = 0..4`.
        let mut ids = _mm256_add_epi64(
            _mm256_set1_epi64x((i as u64 | (js.start as u64) << 32) as i64),
            _mm256_setr_epi64x(0, 1 << 32, 2 << 32, 3 << 32),
        );
        let step = _mm256_set1_epi64x(4 << 32);
        let mut j = js.start;
        while j < js.end {
            // The last group of a run may be short: its loads are masked
            // (no lane beyond the run is read) and so is its result.
            let rem = js.end - j;
            let (p01, p23, r, valid) = if rem >= 4 {
                let p01 = _mm256_loadu_pd(pp.add(2 * j));
                (
                    p01,
                    _mm256_loadu_pd(pp.add(2 * j + 4)),
                    _mm256_loadu_pd(pr.add(j)),
                    0b1111,
                )
            } else {
                let lanes = |k: usize| _mm256_loadu_si256(FIRST[k].as_ptr().cast());
                (
                    _mm256_maskload_pd(pp.add(2 * j), lanes((2 * rem).min(4))),
                    // (`wrapping_add`: past the slice when `rem <= 2`, and then not read.)
                    _mm256_maskload_pd(
                        pp.wrapping_add(2 * j + 4),
                        lanes((2 * rem).saturating_sub(4)),
                    ),
                    _mm256_maskload_pd(pr.add(j), lanes(rem)),
                    VALID[rem],
                )
            };
            // d = pᵢ − pⱼ for two grains per register, squared; the x and y
            // parts gathered (in lane order j, j+2, j+1, j+3) and added as
            // `x² + y²`, the scalar test's own sum.
            let (d01, d23) = (_mm256_sub_pd(p2, p01), _mm256_sub_pd(p2, p23));
            let (s01, s23) = (_mm256_mul_pd(d01, d01), _mm256_mul_pd(d23, d23));
            let n2 = _mm256_add_pd(_mm256_unpacklo_pd(s01, s23), _mm256_unpackhi_pd(s01, s23));
            // The radii in the same lane order.
            let cut = _mm256_add_pd(rs, _mm256_permute4x64_pd::<0b11_01_10_00>(r));
            let near = _mm256_cmp_pd::<_CMP_LT_OQ>(n2, _mm256_mul_pd(cut, cut));
            let m = _mm256_movemask_pd(near) as usize & valid;
            let pick = _mm256_loadu_si256(PICK[m].as_ptr().cast());
            _mm256_storeu_si256(
                po.cast::<u64>().add(len).cast(),
                _mm256_permutevar8x32_epi32(ids, pick),
            );
            len += m.count_ones() as usize;
            ids = _mm256_add_epi64(ids, step);
            j += 4;
        }
        len
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dem::rng::Rng;

    /// The vector form lists the scalar form's pairs, in its order, for
    /// every run length and start, with distances at and around the cut and
    /// NaN, infinite and huge values among the inputs.
    #[test]
    fn both_forms_list_the_same_pairs() {
        let mut rng = Rng::new(7);
        let mut uniform = || (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
        let n = 40;
        let specials = [Real::NAN, Real::INFINITY, -Real::INFINITY, 1e300, -0.0];
        for round in 0..200 {
            let pi = V2::new(uniform() * 2.0, uniform() * 2.0);
            let ri_s = 0.5 + 0.08;
            let mut pos: Vec<V2> = (0..n)
                .map(|_| V2::new(uniform() * 3.0 - 0.5, uniform() * 3.0 - 0.5))
                .collect();
            let mut rad: Vec<Real> = (0..n).map(|_| 0.5 + 0.2 * uniform()).collect();
            // A grain exactly at the cut, just inside and just outside.
            let cut = ri_s + rad[3];
            pos[3] = V2::new(pi.x + cut, pi.y);
            pos[4] = V2::new(pi.x + cut * (1.0 - 1e-16), pi.y);
            rad[5] = rad[4];
            pos[5] = V2::new(pi.x, pi.y - cut * (1.0 + 1e-16));
            if round % 4 == 0 {
                let k = (uniform() * n as Real) as usize;
                let v = specials[round / 4 % specials.len()];
                match round % 3 {
                    0 => pos[k].x = v,
                    1 => pos[k].y = v,
                    _ => rad[k] = v,
                }
            }
            for j0 in 0..8 {
                for j1 in j0..n {
                    let mut a = vec![[0u32; 2]; 2 + n + 3];
                    let mut b = a.clone();
                    let probe = Probe {
                        i: 1,
                        pos: pi,
                        reach: ri_s,
                    };
                    let la = near_pairs(probe, &pos, &rad, j0..j1, &mut a, 2);
                    let lb = scalar(probe, &pos, &rad, j0..j1, &mut b, 2);
                    assert_eq!(a[..la], b[..lb], "round {round}, run {j0}..{j1}");
                    let want: Vec<[u32; 2]> = (j0..j1)
                        .filter(|&j| {
                            let c = ri_s + rad[j];
                            (pi - pos[j]).norm2() < c * c
                        })
                        .map(|j| [1, j as u32])
                        .collect();
                    assert_eq!(a[2..la], want[..], "round {round}, run {j0}..{j1}");
                }
            }
        }
    }
}
