//! Fig. 10: Tg(t) near the centre of the jet, with the reduce stage's
//! bursts when it counted them.

use std::collections::{BTreeMap, BTreeSet};

use super::panel::{
    color, line, need, series_figure, sig3, Collector, PanelB, Span, BLACK, SINGLE,
};
use super::plot::{Corner, Series, Shape, Style};
use super::tables::{Bursts, Group, Inputs, RunKey, TgSeries, F, PHI0};

pub(super) fn fig10_tg_series(inp: &Inputs, c: &mut Collector) {
    let stem = "fig10_tg_series";
    if !need(inp, c, stem, &["tg_center.csv"]) {
        return;
    }
    let tg = inp.tg.as_ref().unwrap();
    // (group, tc) → the largest φ̃0, then the first seed
    let mut pick: BTreeMap<(Group, F), (F, F)> = BTreeMap::new();
    for (g, tc, phi0, seed) in tg.keys() {
        let e = pick.entry((g.clone(), *tc)).or_insert((*phi0, *seed));
        if *phi0 > e.0 || (*phi0 == e.0 && *seed < e.1) {
            *e = (*phi0, *seed);
        }
    }
    let disps: BTreeSet<&str> = pick.keys().map(|(g, _)| g.dispersity.as_str()).collect();
    let mats: BTreeSet<(&str, F)> = pick
        .keys()
        .map(|(g, tc)| (g.material.as_str(), *tc))
        .collect();
    let label_of = |g: &Group, tc: F, phi0: F, seed: F| {
        let mut label = String::new();
        if disps.len() > 1 {
            label.push_str(&format!("{}, ", g.dispersity));
        }
        label.push_str(&format!("μp = {}, tc = {}", g.mu_p.0, sig3(tc.0)));
        let same_tc_other_mat = mats.iter().any(|(m, t)| *t == tc && *m != g.material);
        if same_tc_other_mat {
            label.push_str(&format!(", {}", g.material));
        }
        label.push_str(&format!(" ({PHI0} = {}, seed {})", phi0.0, seed.0));
        label
    };
    if let Some(bursts) = &inp.bursts {
        fig10_with_bursts(tg, bursts, &pick, &label_of, c);
        return;
    }
    let mut p = PanelB::new("tg", "", "t (d/u0)", "Tg (u0²)");
    p.panel.y_log = true;
    for (i, ((g, tc), (phi0, seed))) in pick.iter().enumerate() {
        let key = (g.clone(), *tc, *phi0, *seed);
        let pts = tg[&key].clone();
        let label = label_of(g, *tc, *phi0, *seed);
        p.push(label, true, Series::new("", line(color(i), false), pts));
    }
    p.panel.legend = Some(Corner::UpperRight);
    c.outs.push(series_figure(
        stem.into(),
        format!("Tg(t) near the centre, layer (a), largest {PHI0}, first seed"),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}

/// Figure 10 with the reduce stage's burst counts: one panel per run, on
/// common axes, the detected bursts marked and counted in the legend.
fn fig10_with_bursts(
    tg: &TgSeries,
    bursts: &Bursts,
    pick: &BTreeMap<(Group, F), (F, F)>,
    label_of: &dyn Fn(&Group, F, F, F) -> String,
    c: &mut Collector,
) {
    let mut keys: Vec<RunKey> = pick
        .iter()
        .map(|((g, tc), (phi0, seed))| (g.clone(), *tc, *phi0, *seed))
        .collect();
    // Soft to hard within each dispersity and μp, the order a reader
    // compares them in (not the materials' names).
    keys.sort_by(|a, b| {
        let rank = |k: &RunKey| {
            (
                k.0.dispersity.clone(),
                k.0.mu_p,
                std::cmp::Reverse(k.1),
                k.0.material.clone(),
            )
        };
        rank(a).cmp(&rank(b))
    });
    // Common ranges: all of t, whole decades of the positive Tg.
    let (mut xs, mut ys) = (Span::empty(), Span::empty());
    for k in &keys {
        for &(t, v) in &tg[k] {
            if t.is_finite() && v.is_finite() && v > 0.0 {
                xs.add(t);
                ys.add(v.log10());
            }
        }
    }
    let cols = if keys.len() > 2 { 2 } else { 1 };
    let rows = keys.len().div_ceil(cols);
    let mut panels = Vec::new();
    for (i, k) in keys.iter().enumerate() {
        let (g, tc, phi0, seed) = k;
        let count = bursts.counts.get(k);
        let title = match count {
            Some(n) => format!(
                "{}: {n} burst{}",
                label_of(g, *tc, *phi0, *seed),
                if *n == 1 { "" } else { "s" }
            ),
            None => format!("{}: no burst count", label_of(g, *tc, *phi0, *seed)),
        };
        let mut p = PanelB::new(&format!("run{}", i + 1), &title, "t (d/u0)", "Tg (u0²)");
        p.panel.y_log = true;
        if xs.ok() && ys.ok() {
            let yd = ys.decades();
            p.panel.x_range = Some((xs.0.min(0.0), xs.1));
            p.panel.y_range = Some((10f64.powf(yd.0), 10f64.powf(yd.1)));
        }
        p.push(
            "Tg",
            true,
            Series::new("", line(color(i), false), tg[k].clone()),
        );
        p.push(
            format!("{} σ threshold", crate::reduce::bursts::BURST_SIGMAS),
            true,
            Series::new(
                "",
                line(BLACK, true),
                crate::reduce::bursts::burst_threshold(&tg[k]),
            ),
        );
        if let Some(n) = count {
            let peaks = bursts.peaks.get(k).cloned().unwrap_or_default();
            p.push(
                format!("bursts: {n}"),
                true,
                Series::new(
                    "",
                    Style::Markers {
                        color: BLACK,
                        shape: Shape::Triangle,
                    },
                    peaks,
                ),
            );
        }
        p.panel.legend = Some(Corner::UpperRight);
        panels.push(p);
    }
    let size = (1400, 350 * rows as u32);
    c.outs.push(series_figure(
        "fig10_tg_series".into(),
        format!(
            "Tg(t) near the centre, layer (a), largest {PHI0}, first seed; bursts: ln Tg above its running median (±{} d/u0) by {} σ (MAD), from t = {}",
            0.5 * crate::reduce::bursts::BURST_WINDOW,
            crate::reduce::bursts::BURST_SIGMAS,
            crate::reduce::bursts::BURST_SKIP
        ),
        size,
        (rows, cols),
        panels,
    ));
}
