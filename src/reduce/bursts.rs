//! Bursts of the `Tg(t)` series of the (a)-layer bin `−Δy < y ≤ 0`.
//!
//! Soft frictional grains near the target show burst-like flows: slip events
//! make `Tg` at the centre of layer (a) jump far above its usual level for a
//! few `d/u0`. A burst is counted here as follows.
//!
//! 1. Only samples at `t ≥` [`BURST_SKIP`] after the impact count (the impact
//!    itself heats the bin by orders of magnitude for the first `d/u0`), and
//!    only finite `Tg` (a bin holding no grain has none).
//! 2. The baseline at sample `t` is the median of the counted `Tg` samples
//!    with `|t' − t| ≤` [`BURST_WINDOW`]`/2` (a running median, robust to the
//!    bursts themselves).
//! 3. A sample is *hot* when `Tg >` [`BURST_FACTOR`] `×` baseline.
//! 4. A burst is a run of hot samples; two runs less than [`BURST_MERGE`]
//!    apart are one burst. Its peak is its hottest sample.
//!
//! The count depends on the sampling interval (`measure.interval`), which is
//! written beside it.

use crate::math::Real;

/// Time after the impact before which samples are not counted (d/u0).
pub const BURST_SKIP: Real = 20.0;
/// Width of the running-median window (d/u0).
pub const BURST_WINDOW: Real = 20.0;
/// A sample is hot above this multiple of the running median.
pub const BURST_FACTOR: Real = 3.0;
/// Runs of hot samples closer than this are one burst (d/u0).
pub const BURST_MERGE: Real = 1.0;

/// One burst.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Burst {
    /// First hot sample (d/u0).
    pub t_start: Real,
    /// Last hot sample (d/u0).
    pub t_end: Real,
    /// Hottest sample (d/u0).
    pub t_peak: Real,
    /// `Tg` there.
    pub tg_peak: Real,
    /// The running median there.
    pub baseline: Real,
}

/// What the count saw of one series.
#[derive(Clone, Debug, PartialEq)]
pub struct BurstCount {
    /// Samples counted.
    pub samples: usize,
    /// First and last counted sample (NaN when none).
    pub span: (Real, Real),
    /// Median `Tg` of the counted samples (NaN when none).
    pub median: Real,
    /// The bursts, in time order.
    pub bursts: Vec<Burst>,
}

fn median(v: &mut [Real]) -> Real {
    if v.is_empty() {
        return Real::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Count the bursts of a `(t, Tg)` series (sorted by `t`), as the module
/// documentation defines them.
pub fn count_bursts(series: &[(Real, Real)]) -> BurstCount {
    let s: Vec<(Real, Real)> = series
        .iter()
        .copied()
        .filter(|&(t, tg)| t >= BURST_SKIP && tg.is_finite())
        .collect();
    let mut bursts: Vec<Burst> = Vec::new();
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut window = Vec::new();
    for &(t, tg) in &s {
        while s[lo].0 < t - 0.5 * BURST_WINDOW {
            lo += 1;
        }
        while hi < s.len() && s[hi].0 <= t + 0.5 * BURST_WINDOW {
            hi += 1;
        }
        window.clear();
        window.extend(s[lo..hi].iter().map(|p| p.1));
        let base = median(&mut window);
        // `tg` is finite; a NaN baseline cannot occur (the window holds `tg`).
        if tg <= BURST_FACTOR * base {
            continue;
        }
        match bursts.last_mut() {
            Some(b) if t - b.t_end < BURST_MERGE => {
                b.t_end = t;
                if tg > b.tg_peak {
                    b.t_peak = t;
                    b.tg_peak = tg;
                    b.baseline = base;
                }
            }
            _ => bursts.push(Burst {
                t_start: t,
                t_end: t,
                t_peak: t,
                tg_peak: tg,
                baseline: base,
            }),
        }
    }
    let mut all: Vec<Real> = s.iter().map(|p| p.1).collect();
    BurstCount {
        samples: s.len(),
        span: match (s.first(), s.last()) {
            (Some(a), Some(b)) => (a.0, b.0),
            _ => (Real::NAN, Real::NAN),
        },
        median: median(&mut all),
        bursts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flat, slightly noisy series with spikes at the given times.
    fn series(spikes: &[(Real, Real)]) -> Vec<(Real, Real)> {
        (0..600)
            .map(|k| {
                let t = 0.5 * k as Real;
                let noise = 1.0 + 0.3 * ((k * 7919 % 13) as Real / 13.0 - 0.5);
                let mut tg = 1e-3 * noise;
                for &(ts, f) in spikes {
                    if (t - ts).abs() < 0.75 {
                        tg *= f;
                    }
                }
                (t, tg)
            })
            .collect()
    }

    #[test]
    fn flat_noise_has_no_burst() {
        let c = count_bursts(&series(&[]));
        assert!(c.bursts.is_empty(), "{c:?}");
        assert_eq!(c.samples, 560);
        assert!((c.median - 1e-3).abs() < 2e-4);
    }

    #[test]
    fn spikes_are_counted_once_each_and_the_impact_is_not() {
        let c = count_bursts(&series(&[
            (5.0, 100.0),
            (60.0, 10.0),
            (61.0, 8.0),
            (200.0, 6.0),
        ]));
        // The spike before BURST_SKIP is the impact; the two at 60 and 61 are
        // less than BURST_MERGE apart and make one burst.
        let peaks: Vec<Real> = c.bursts.iter().map(|b| b.t_peak).collect();
        assert_eq!(c.bursts.len(), 2, "{c:?}");
        assert!((59.0..=61.5).contains(&peaks[0]) && (199.0..=201.0).contains(&peaks[1]));
        assert!(c.bursts[0].tg_peak > BURST_FACTOR * c.bursts[0].baseline);
    }

    #[test]
    fn a_spike_below_the_factor_is_not_a_burst() {
        let c = count_bursts(&series(&[(100.0, 0.6 * BURST_FACTOR)]));
        assert!(c.bursts.is_empty(), "{c:?}");
    }

    #[test]
    fn empty_and_non_finite_series() {
        let c = count_bursts(&[(30.0, Real::NAN), (31.0, Real::NAN)]);
        assert_eq!(c.samples, 0);
        assert!(c.bursts.is_empty() && c.median.is_nan());
    }
}
