//! The fits of analysis.md over a group's meshes, the curves they imply and
//! the checks of the derived relations against data the fits did not use.

use super::fit::{fit, FitResult, Law, Point};
use super::kinetic;
use super::{dispersity_name, field, num, CellEnsemble, Group, MeshEnsemble};
use crate::math::Real;
use std::fmt::Write as _;

/// One fit of one group over some layers.
#[derive(Clone, Debug)]
pub struct FitRow {
    /// The group.
    pub group: Group,
    /// `"ab"`, `"a"` or `"b"`.
    pub layers: &'static str,
    /// `eos_t`, `eos_s`, `mu_i` or `mu_power`.
    pub fit: &'static str,
    /// The law.
    pub law: Law,
    /// Abscissa quantity.
    pub x: &'static str,
    /// Ordinate quantity.
    pub y: &'static str,
    /// The law written out.
    pub formula: String,
    /// Parameter names.
    pub names: Vec<&'static str>,
    /// How points are weighted.
    pub weighting: &'static str,
    /// Points left out for a missing standard error.
    pub dropped: usize,
    /// The fit, or why it failed.
    pub result: std::result::Result<FitResult, String>,
}

impl FitRow {
    /// Parameter `name` (value, error) of a successful fit, fixed ones with error 0.
    pub fn param(&self, name: &str) -> Option<(Real, Real)> {
        let r = self.result.as_ref().ok()?;
        if let Some(k) = self.names.iter().position(|&n| n == name) {
            return Some((r.params[k], r.errors[k]));
        }
        r.fixed
            .iter()
            .find(|(n, _)| *n == name)
            .map(|&(_, v)| (v, 0.0))
    }
}

/// The layers fitted together and apart.
pub const LAYER_SETS: [(&str, &[usize]); 3] = [("ab", &[0, 1]), ("a", &[0]), ("b", &[1])];

fn groups(cells: &[CellEnsemble]) -> Vec<Group> {
    let mut g: Vec<Group> = Vec::new();
    for c in cells {
        let k = c.cell.group();
        if !g.contains(&k) {
            g.push(k);
        }
    }
    g
}

/// The meshes of `group` that enter fits, in `layers`.
pub fn fit_meshes<'a>(
    cells: &'a [CellEnsemble],
    group: &Group,
    layers: &[usize],
) -> Vec<(&'a CellEnsemble, &'a MeshEnsemble)> {
    cells
        .iter()
        .filter(|c| c.cell.group() == *group)
        .flat_map(|c| c.meshes.iter().map(move |m| (c, m)))
        .filter(|(_, m)| m.in_fit && layers.contains(&m.layer))
        .collect()
}

