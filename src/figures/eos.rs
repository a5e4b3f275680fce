//! Equations of state (Figs. 4, 5, 8): φ against I_T and I_s with their
//! fits, the shear rate over √Tg that the two fits imply, and φ(I_s) for
//! each μp.

use std::collections::BTreeSet;

use super::panel::{
    add_fit_points, color, failed_fit_note, fit_label, layer_shape, layers_text, line, need,
    pick_curve, series_figure, shape_for, shapes_note, styled, xy_err, Collector, PanelB, BLACK,
    PAIR, SINGLE, TRIPLE,
};
use super::plot::{Corner, Series, Style};
use super::tables::{find_fit, sanitize, Group, Inputs, Mesh, Quantity as Q, F};

pub(super) fn fig04_eos(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig04_eos",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut panels = Vec::new();
        for (xq, xl, sym, fit_name, gap, phi_name, alpha_name) in [
            (
                Q::It,
                "I_T = √(Tg/(P d²))",
                "I_T",
                "eos_t",
                "eos_t_gap",
                "phi_T",
                "alpha_T",
            ),
            (
                Q::Is,
                "I_s = |Dxy|√(m/P)",
                "I_s",
                "eos_s",
                "eos_s_gap",
                "phi_s",
                "alpha_s",
            ),
        ] {
            let mut p = PanelB::new(fit_name, &format!("φ against {sym}  ({note})"), xl, "φ");
            add_fit_points(
                &mut p,
                &meshes,
                |m| m.mean(xq),
                |m| m.mean(Q::Phi),
                |m| m.std(Q::Phi),
                true,
            );
            let fit = find_fit(fits, &g, "ab", fit_name);
            let (phis, alphas) = (format!("φ_{}", &sym[2..]), format!("α_{}", &sym[2..]));
            if let Some((layers, pts)) = pick_curve(curves, &g, fit_name) {
                let fit = find_fit(fits, &g, layers, fit_name);
                let label = fit_label(
                    "fit",
                    fit,
                    layers,
                    &[(phi_name, "phi", &phis), (alpha_name, "alpha", &alphas)],
                );
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, false), pts.to_vec()),
                );
            }
            failed_fit_note(&mut p, fit, "fit (a+b)");
            p.panel.legend = Some(Corner::UpperRight);
            // log–log inset of the gap to the jamming packing fraction
            let mut ins = PanelB::new(&format!("{fit_name}_gap"), "", sym, &format!("{phis} − φ"));
            ins.panel.x_log = true;
            ins.panel.y_log = true;
            ins.fit_to_data = false;
            if let Some(phic) = fit
                .filter(|f| f.ok())
                .and_then(|f| f.param(phi_name, "phi"))
                .map(|p| p.value)
                .filter(|v| v.is_finite())
            {
                add_fit_points(
                    &mut ins,
                    &meshes,
                    |m| m.mean(xq),
                    move |m| (phic - m.mean(Q::Phi)).abs(),
                    |_| f64::NAN,
                    false,
                );
            }
            if let Some((layers, pts)) = pick_curve(curves, &g, gap) {
                ins.push_curve(
                    format!("{gap} ({})", layers_text(layers)),
                    false,
                    Series::new("", line(BLACK, false), pts.to_vec()),
                );
            }
            p.inset = Some(Box::new(ins));
            p.panel.inset_corner = Corner::LowerLeft;
            panels.push(p);
        }
        c.outs.push(series_figure(
            format!("fig04_eos_{}", g.stem()),
            format!("{}: equations of state", g.label()),
            PAIR,
            (1, 2),
            panels,
        ));
    }
}

