use super::*;
use crate::dem::rng::Rng;

/// What the floating-point lanes must report, by the per-grain
/// definitions: `bad` when some `dx² + v²` is not finite; `outside` at
/// least whenever some position is outside the box, and never when every
/// position is finite and inside.
#[test]
fn lanes_report_what_the_per_grain_tests_find() {
    let keep = ExitBox {
        x_min: -10.0,
        x_max: 10.0,
        y_abs_max: 5.0,
    };
    let mut rng = Rng::new(7);
    let mut u = || (rng.next_u64() >> 11) as Real / (1u64 << 53) as Real;
    let specials = [Real::NAN, Real::INFINITY, Real::NEG_INFINITY, 1e200];
    let (mut saw_bad, mut saw_outside, mut saw_clean) = (false, false, false);
    for case in 0..2000 {
        let n = 1 + case % 11;
        let mut pts: Vec<(V2, Real, Real)> = (0..n)
            .map(|_| {
                let p = V2::new(19.8 * u() - 9.9, 9.8 * u() - 4.9);
                (p, 1e-4 * u(), u())
            })
            .collect();
        // Now and then, one grain outside, or one value not finite.
        let k = case % n;
        match case % 7 {
            0 => pts[k].0.x = 10.0 + 1e-12,
            1 => pts[k].0.y = -5.0 - 1e-12,
            2 => pts[k].0.x = specials[case % 4],
            3 => pts[k].1 = specials[case % 4],
            4 => pts[k].2 = specials[case % 4],
            _ => {}
        }
        let mut lanes = [Lane::EMPTY; 4];
        for (q, &(p, dx2, v2)) in pts.iter().enumerate() {
            lanes[q % 4].add(dx2, v2);
            lanes[q % 4].place(p);
        }
        let [mut m, b, c, d] = lanes;
        m.merge(b);
        m.merge(c);
        m.merge(d);
        let got = m.moved(&keep);
        let bad = pts.iter().any(|&(_, dx2, v2)| !(dx2 + v2).is_finite());
        let out = pts.iter().any(|&(p, _, _)| !keep.contains(p));
        let clean = pts
            .iter()
            .all(|&(p, _, _)| keep.contains(p) && p.x.is_finite() && p.y.is_finite());
        let max = pts
            .iter()
            .map(|&(_, dx2, _)| dx2)
            .filter(|x| !x.is_nan())
            .fold(0.0, Real::max);
        assert_eq!(got.bad, bad, "case {case}: {pts:?}");
        assert!(!out || got.outside, "case {case}: an exit missed: {pts:?}");
        assert!(!clean || !got.outside, "case {case}: a false exit: {pts:?}");
        assert_eq!(got.max_dx2.to_bits(), max.to_bits(), "case {case}");
        saw_bad |= bad;
        saw_outside |= out;
        saw_clean |= clean && !bad;
    }
    assert!(saw_bad && saw_outside && saw_clean);
}