/// Every fit of every group.
pub fn fit_all(cells: &[CellEnsemble]) -> Vec<FitRow> {
    let mut out = Vec::new();
    for g in groups(cells) {
        let frictionless = g.mu_p == 0.0;
        for (layers, which) in LAYER_SETS {
            let meshes = fit_meshes(cells, &g, which);
            let power = Law::MuPower {
                mu_s_fixed: frictionless.then_some(0.0),
            };
            type Spec<'a> = (&'a str, Law, &'a str, &'a str, &'a str, Vec<&'a str>);
            let specs: [Spec; 4] = [
                (
                    "eos_t",
                    Law::Eos,
                    "i_t",
                    "phi",
                    "phi = phi_T - a_T I_T^(2/alpha_T)",
                    vec!["phi_T", "a_T", "alpha_T"],
                ),
                (
                    "eos_s",
                    Law::Eos,
                    "i_s",
                    "phi",
                    "phi = phi_s - a_s I_s^(2/alpha_s)",
                    vec!["phi_s", "a_s", "alpha_s"],
                ),
                (
                    "mu_i",
                    Law::MuI,
                    "i_s",
                    "mu_star",
                    "mu* = mu_s + (mu_max - mu_s)/(1 + I_0/I_s)",
                    vec!["mu_s", "mu_max", "I_0"],
                ),
                (
                    "mu_power",
                    power,
                    "i_s",
                    "mu_star",
                    if frictionless {
                        "mu* = b I_s^beta (mu_s = 0 held fixed)"
                    } else {
                        "mu* = mu_s + b I_s^beta"
                    },
                    if frictionless {
                        vec!["b", "beta"]
                    } else {
                        vec!["mu_s", "b", "beta"]
                    },
                ),
            ];
            for (name, law, x, y, formula, names) in specs {
                let one_seed = meshes.iter().any(|(_, m)| m.seeds < 2);
                let mut dropped = 0;
                let points: Vec<Point> = meshes
                    .iter()
                    .filter_map(|(_, m)| {
                        let sigma = if one_seed { 1.0 } else { m.stderr_of(y) };
                        if !(sigma.is_finite() && sigma > 0.0) {
                            dropped += 1;
                            return None;
                        }
                        Some(Point {
                            x: m.mean_of(x),
                            y: m.mean_of(y),
                            sigma,
                        })
                    })
                    .collect();
                out.push(FitRow {
                    group: g.clone(),
                    layers,
                    fit: name,
                    law,
                    x,
                    y,
                    formula: formula.to_string(),
                    names,
                    weighting: if one_seed {
                        "uniform (one seed: no spread to weight by)"
                    } else {
                        "1/stderr^2 of the ensemble mean"
                    },
                    dropped,
                    result: fit(&law, &points).map_err(|e| e.to_string()),
                });
            }
        }
    }
    out
}

fn group_fields(g: &Group) -> String {
    format!(
        "{},{},{}",
        dispersity_name(g.dispersity),
        num(g.mu_p),
        field(&g.material)
    )
}

/// `fits.csv`: one row per fit, up to three parameters.
pub fn fits_csv(fits: &[FitRow]) -> String {
    let mut s = String::from(
        "dispersity,mu_p,material,layers,fit,x,y,formula,points,dropped,chi2,dof,reduced_chi2,p1,p1_value,p1_error,p2,p2_value,p2_error,p3,p3_value,p3_error,fixed,weighting,status\n",
    );
    for f in fits {
        let _ = write!(
            s,
            "{},{},{},{},{},{},",
            group_fields(&f.group),
            f.layers,
            f.fit,
            f.x,
            f.y,
            field(&f.formula)
        );
        match &f.result {
            Ok(r) => {
                let _ = write!(
                    s,
                    "{},{},{},{},{}",
                    r.points,
                    f.dropped,
                    num(r.chi2),
                    r.dof,
                    num(r.reduced_chi2)
                );
                for k in 0..3 {
                    match f.names.get(k) {
                        Some(n) => {
                            let _ = write!(s, ",{n},{},{}", num(r.params[k]), num(r.errors[k]));
                        }
                        None => s.push_str(",,,"),
                    }
                }
                let fixed: Vec<String> = r.fixed.iter().map(|(n, v)| format!("{n}={v}")).collect();
                let _ = writeln!(s, ",{},{},ok", fixed.join(" "), field(f.weighting));
            }
            Err(e) => {
                let _ = writeln!(
                    s,
                    ",{},,,,,,,,,,,,,,{},{}",
                    f.dropped,
                    field(f.weighting),
                    field(e)
                );
            }
        }
    }
    s
}

