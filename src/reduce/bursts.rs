//! Bursts of the `Tg(t)` series of the (a)-layer bin `−Δy < y ≤ 0`.
//!
//! Soft frictional grains near the target are said to show burst-like flows:
//! slip events make `Tg` at the centre of layer (a) jump far above its usual
//! level for a few `d/u0`. A burst has to stand out of the series' own
//! fluctuations, which are large: the bin holds 30–40 grains, and `Tg` there
//! fluctuates by a factor of about 1.6 (one standard deviation of `ln Tg`,
//! 0.3–0.55 in the burst campaign's runs) around a level that itself drifts
//! by a factor of ten between runs and over a run. The fluctuations are
//! multiplicative (the residual of `ln Tg` is close to Gaussian), so the
//! count works on `ln Tg`, and a fixed ratio to the baseline would be a
//! different number of standard deviations in each run. A burst is counted
//! as follows.
//!
//! 1. Only samples at `t ≥` [`BURST_SKIP`] after the impact count (the impact
//!    itself heats the bin by orders of magnitude for the first `d/u0`), and
//!    only finite, positive `Tg` (a bin holding no grain has none, one holding
//!    one grain has `Tg = 0`).
//! 2. The baseline at sample `t` is the median of the counted `ln Tg` with
//!    `|t' − t| ≤` [`BURST_WINDOW`]`/2` (a running median: robust to the
//!    bursts themselves, and it follows the slow drift of the level).
//! 3. The residual is `r = ln Tg − baseline`; its noise scale `σ` is
//!    `1.4826 ×` the median absolute deviation of `r` over the run (the
//!    standard deviation for Gaussian noise, hardly moved by a few bursts).
//! 4. A sample is *hot* when `r >` [`BURST_SIGMAS`]` × σ`. For Gaussian noise
//!    that happens to one independent sample in 3·10⁴; the residual
//!    decorrelates within about 1 d/u0, so a run of 130 d/u0 has under 0.01
//!    false bursts on average. At the runs' `σ` the threshold is a factor
//!    of 3.3–9 above the baseline, so an order-of-magnitude jump counts.
//! 5. A burst is a run of hot samples; two runs less than [`BURST_MERGE`]
//!    apart are one burst. Its peak is its hottest sample.
//!
//! The same rule, with no per-run setting, applies to every run. The count
//! depends on the sampling interval (`measure.interval`), which is written
//! beside it.

use crate::math::Real;

/// Time after the impact before which samples are not counted (d/u0).
pub const BURST_SKIP: Real = 20.0;
/// Width of the running-median window (d/u0).
pub const BURST_WINDOW: Real = 20.0;
/// A sample is hot when `ln Tg` exceeds its running median by this many
/// noise scales `σ`.
pub const BURST_SIGMAS: Real = 4.0;
/// Runs of hot samples closer than this are one burst (d/u0).
pub const BURST_MERGE: Real = 1.0;
/// Median absolute deviation to standard deviation, for Gaussian noise.
const MAD_TO_SIGMA: Real = 1.4826;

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
    /// The running median of `Tg` there.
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
    /// Noise scale `σ` of the residual `ln Tg − baseline` (NaN when none).
    pub sigma: Real,
    /// Largest residual over the run, in units of `σ` (NaN when none).
    pub max_excess: Real,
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

/// The counted samples `(t, ln Tg)` and their running-median baselines.
fn residuals(series: &[(Real, Real)]) -> (Vec<(Real, Real)>, Vec<Real>) {
    let s: Vec<(Real, Real)> = series
        .iter()
        .copied()
        .filter(|&(t, tg)| t >= BURST_SKIP && tg.is_finite() && tg > 0.0)
        .map(|(t, tg)| (t, tg.ln()))
        .collect();
    let (mut lo, mut hi) = (0usize, 0usize);
    let mut window = Vec::new();
    let mut base = Vec::with_capacity(s.len());
    for &(t, _) in &s {
        while s[lo].0 < t - 0.5 * BURST_WINDOW {
            lo += 1;
        }
        while hi < s.len() && s[hi].0 <= t + 0.5 * BURST_WINDOW {
            hi += 1;
        }
        window.clear();
        window.extend(s[lo..hi].iter().map(|p| p.1));
        // The window holds the sample itself: never empty.
        base.push(median(&mut window));
    }
    (s, base)
}

