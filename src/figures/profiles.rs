//! Profiles across the jet (Figs. 2, 3, 11): Tg and φ/φ_max, the stresses,
//! the velocities, against y.

use super::panel::{
    color, layer_shape, need, phi0_label, phi0s, series_figure, shape_for, styled, xy_err,
    Collector, PanelB, GRID22, PAIR, TRIPLE,
};
use super::plot::{Corner, Series, Shape, Style};
use super::tables::{Inputs, Mesh, Quantity as Q};

fn need_meshes(inp: &Inputs, c: &mut Collector, stem: &str) -> bool {
    need(inp, c, stem, &["meshes.csv"])
}

/// A profile series (quantity q against y) for the meshes.
fn profile(meshes: &[&Mesh], q: Q, style: Style) -> Series {
    styled(xy_err(meshes, |m| m.y, |m| m.mean(q), |m| m.std(q)), style)
}

pub(super) fn fig02_profiles(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig02_profiles_tg_phi") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let mut panels = Vec::new();
        for layer in ["a", "b"] {
            let at: Vec<&Mesh> = meshes
                .iter()
                .copied()
                .filter(|m| m.layer == layer)
                .collect();
            for (q, qn, yl) in [
                (Q::Tg, "tg", "Tg (u0²)"),
                (Q::PhiOverPhimax, "phi_over_phimax", "φ/φ_max"),
            ] {
                let title = format!("({layer}) {}", yl.split(' ').next().unwrap_or(yl));
                let mut p = PanelB::new(&format!("{layer}_{qn}"), &title, "y (d)", yl);
                for (i, phi0) in phi0s(&meshes).into_iter().enumerate() {
                    let sel: Vec<&Mesh> = at.iter().copied().filter(|m| m.phi0 == phi0).collect();
                    if sel.is_empty() {
                        continue;
                    }
                    let st = Style::MarkersAndLine {
                        color: color(i),
                        shape: shape_for(i),
                    };
                    p.push(phi0_label(phi0), panels.is_empty(), profile(&sel, q, st));
                }
                if panels.is_empty() {
                    p.panel.legend = Some(Corner::UpperRight);
                }
                panels.push(p);
            }
        }
        c.outs.push(series_figure(
            format!("fig02_profiles_tg_phi_{}", g.stem()),
            format!("{}: profiles of Tg and φ/φ_max", g.label()),
            GRID22,
            (2, 2),
            panels,
        ));
    }
}

fn largest_phi0(meshes: &[&Mesh]) -> Option<f64> {
    phi0s(meshes).last().copied()
}

pub(super) fn fig03_stress(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig03_stress_profiles") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let Some(phi0) = largest_phi0(&meshes) else {
            continue;
        };
        let mut panels = Vec::new();
        for layer in ["a", "b"] {
            let sel: Vec<&Mesh> = meshes
                .iter()
                .copied()
                .filter(|m| m.layer == layer && m.phi0 == phi0)
                .collect();
            let mut p = PanelB::new(layer, &format!("({layer})"), "y (d)", "σ (m u0²/d²)");
            for (i, (q, name)) in [(Q::Sxx, "σxx"), (Q::Syy, "σyy"), (Q::Sxy, "σxy")]
                .into_iter()
                .enumerate()
            {
                let st = Style::MarkersAndLine {
                    color: color(i),
                    shape: [Shape::Circle, Shape::Square, Shape::Triangle][i],
                };
                p.push(name, true, profile(&sel, q, st));
            }
            p.panel.legend = Some(Corner::LowerRight);
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig03_stress_profiles_{}", g.stem()),
            format!("{}: stresses at {}", g.label(), phi0_label(phi0)),
            PAIR,
            (1, 2),
            panels,
        ));
    }
}

pub(super) fn fig11_velocity(inp: &Inputs, c: &mut Collector) {
    if !need_meshes(inp, c, "fig11_velocity_profiles") {
        return;
    }
    for (g, meshes) in inp.groups() {
        let Some(phi0) = largest_phi0(&meshes) else {
            continue;
        };
        let mut panels = Vec::new();
        for (k, (q, qn, yl)) in [
            (Q::Sqrt2Tg, "sqrt_2tg", "√(2Tg/m) (u0)"),
            (Q::Vx, "vx", "⟨vx⟩ (u0)"),
            (Q::AbsVy, "abs_vy", "|⟨vy⟩| (u0)"),
        ]
        .into_iter()
        .enumerate()
        {
            let title = yl.rsplit_once(' ').map(|(a, _)| a).unwrap_or(yl);
            let mut p = PanelB::new(qn, title, "y (d)", yl);
            for (i, layer) in ["a", "b"].into_iter().enumerate() {
                let sel: Vec<&Mesh> = meshes
                    .iter()
                    .copied()
                    .filter(|m| m.layer == layer && m.phi0 == phi0)
                    .collect();
                let st = Style::MarkersAndLine {
                    color: color(i),
                    shape: layer_shape(layer),
                };
                p.push(format!("layer ({layer})"), k == 0, profile(&sel, q, st));
            }
            if k == 0 {
                p.panel.legend = Some(Corner::UpperRight);
            }
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig11_velocity_profiles_{}", g.stem()),
            format!("{}: velocity profiles at {}", g.label(), phi0_label(phi0)),
            TRIPLE,
            (1, 3),
            panels,
        ));
    }
}