/// `fits.json`: the same with covariances.
pub fn fits_json(fits: &[FitRow]) -> String {
    let rows: Vec<serde_json::Value> = fits
        .iter()
        .map(|f| {
            let mut v = serde_json::json!({
                "dispersity": dispersity_name(f.group.dispersity),
                "mu_p": f.group.mu_p,
                "material": f.group.material,
                "layers": f.layers,
                "fit": f.fit,
                "x": f.x,
                "y": f.y,
                "formula": f.formula,
                "weighting": f.weighting,
                "uncertainties": "1 sigma from the covariance (J^T W J)^-1 scaled by the reduced chi^2",
                "dropped": f.dropped,
            });
            match &f.result {
                Ok(r) => {
                    v["status"] = "ok".into();
                    v["params"] = f
                        .names
                        .iter()
                        .zip(r.params.iter().zip(&r.errors))
                        .map(|(n, (p, e))| serde_json::json!({"name": n, "value": p, "error": e}))
                        .collect();
                    v["fixed"] = r
                        .fixed
                        .iter()
                        .map(|(n, x)| serde_json::json!({"name": n, "value": x}))
                        .collect();
                    v["covariance"] = serde_json::json!(r.covariance);
                    v["chi2"] = r.chi2.into();
                    v["dof"] = r.dof.into();
                    v["reduced_chi2"] = r.reduced_chi2.into();
                    v["points"] = r.points.into();
                }
                Err(e) => {
                    v["status"] = e.clone().into();
                    v["params"] = serde_json::json!([]);
                    v["fixed"] = serde_json::json!([]);
                }
            }
            v
        })
        .collect();
    serde_json::to_string_pretty(&rows).expect("fits serialise") + "\n"
}

fn find<'a>(fits: &'a [FitRow], g: &Group, layers: &str, name: &str) -> Option<&'a FitRow> {
    fits.iter()
        .find(|f| f.group == *g && f.layers == layers && f.fit == name && f.result.is_ok())
}

/// `n` points from `a` to `b`, log-spaced when both are positive and far apart.
fn grid(a: Real, b: Real, n: usize, log: bool) -> Vec<Real> {
    (0..n)
        .map(|k| {
            let s = k as Real / (n - 1) as Real;
            if log {
                (a.ln() + s * (b.ln() - a.ln())).exp()
            } else {
                a + s * (b - a)
            }
        })
        .collect()
}

/// The derived relations of a group, from its "ab" fits.
struct Derived {
    phi_t: Real,
    a_t: Real,
    alpha_t: Real,
    phi_s: Real,
    a_s: Real,
    alpha_s: Real,
    /// `(b, β)` of the power law with `μs = 0` (frictionless groups).
    power: Option<(Real, Real)>,
}

impl Derived {
    fn of(fits: &[FitRow], g: &Group) -> Option<Derived> {
        let t = find(fits, g, "ab", "eos_t")?;
        let s = find(fits, g, "ab", "eos_s")?;
        let p = |f: &FitRow, n: &str| f.param(n).map(|v| v.0);
        let power = find(fits, g, "ab", "mu_power")
            .and_then(|f| (p(f, "mu_s") == Some(0.0)).then_some((p(f, "b")?, p(f, "beta")?)));
        Some(Derived {
            phi_t: p(t, "phi_T")?,
            a_t: p(t, "a_T")?,
            alpha_t: p(t, "alpha_T")?,
            phi_s: p(s, "phi_s")?,
            a_s: p(s, "a_s")?,
            alpha_s: p(s, "alpha_s")?,
            power,
        })
    }

    /// `√(m d² Dxy²/Tg)` implied by the two equations of state.
    fn dxy_over_sqrt_tg(&self, phi: Real) -> Real {
        (self.a_t.powf(self.alpha_t) * (self.phi_s - phi).powf(self.alpha_s)
            / (self.a_s.powf(self.alpha_s) * (self.phi_t - phi).powf(self.alpha_t)))
        .sqrt()
    }

    /// `β_s = (1 − β/2) α_s`.
    fn beta_s(&self) -> Option<Real> {
        self.power
            .map(|(_, beta)| (1.0 - beta / 2.0) * self.alpha_s)
    }

