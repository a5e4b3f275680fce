//! Friction and shear stress (Figs. 6, 7, 9): μ*(I_s) with its fits, the
//! shear stress over m Dxy² against φ, and μ*(I_s) for each group.

use super::panel::{
    add_fit_points, color, failed_fit_note, fit_label, layers_text, line, need, pick_curve,
    series_figure, shape_for, shapes_note, styled, xy_err, Collector, PanelB, BLACK, SINGLE,
};
use super::plot::{Corner, Series, Style};
use super::tables::{find_fit, Inputs, Mesh, Quantity as Q};

pub(super) fn fig06_mu(inp: &Inputs, c: &mut Collector) {
    if !need(inp, c, "fig06_mu", &["meshes.csv", "curves.csv"]) {
        return;
    }
    let (curves, fits) = (
        inp.curves.as_ref().unwrap(),
        inp.fits.as_deref().unwrap_or(&[]),
    );
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "mu",
            &format!("in-fit meshes: {note}"),
            "I_s = |Dxy|√(m/P)",
            "μ* = −σxy sgn(Dxy)/P",
        );
        p.panel.x_log = true;
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean(Q::Is),
            |m| m.mean(Q::MuStar),
            |m| m.std(Q::MuStar),
            true,
        );
        for (curve, kind, dashed) in [
            ("mu_i", "μ(I) fit", false),
            ("mu_power", "power-law fit", true),
        ] {
            if let Some((layers, pts)) = pick_curve(curves, &g, curve) {
                let fit = find_fit(fits, &g, layers, curve);
                let label = fit_label(kind, fit, layers, &[]);
                p.push_curve(
                    label,
                    true,
                    Series::new("", line(BLACK, dashed), pts.to_vec()),
                );
            }
            failed_fit_note(&mut p, find_fit(fits, &g, "ab", curve), kind);
        }
        p.panel.legend = Some(Corner::UpperLeft);
        c.outs.push(series_figure(
            format!("fig06_mu_{}", g.stem()),
            format!("{}: effective friction", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

pub(super) fn fig07_shear(inp: &Inputs, c: &mut Collector) {
    if !need(
        inp,
        c,
        "fig07_shear",
        &["meshes.csv", "curves.csv", "fits.json"],
    ) {
        return;
    }
    let (curves, fits) = (inp.curves.as_ref().unwrap(), inp.fits.as_deref().unwrap());
    for (g, meshes) in inp.groups() {
        let note = shapes_note(&meshes);
        let mut p = PanelB::new(
            "shear",
            &format!("in-fit meshes: {note}"),
            "φ",
            "−σxy sgn(Dxy)/(m Dxy²)",
        );
        p.panel.y_log = true;
        add_fit_points(
            &mut p,
            &meshes,
            |m| m.mean(Q::Phi),
            |m| m.mean(Q::ShearRatio),
            |m| m.std(Q::ShearRatio),
            true,
        );
        if let Some((layers, pts)) = pick_curve(curves, &g, "shear_divergence") {
            p.push_curve(
                format!("from the fits ({})", layers_text(layers)),
                true,
                Series::new("", line(BLACK, false), pts.to_vec()),
            );
        }
        p.panel.legend = Some(Corner::LowerRight);
        let mut ins = PanelB::new("shear_gap", "", "φ_s − φ", "shear ratio");
        ins.panel.x_log = true;
        ins.panel.y_log = true;
        ins.fit_to_data = false;
        let fit = find_fit(fits, &g, "ab", "eos_s");
        failed_fit_note(&mut p, fit, "eos_s fit (a+b)");
        if let Some(phis) = fit
            .filter(|f| f.ok())
            .and_then(|f| f.param("phi_s", "phi"))
            .map(|p| p.value)
            .filter(|v| v.is_finite())
        {
            add_fit_points(
                &mut ins,
                &meshes,
                move |m| phis - m.mean(Q::Phi),
                |m| m.mean(Q::ShearRatio),
                |m| m.std(Q::ShearRatio),
                false,
            );
        }
        if let Some((layers, pts)) = pick_curve(curves, &g, "shear_divergence_gap") {
            ins.push_curve(
                format!("shear_divergence_gap ({})", layers_text(layers)),
                false,
                Series::new("", line(BLACK, false), pts.to_vec()),
            );
        }
        p.inset = Some(Box::new(ins));
        p.panel.inset_corner = Corner::UpperLeft;
        c.outs.push(series_figure(
            format!("fig07_shear_{}", g.stem()),
            format!("{}: shear stress over m Dxy²", g.label()),
            SINGLE,
            (1, 1),
            vec![p],
        ));
    }
}

pub(super) fn fig09_mu_per_mu(inp: &Inputs, c: &mut Collector) {
    let stem = "fig09_mu_per_mu";
    if !need(inp, c, stem, &["meshes.csv", "curves.csv"]) {
        return;
    }
    let curves = inp.curves.as_ref().unwrap();
    let groups = inp.groups();
    if groups.len() < 2 {
        c.skip(
            stem,
            format!("needs several groups (found {})", groups.len()),
        );
        return;
    }
    let mut p = PanelB::new(
        "mu",
        "in-fit meshes, μ(I) fits",
        "I_s = |Dxy|√(m/P)",
        "μ* = −σxy sgn(Dxy)/P",
    );
    p.panel.x_log = true;
    for (i, (g, meshes)) in groups.iter().enumerate() {
        let sel: Vec<&Mesh> = meshes.iter().copied().filter(|m| m.in_fit).collect();
        let s = styled(
            xy_err(
                &sel,
                |m| m.mean(Q::Is),
                |m| m.mean(Q::MuStar),
                |m| m.std(Q::MuStar),
            ),
            Style::Markers {
                color: color(i),
                shape: shape_for(i),
            },
        );
        p.push(g.label(), true, s);
        if let Some((layers, pts)) = pick_curve(curves, g, "mu_i") {
            p.push_curve(
                format!("mu_i fit ({}), {}", layers_text(layers), g.label()),
                false,
                Series::new("", line(color(i), false), pts.to_vec()),
            );
        }
    }
    p.panel.legend = Some(Corner::UpperLeft);
    c.outs.push(series_figure(
        stem.into(),
        "Effective friction μ*(I_s) for each group".into(),
        SINGLE,
        (1, 1),
        vec![p],
    ));
}