pub(super) fn fig05_dxy_tg(inp: &Inputs, c: &mut Collector) {
    if !need(inp, c, "fig05_dxy_tg", &["meshes.csv", "curves.csv"]) {
        return;
    }
    let curves = inp.curves.as_ref().unwrap();
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "dxy_tg",
            &format!("in-fit meshes: {note}"),
            "φ",
            "√(m d² Dxy²/Tg)",
        );
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean(Q::Phi),
            |m| m.mean(Q::DxyOverSqrtTg),
            |m| m.std(Q::DxyOverSqrtTg),
            true,
        );
        for (curve, label, dashed) in [
            ("derived_dxy_tg", "from the fits", false),
            ("kinetic_dxy_tg", "kinetic theory √(f_Tg/f_σ)", true),
        ] {
            if let Some((layers, pts)) = pick_curve(curves, &g, curve) {
                let label = if curve == "derived_dxy_tg" {
                    format!("{label} ({})", layers_text(layers))
                } else {
                    label.to_string()
                };
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, dashed), pts.to_vec()),
                );
            }
        }
        p.panel.legend = Some(Corner::UpperLeft);
        c.outs.push(series_figure(
            format!("fig05_dxy_tg_{}", g.stem()),
            format!("{}: shear rate over √Tg", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

pub(super) fn fig08_eos_per_mu(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig08_eos_per_mu",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    let groups = inp.groups();
    let dispersities: BTreeSet<&str> = groups.keys().map(|g| g.dispersity.as_str()).collect();
    for disp in dispersities {
        let stem = format!("fig08_eos_per_mu_{}", sanitize(disp));
        let gs: Vec<(&Group, &Vec<&Mesh>)> = groups
            .iter()
            .filter(|(g, _)| g.dispersity == disp)
            .collect();
        let mus: BTreeSet<F> = gs.iter().map(|(g, _)| g.mu_p).collect();
        if mus.len() < 2 {
            c.skip(
                stem,
                format!("needs several μp (found {} for {disp})", mus.len()),
            );
            continue;
        }
        let mut left = PanelB::new(
            "eos_s",
            "φ against I_s (solid: (a), dashed: (b))",
            "I_s = |Dxy|√(m/P)",
            "φ",
        );
        for (i, (g, meshes)) in gs.iter().enumerate() {
            for (j, layer) in ["a", "b"].into_iter().enumerate() {
                let sel: Vec<&Mesh> = meshes
                    .iter()
                    .copied()
                    .filter(|m| m.in_fit && m.layer == layer)
                    .collect();
                let s = styled(
                    xy_err(
                        &sel,
                        |m| m.mean(Q::Is),
                        |m| m.mean(Q::Phi),
                        |m| m.std(Q::Phi),
                    ),
                    Style::Markers {
                        color: color(i),
                        shape: layer_shape(layer),
                    },
                );
                let name = format!("μp = {}, {}, ({layer})", g.mu_p.0, g.material);
                if j == 0 {
                    left.push(format!("μp = {}, {}", g.mu_p.0, g.material), true, s);
                    if let Some((n, _)) = left.series.last_mut() {
                        *n = name;
                    }
                } else {
                    left.push(name, false, s);
                }
                let key = ((*g).clone(), "eos_s".to_string(), layer.to_string());
                if let Some(pts) = curves.get(&key) {
                    left.push_curve(
                        format!("eos_s fit ({layer}), μp = {}, {}", g.mu_p.0, g.material),
                        false,
                        Series::new("", line(color(i), j == 1), pts.clone()),
                    );
                }
            }
        }
        left.panel.legend = Some(Corner::UpperRight);
        let materials: BTreeSet<&str> = gs.iter().map(|(g, _)| g.material.as_str()).collect();
        let mut mids = Vec::new();
        for (pname, prefix, sym) in [("phi_s", "phi", "φ_s"), ("alpha_s", "alpha", "α_s")] {
            let mut p = PanelB::new(pname, &format!("{sym} (fit a+b)"), "μp", sym);
            for (i, mat) in materials.iter().enumerate() {
                let mut pts = Vec::new();
                let mut errs = Vec::new();
                for (g, _) in gs.iter().filter(|(g, _)| g.material == *mat) {
                    let par = find_fit(fits, g, "ab", "eos_s")
                        .filter(|f| f.ok())
                        .and_then(|f| f.param(pname, prefix));
                    if let Some(par) = par {
                        pts.push((g.mu_p.0, par.value));
                        errs.push(par.error);
                    }
                }
                let st = Style::MarkersAndLine {
                    color: if materials.len() == 1 {
                        BLACK
                    } else {
                        color(i)
                    },
                    shape: shape_for(i),
                };
                p.push(
                    mat.to_string(),
                    materials.len() > 1,
                    Series::new("", st, pts).with_y_err(errs),
                );
            }
            if materials.len() > 1 {
                p.panel.legend = Some(Corner::UpperRight);
            }
            mids.push(p);
        }
        let mut panels = vec![left];
        panels.extend(mids);
        c.outs.push(series_figure(
            stem,
            format!("{disp}: equation of state φ(I_s) for each μp"),
            TRIPLE,
            (1, 3),
            panels,
        ));
    }
}
