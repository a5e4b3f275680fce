//! `REPORT.md`: the fitted laws written out, with a short reading of them.

use super::laws::{checks, FitRow};
use super::{dispersity_name, CellEnsemble, Group, LAYER_NAMES, MIN_GRAIN_SAMPLES, PHI_MAX};
use crate::campaign::Campaign;
use crate::math::Real;
use std::fmt::Write as _;

fn pm(v: (Real, Real)) -> String {
    let (x, e) = v;
    if e > 0.0 && e.is_finite() {
        // Two significant digits of the error.
        let digits = (-(e.log10().floor()) + 1.0).clamp(0.0, 8.0) as usize;
        format!("{x:.digits$} ± {e:.digits$}")
    } else {
        format!("{x:.4}")
    }
}

fn group_title(g: &Group, cells: &[CellEnsemble]) -> String {
    let c = cells.iter().find(|c| c.cell.group() == *g);
    let (tc, e) = c.map_or((Real::NAN, Real::NAN), |c| (c.tc, c.e));
    format!(
        "{}-disperse, μp = {}, material `{}` (tc = {tc}, e = {e})",
        dispersity_name(g.dispersity),
        g.mu_p,
        g.material
    )
}

fn law_line(f: &FitRow) -> String {
    match &f.result {
        Ok(r) => {
            let mut parts: Vec<String> = f
                .names
                .iter()
                .zip(r.params.iter().zip(&r.errors))
                .map(|(n, (p, e))| format!("{n} = {}", pm((*p, *e))))
                .collect();
            parts.extend(r.fixed.iter().map(|(n, v)| format!("{n} = {v} (fixed)")));
            format!(
                "| {} | {} | `{}` | {} | {:.2} | {} |",
                f.fit,
                f.layers,
                f.formula,
                parts.join(", "),
                r.reduced_chi2,
                r.points
            )
        }
        Err(e) => format!(
            "| {} | {} | `{}` | failed: {e} | | |",
            f.fit, f.layers, f.formula
        ),
    }
}

/// The report of a reduced campaign.
pub fn markdown(
    c: &Campaign,
    cells: &[CellEnsemble],
    fits: &[FitRow],
    missing: &[String],
    damaged: &[(String, String)],
) -> String {
    let mut s = String::new();
    let jobs: usize = cells.iter().map(|c| c.seeds.len()).sum();
    let _ = writeln!(s, "# Reduce report: campaign `{}`\n", c.name);
    let _ = writeln!(
        s,
        "{jobs} finished jobs of {} reduced, in {} scene cells (dispersity, μp, material, φ̃0).",
        c.jobs.len(),
        cells.len()
    );
    if !missing.is_empty() {
        let _ = writeln!(
            s,
            "\n{} jobs are not finished and were left out: {}.",
            missing.len(),
            missing.join(", ")
        );
    }
    if !damaged.is_empty() {
        let _ = writeln!(
            s,
            "\n{} finished jobs have damaged products and were left out (`granjet run` runs \
             them again):",
            damaged.len()
        );
        for (id, why) in damaged {
            let _ = writeln!(s, "- `{id}`: {why}");
        }
    }
    let _ = writeln!(
        s,
        "\nMethod. Every quantity is measured per job on the meshes near the target \
         (layers (a) `0 < x ≤ 5d`, (b) `5d < x ≤ 10d`, ten bins of `R_tar/5` across `y`), \
         averaged over the job's window, then averaged over seeds; error bars and weights \
         use the seed-to-seed spread. A mesh enters the fits when it holds at least \
         {MIN_GRAIN_SAMPLES} grain samples in every seed, `P > 0` and `Dxy ≠ 0` in every seed. \
         Fits are Levenberg–Marquardt, each point weighted by the standard error of its \
         ensemble mean; the uncertainties are 1σ from the covariance `(JᵀWJ)⁻¹` scaled by \
         the reduced χ². All tables are in this directory (`fits.csv`, `fits.json`, \
         `meshes.csv`, `checks.csv`, `steady.csv`).\n"
    );
    let mut groups: Vec<Group> = Vec::new();
    for c in cells {
        if !groups.contains(&c.cell.group()) {
            groups.push(c.cell.group());
        }
    }
    let all_checks = checks(cells, fits);
    for g in &groups {
        let _ = writeln!(s, "## {}\n", group_title(g, cells));
        let mine: Vec<&CellEnsemble> = cells.iter().filter(|c| c.cell.group() == *g).collect();
        let phis: Vec<String> = mine.iter().map(|c| c.cell.phi0.to_string()).collect();
        let used: usize = mine
            .iter()
            .map(|c| c.meshes.iter().filter(|m| m.in_fit).count())
            .sum();
        let _ = writeln!(
            s,
            "φ̃0 = {}; {} seeds per cell; {used} meshes of layers (a) and (b) enter the fits.\n",
            phis.join(", "),
            mine.iter().map(|c| c.seeds.len()).min().unwrap_or(0)
        );
        let _ = writeln!(s, "| fit | layers | law | parameters | χ²/dof | points |");
        let _ = writeln!(s, "|---|---|---|---|---|---|");
        for f in fits.iter().filter(|f| f.group == *g) {
            let _ = writeln!(s, "{}", law_line(f));
        }
        let _ = writeln!(s);
        reading(&mut s, g, &mine, fits);
        let cs: Vec<_> = all_checks.iter().filter(|c| c.group == *g).collect();
        if !cs.is_empty() {
            let _ = writeln!(
                s,
                "\nChecks against data the fits did not use (median of data/relation, RMS of its log10):\n"
            );
            for c in cs {
                let _ = writeln!(
                    s,
                    "- `{}` against measured `{}`: {} points, median ratio {:.3}, RMS log10 ratio {:.3}",
                    c.relation, c.data, c.points, c.median_ratio, c.rms_log10
                );
            }
        }
        let _ = writeln!(s);
    }
    s
}