/// Noise scale of residuals `r`: `1.4826 ×` their median absolute deviation.
fn noise_scale(r: &[Real]) -> Real {
    let mut v = r.to_vec();
    let m = median(&mut v);
    let mut dev: Vec<Real> = r.iter().map(|x| (x - m).abs()).collect();
    MAD_TO_SIGMA * median(&mut dev)
}

/// The hot threshold over time, `(t, baseline × exp(`[`BURST_SIGMAS`]` σ))`
/// at each counted sample (for drawing it beside the series).
pub fn burst_threshold(series: &[(Real, Real)]) -> Vec<(Real, Real)> {
    let (s, base) = residuals(series);
    let r: Vec<Real> = s.iter().zip(&base).map(|(p, b)| p.1 - b).collect();
    let sigma = noise_scale(&r);
    s.iter()
        .zip(&base)
        .map(|(p, b)| (p.0, (b + BURST_SIGMAS * sigma).exp()))
        .collect()
}

/// Count the bursts of a `(t, Tg)` series (sorted by `t`), as the module
/// documentation defines them.
pub fn count_bursts(series: &[(Real, Real)]) -> BurstCount {
    let (s, base) = residuals(series);
    let r: Vec<Real> = s.iter().zip(&base).map(|(p, b)| p.1 - b).collect();
    let sigma = noise_scale(&r);
    let mut bursts: Vec<Burst> = Vec::new();
    for ((&(t, ln_tg), &b), &rk) in s.iter().zip(&base).zip(&r) {
        if rk <= BURST_SIGMAS * sigma {
            continue;
        }
        let (tg, baseline) = (ln_tg.exp(), b.exp());
        match bursts.last_mut() {
            Some(x) if t - x.t_end < BURST_MERGE => {
                x.t_end = t;
                if tg > x.tg_peak {
                    x.t_peak = t;
                    x.tg_peak = tg;
                    x.baseline = baseline;
                }
            }
            _ => bursts.push(Burst {
                t_start: t,
                t_end: t,
                t_peak: t,
                tg_peak: tg,
                baseline,
            }),
        }
    }
    let mut all: Vec<Real> = s.iter().map(|p| p.1.exp()).collect();
    let max_r = r.iter().copied().fold(Real::NEG_INFINITY, Real::max);
    BurstCount {
        samples: s.len(),
        span: match (s.first(), s.last()) {
            (Some(a), Some(b)) => (a.0, b.0),
            _ => (Real::NAN, Real::NAN),
        },
        median: median(&mut all),
        sigma: if s.is_empty() { Real::NAN } else { sigma },
        max_excess: if s.is_empty() {
            Real::NAN
        } else {
            max_r / sigma
        },
        bursts,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Gaussian numbers from a fixed xorshift generator (Box–Muller).
    fn gauss(n: usize, mut state: u64) -> Vec<Real> {
        let mut u = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            ((state >> 11) as Real + 0.5) / (1u64 << 53) as Real
        };
        (0..n)
            .map(|_| (-2.0 * u().ln()).sqrt() * (std::f64::consts::TAU * u()).cos())
            .collect()
    }

    /// Tg every 0.5 d/u0 to t = 300: `level(t) × exp(s · noise)`, times the
    /// factor of each spike within 0.75 of its time.
    fn series(level: impl Fn(Real) -> Real, s: Real, spikes: &[(Real, Real)]) -> Vec<(Real, Real)> {
        gauss(600, 0x9e37_79b9_7f4a_7c15)
            .into_iter()
            .enumerate()
            .map(|(k, g)| {
                let t = 0.5 * k as Real;
                let mut tg = level(t) * (s * g).exp();
                for &(ts, f) in spikes {
                    if (t - ts).abs() < 0.75 {
                        tg *= f;
                    }
                }
                (t, tg)
            })
            .collect()
    }

    fn flat(_: Real) -> Real {
        1e-3
    }

    /// The former rule: samples above 3 × the running median of `Tg`.
    fn above_three_times_median(series: &[(Real, Real)]) -> usize {
        let (s, base) = residuals(series);
        s.iter()
            .zip(&base)
            .filter(|(p, b)| p.1 - *b > Real::ln(3.0))
            .count()
    }

    #[test]
    fn noise_alone_has_no_burst_whatever_its_amplitude() {
        for s in [0.1, 0.3, 0.55] {
            let c = count_bursts(&series(flat, s, &[]));
            assert!(c.bursts.is_empty(), "σ = {s}: {c:?}");
            assert_eq!(c.samples, 560);
            assert!((c.sigma / s - 1.0).abs() < 0.15, "σ = {s}: {}", c.sigma);
            assert!((c.median / 1e-3 - 1.0).abs() < 0.1, "{}", c.median);
            assert!(c.max_excess < BURST_SIGMAS, "{}", c.max_excess);
        }
        // A fixed factor of 3 above the running median is 2σ of this noise:
        // it would have counted noise as bursts.
        assert!(above_three_times_median(&series(flat, 0.55, &[])) > 5);
    }

    #[test]
    fn a_drifting_level_is_not_a_burst_and_units_do_not_matter() {
        // The level falls tenfold over the run, as Tg does where the flow
        // at the centre slows down.
        let decay = |t: Real| 1e-3 * (-t * Real::ln(10.0) / 300.0).exp();
        let c = count_bursts(&series(decay, 0.4, &[]));
        assert!(c.bursts.is_empty(), "{c:?}");
        let spiky = series(flat, 0.3, &[(60.0, 20.0), (200.0, 20.0)]);
        let scaled: Vec<(Real, Real)> = spiky.iter().map(|&(t, g)| (t, 1e4 * g)).collect();
        let (a, b) = (count_bursts(&spiky), count_bursts(&scaled));
        assert_eq!(a.bursts.len(), 2);
        assert_eq!(a.bursts.len(), b.bursts.len());
        assert!((a.sigma - b.sigma).abs() < 1e-12);
    }

    #[test]
    fn spikes_are_counted_once_each_and_the_impact_is_not() {
        let c = count_bursts(&series(
            flat,
            0.3,
            &[(5.0, 100.0), (60.0, 10.0), (61.0, 8.0), (200.0, 6.0)],
        ));
        // The spike before BURST_SKIP is the impact; the two at 60 and 61 are
        // less than BURST_MERGE apart and make one burst.
        let peaks: Vec<Real> = c.bursts.iter().map(|b| b.t_peak).collect();
        assert_eq!(c.bursts.len(), 2, "{c:?}");
        assert!((59.0..=61.5).contains(&peaks[0]) && (199.0..=201.0).contains(&peaks[1]));
        let b = &c.bursts[0];
        assert!((b.tg_peak / b.baseline).ln() > BURST_SIGMAS * c.sigma);
        assert!(c.max_excess > BURST_SIGMAS);
        // The threshold curve sits BURST_SIGMAS σ above the baseline.
        let thr = burst_threshold(&series(flat, 0.3, &[]));
        assert_eq!(thr.len(), 560);
        let ratio = thr[280].1 / 1e-3;
        assert!(ratio > 2.5 && ratio < 4.5, "{ratio}");
    }

    #[test]
    fn a_spike_within_the_noise_is_not_a_burst() {
        // Two noise scales up (a factor e^0.6 ≈ 1.8 at σ = 0.3): on top of
        // the noise there it stays below BURST_SIGMAS σ.
        let f = Real::exp(2.0 * 0.3);
        let c = count_bursts(&series(flat, 0.3, &[(100.0, f)]));
        assert!(c.bursts.is_empty(), "{c:?}");
    }

    #[test]
    fn empty_and_non_finite_series() {
        let c = count_bursts(&[(30.0, Real::NAN), (31.0, Real::NAN), (32.0, 0.0)]);
        assert_eq!(c.samples, 0);
        assert!(c.bursts.is_empty() && c.median.is_nan() && c.sigma.is_nan());
        assert!(burst_threshold(&[]).is_empty());
    }
}
