//! Fig. 12: the ejecta-angle histograms.

use std::collections::BTreeMap;

use super::panel::{color, need, phi0_label, series_figure, shape_for, Collector, PanelB, SINGLE};
use super::plot::{Corner, Series, Style};
use super::tables::{Group, Inputs, F, PHI0};

pub(super) fn fig12_ejecta(inp: &Inputs, c: &mut Collector) {
    let stem = "fig12_ejecta";
    if !need(inp, c, stem, &["ejecta.csv"]) {
        return;
    }
    let ej = inp.ejecta.as_ref().unwrap();
    // largest φ̃0 of each group
    let mut pick: BTreeMap<&Group, F> = BTreeMap::new();
    for (g, phi0) in ej.keys() {
        let e = pick.entry(g).or_insert(*phi0);
        if *phi0 > *e {
            *e = *phi0;
        }
    }
    let many = pick.len() > 1;
    let mut p = PanelB::new(
        "ejecta",
        "",
        "ejecta angle ψ = atan2(vx, |vy|) (°)",
        "fraction",
    );
    p.panel.x_range = Some((-90.0, 90.0));
    for (i, (g, phi0)) in pick.iter().enumerate() {
        let bins = &ej[&((*g).clone(), *phi0)];
        let pts: Vec<(f64, f64)> = bins.iter().map(|b| (0.5 * (b.0 + b.1), b.3)).collect();
        let st = if many {
            Style::MarkersAndLine {
                color: color(i),
                shape: shape_for(i),
            }
        } else {
            Style::Bars { color: color(i) }
        };
        p.push(
            format!("{}, {}", g.label(), phi0_label(phi0.0)),
            true,
            Series::new("", st, pts),
        );
    }
    p.panel.legend = Some(Corner::UpperLeft);
    c.outs.push(series_figure(
        stem.into(),
        format!("Ejecta angles at the largest {PHI0} (summed over seeds)"),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}