/// A short reading of a group's results, from the numbers.
fn reading(s: &mut String, g: &Group, cells: &[&CellEnsemble], fits: &[FitRow]) {
    let get = |fit: &str, name: &str| {
        fits.iter()
            .find(|f| f.group == *g && f.layers == "ab" && f.fit == fit)
            .and_then(|f| f.param(name))
    };
    let _ = writeln!(s, "Reading:\n");
    if let (Some(t), Some(sh)) = (get("eos_t", "phi_T"), get("eos_s", "phi_s")) {
        let rel = |v: Real| if v < PHI_MAX { "below" } else { "above" };
        let place = if rel(t.0) == rel(sh.0) {
            format!("both {}", rel(t.0))
        } else {
            format!("φ_T {} and φ_s {}", rel(t.0), rel(sh.0))
        };
        let _ = writeln!(
            s,
            "- The equations of state extrapolate to φ_T = {} (in I_T) and φ_s = {} (in I_s), \
             {place} the densest packing φ_max = {PHI_MAX:.3}; they differ by {:.1} combined σ{}.",
            pm(t),
            pm(sh),
            (t.0 - sh.0).abs() / (t.1 * t.1 + sh.1 * sh.1).sqrt(),
            if t.0 > sh.0 {
                ": the flow jams in I_s before it does in I_T"
            } else {
                ""
            }
        );
    }
    if let (Some(at), Some(as_)) = (get("eos_t", "alpha_T"), get("eos_s", "alpha_s")) {
        let _ = writeln!(
            s,
            "- Exponents: α_T = {}, α_s = {}: P d²/Tg diverges as (φ_T − φ)^(−α_T) and P/(m Dxy²) as (φ_s − φ)^(−α_s).",
            pm(at),
            pm(as_)
        );
    }
    if let Some(ms) = get("mu_i", "mu_s") {
        let mm = get("mu_i", "mu_max");
        let _ = writeln!(
            s,
            "- Friction law (fit 3): μ_s = {}{}; fit 4 gives b = {}, β = {}.",
            pm(ms),
            mm.map_or(String::new(), |m| format!(", μ_max = {}", pm(m))),
            get("mu_power", "b").map_or("—".into(), pm),
            get("mu_power", "beta").map_or("—".into(), pm)
        );
    }
    // Dead zone and normal-stress difference in layer (a) of the densest cell.
    if let Some(c) = cells
        .iter()
        .max_by(|a, b| a.cell.phi0.total_cmp(&b.cell.phi0))
    {
        let a: Vec<_> = c.meshes.iter().filter(|m| m.layer == 0).collect();
        if let Some(min) = a
            .iter()
            .filter(|m| m.mean_of("tg").is_finite())
            .min_by(|x, y| x.mean_of("tg").total_cmp(&y.mean_of("tg")))
        {
            let dy = (a[1].y - a[0].y).abs();
            let central = min.y.abs() <= dy;
            let _ = writeln!(
                s,
                "- At φ̃0 = {}, Tg in layer ({}) is smallest at y = {:.2} d ({}): {}.",
                c.cell.phi0,
                LAYER_NAMES[0],
                min.y,
                if central {
                    "a centre bin"
                } else {
                    "not a centre bin"
                },
                if central {
                    "the dead zone on the target's axis"
                } else {
                    "no dead zone on the axis"
                }
            );
        }
        let ratios: Vec<Real> = a
            .iter()
            .filter(|m| m.in_fit)
            .map(|m| m.mean_of("sxx") / m.mean_of("syy"))
            .filter(|r| r.is_finite())
            .collect();
        if !ratios.is_empty() {
            let mean = ratios.iter().sum::<Real>() / ratios.len() as Real;
            let _ = writeln!(
                s,
                "- Normal-stress difference: σxx/σyy averages {mean:.2} over the {} fitted meshes of layer (a) at φ̃0 = {}.",
                ratios.len(),
                c.cell.phi0
            );
        }
    }
    // Steady state: how many fitted meshes change by less than one seed std between halves.
    let mut tot = 0usize;
    let mut within = [0usize; 3];
    for c in cells {
        for (m, st) in c.meshes.iter().zip(&c.steady) {
            if m.in_fit {
                tot += 1;
                for (k, (a, b, sd)) in st.iter().enumerate() {
                    if (b - a).abs() <= *sd {
                        within[k] += 1;
                    }
                }
            }
        }
    }
    if tot > 0 {
        let _ = writeln!(
            s,
            "- Steady state: between the first and second half of the window, Tg, φ and P change by less than one seed-to-seed standard deviation in {}, {} and {} of the {tot} fitted meshes.",
            within[0], within[1], within[2]
        );
    }
}