    /// `−σxy sgn(Dxy)/(m Dxy²) = b a_s^β_s (φ_s − φ)^(−β_s)`.
    fn shear_ratio_of_gap(&self, gap: Real) -> Option<Real> {
        let (b, _) = self.power?;
        let bs = self.beta_s()?;
        Some(b * self.a_s.powf(bs) * gap.powf(-bs))
    }

    /// Largest `φ` where both relations hold.
    fn phi_end(&self) -> Real {
        self.phi_s.min(self.phi_t)
    }
}

fn range(v: impl Iterator<Item = Real>) -> Option<(Real, Real)> {
    let (mut a, mut b) = (Real::INFINITY, Real::NEG_INFINITY);
    for x in v.filter(|x| x.is_finite()) {
        a = a.min(x);
        b = b.max(x);
    }
    (a <= b).then_some((a, b))
}

const CURVE_POINTS: usize = 120;

/// `curves.csv`: every curve to draw, sampled.
pub fn curves_csv(cells: &[CellEnsemble], fits: &[FitRow]) -> String {
    let mut s = String::from("dispersity,mu_p,material,layers,curve,x,y\n");
    let mut push = |g: &Group, layers: &str, curve: &str, xs: &[Real], f: &dyn Fn(Real) -> Real| {
        for &x in xs {
            let y = f(x);
            if y.is_finite() {
                let _ = writeln!(
                    s,
                    "{},{layers},{curve},{},{}",
                    group_fields(g),
                    num(x),
                    num(y)
                );
            }
        }
    };
    for g in groups(cells) {
        for (layers, which) in LAYER_SETS {
            let meshes = fit_meshes(cells, &g, which);
            for f in fits
                .iter()
                .filter(|f| f.group == g && f.layers == layers && f.result.is_ok())
            {
                let Some((a, b)) = range(meshes.iter().map(|(_, m)| m.mean_of(f.x))) else {
                    continue;
                };
                let xs = grid(a / 1.2, b * 1.2, CURVE_POINTS, a > 0.0);
                let r = f.result.as_ref().expect("ok");
                push(&g, layers, f.fit, &xs, &|x| f.law.eval(&r.params, x));
                if f.fit.starts_with("eos") {
                    let c = r.params[0];
                    push(&g, layers, &format!("{}_gap", f.fit), &xs, &|x| {
                        c - f.law.eval(&r.params, x)
                    });
                }
            }
        }
        let meshes = fit_meshes(cells, &g, &[0, 1]);
        let Some((lo, hi)) = range(meshes.iter().map(|(_, m)| m.mean_of("phi"))) else {
            continue;
        };
        if g.mu_p == 0.0 {
            let e = cells
                .iter()
                .find(|c| c.cell.group() == g)
                .map_or(Real::NAN, |c| c.e);
            let top = (hi + 0.02).min(kinetic::PHI_C - 1e-3);
            let xs = grid(lo.min(top) - 0.02, top, CURVE_POINTS, false);
            push(&g, "ab", "kinetic_dxy_tg", &xs, &|phi| {
                kinetic::dxy2_over_tg(phi, e).sqrt()
            });
        }
        let Some(d) = Derived::of(fits, &g) else {
            continue;
        };
        let end = d.phi_end() - 1e-3 * d.phi_end();
        let xs = grid((lo - 0.02).min(end - 0.05), end, CURVE_POINTS, false);
        push(&g, "ab", "derived_dxy_tg", &xs, &|phi| {
            d.dxy_over_sqrt_tg(phi)
        });
        if d.power.is_some() {
            let xs = grid(
                (lo - 0.02).min(d.phi_s - 0.05),
                d.phi_s * (1.0 - 1e-3),
                CURVE_POINTS,
                false,
            );
            push(&g, "ab", "shear_divergence", &xs, &|phi| {
                d.shear_ratio_of_gap(d.phi_s - phi).unwrap_or(Real::NAN)
            });
            let gaps = range(
                meshes
                    .iter()
                    .map(|(_, m)| d.phi_s - m.mean_of("phi"))
                    .filter(|x| *x > 0.0),
            );
            if let Some((a, b)) = gaps {
                let xs = grid(a / 1.5, b * 1.5, CURVE_POINTS, true);
                push(&g, "ab", "shear_divergence_gap", &xs, &|gap| {
                    d.shear_ratio_of_gap(gap).unwrap_or(Real::NAN)
                });
            }
        }
    }
    s
}

/// One check of a relation against data: points, median ratio data/relation,
/// RMS of log10 of that ratio.
pub struct Check {
    /// The group.
    pub group: Group,
    /// Which relation.
    pub relation: &'static str,
    /// What it is compared with.
    pub data: &'static str,
    /// Points compared.
    pub points: usize,
    /// Median of data / relation.
    pub median_ratio: Real,
    /// RMS of `log10(data / relation)`.
    pub rms_log10: Real,
}

fn check(group: &Group, relation: &'static str, data: &'static str, ratios: Vec<Real>) -> Check {
    let mut r: Vec<Real> = ratios
        .into_iter()
        .filter(|x| x.is_finite() && *x > 0.0)
        .collect();
    r.sort_by(Real::total_cmp);
    let n = r.len();
    let median = if n == 0 {
        Real::NAN
    } else if n % 2 == 1 {
        r[n / 2]
    } else {
        0.5 * (r[n / 2 - 1] + r[n / 2])
    };
    let rms = (r.iter().map(|x| x.log10().powi(2)).sum::<Real>() / n as Real).sqrt();
    Check {
        group: group.clone(),
        relation,
        data,
        points: n,
        median_ratio: median,
        rms_log10: rms,
    }
}

/// The derived relations and the kinetic curve against the data.
pub fn checks(cells: &[CellEnsemble], fits: &[FitRow]) -> Vec<Check> {
    let mut out = Vec::new();
    for g in groups(cells) {
        let meshes = fit_meshes(cells, &g, &[0, 1]);
        if let Some(d) = Derived::of(fits, &g) {
            let below: Vec<&MeshEnsemble> = meshes
                .iter()
                .map(|(_, m)| *m)
                .filter(|m| m.mean_of("phi") < d.phi_end())
                .collect();
            out.push(check(
                &g,
                "derived_dxy_tg",
                "dxy_over_sqrt_tg",
                below
                    .iter()
                    .map(|m| m.mean_of("dxy_over_sqrt_tg") / d.dxy_over_sqrt_tg(m.mean_of("phi")))
                    .collect(),
            ));
            if d.power.is_some() {
                out.push(check(
                    &g,
                    "shear_divergence",
                    "shear_ratio",
                    below
                        .iter()
                        .map(|m| {
                            m.mean_of("shear_ratio")
                                / d.shear_ratio_of_gap(d.phi_s - m.mean_of("phi"))
                                    .unwrap_or(Real::NAN)
                        })
                        .collect(),
                ));
            }
        }
        if g.mu_p == 0.0 {
            out.push(check(
                &g,
                "kinetic_dxy_tg",
                "dxy_over_sqrt_tg",
                meshes
                    .iter()
                    .map(|(c, m)| {
                        m.mean_of("dxy_over_sqrt_tg")
                            / kinetic::dxy2_over_tg(m.mean_of("phi"), c.e).sqrt()
                    })
                    .collect(),
            ));
        }
    }
    out
}

/// `checks.csv`.
pub fn checks_csv(cells: &[CellEnsemble], fits: &[FitRow]) -> String {
    let mut s = String::from(
        "dispersity,mu_p,material,relation,data,points,median_ratio,rms_log10_ratio\n",
    );
    for c in checks(cells, fits) {
        let _ = writeln!(
            s,
            "{},{},{},{},{},{}",
            group_fields(&c.group),
            c.relation,
            c.data,
            c.points,
            num(c.median_ratio),
            num(c.rms_log10)
        );
    }
    s
}
