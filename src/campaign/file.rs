//! The campaign file and its expansion into jobs.
//!
//! ```toml
//! name = "smoke"                      # results go to results/<name>/
//! [template]                          # every job's settings (a job file without scene and material)
//! [template.jet]                      # jet geometry shared by all jobs
//! grains = 600
//! [materials.soft]                    # named materials: (tc, e) or (kn, eta_n)
//! tc = 0.1
//! e = 0.75
//! default_for = [0.0, 0.2]            # the material of these μp when there is no material axis
//! [axes]
//! seeds = [1, 2]
//! phi0 = [0.5, 0.9]
//! mu_p = [0.0]
//! dispersity = ["bi"]
//! # material = ["soft", "hard"]       # optional material axis
//! exclude = [{ dispersity = "mono", mu_p = 0.4 }]
//! include = [{ phi0 = 0.9, mu_p = 1.0, dispersity = "bi", material = "hard" }]
//! ```

use crate::campaign::id::job_id;
use crate::dem::jet::Dispersity;
use crate::error::{Error, Result};
use crate::math::Real;
use crate::scene::input::{locate, read_limited, utf8_text};
use crate::scene::job::{
    default_eta_t_ratio, default_grains, default_kt_ratio, default_r_jet, default_spacing,
    ExitBoxSpec, HealthSpec, IntegratorSpec, JetSpec, JetTestSpec, JobSpec, MaterialSpec,
    MeasureSpec, OutputSpec, RunSpec, SceneSpec, WallSpec,
};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Largest campaign file read (bytes): the source's whole study takes under 2 kB.
pub const MAX_CAMPAIGN_FILE: u64 = 1 << 20;

/// What a campaign file is, for the message refusing a larger one.
const CAMPAIGN_FILE_LIMIT: &str = "a campaign file (the source's whole study takes under 2 kB)";

/// Most jobs a campaign may expand into (the source's study has 490).
pub const MAX_JOBS: usize = 100_000;

/// Most values an axis, and most entries `exclude` or `include`, may list.
pub const MAX_AXIS: usize = 10_000;

/// A campaign file as written.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct CampaignFile {
    /// Name of the campaign (results go to `results/<name>/`); default: the file's stem.
    #[serde(default)]
    pub name: Option<String>,
    /// Settings every job shares.
    #[serde(default)]
    pub template: Template,
    /// Named materials.
    pub materials: BTreeMap<String, NamedMaterial>,
    /// The axes and their combination.
    pub axes: Axes,
}

/// What every job of a campaign shares.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Template {
    /// Jet geometry.
    #[serde(default)]
    pub jet: JetTemplate,
    /// Target springs.
    #[serde(default)]
    pub wall: WallSpec,
    /// Integrator.
    #[serde(default)]
    pub integrator: IntegratorSpec,
    /// Duration.
    #[serde(default)]
    pub run: RunSpec,
    /// Frames.
    #[serde(default)]
    pub output: OutputSpec,
    /// Health bounds.
    #[serde(default)]
    pub health: HealthSpec,
    /// Measurement window and sampling interval.
    #[serde(default)]
    pub measure: Option<MeasureSpec>,
}

/// Jet geometry shared by the jobs (φ̃0 and dispersity come from the axes).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JetTemplate {
    /// Jet grains kept, `N`.
    #[serde(default = "default_grains")]
    #[schemars(range(min = 1, max = crate::scene::MAX_GRAINS))]
    pub grains: usize,
    /// Jet half-width (d).
    #[serde(default = "default_r_jet")]
    #[schemars(range(min = 1))]
    pub r_jet: Real,
    /// Target half-width (d); default `2.2 R_jet`.
    #[serde(default)]
    pub r_tar: Option<Real>,
    /// Lattice spacing (d).
    #[serde(default = "default_spacing")]
    #[schemars(range(min = 1))]
    pub spacing: Real,
    /// Exit box; default from the jet's length.
    #[serde(default)]
    pub exit_box: Option<ExitBoxSpec>,
}

impl Default for JetTemplate {
    fn default() -> Self {
        JetTemplate {
            grains: default_grains(),
            r_jet: default_r_jet(),
            r_tar: None,
            spacing: default_spacing(),
            exit_box: None,
        }
    }
}

/// A named material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct NamedMaterial {
    /// `kn` (with `eta_n`).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub kn: Option<Real>,
    /// `ηn` (with `kn`).
    #[serde(default)]
    #[schemars(range(min = 0))]
    pub eta_n: Option<Real>,
    /// `tc` (with `e`).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub tc: Option<Real>,
    /// `e` (with `tc`).
    #[serde(default)]
    #[schemars(range(max = 1), extend("exclusiveMinimum" = 0))]
    pub e: Option<Real>,
    /// The μp values this material serves when there is no material axis.
    #[serde(default)]
    pub default_for: Vec<Real>,
}

/// Axes, combined as a product, less `exclude`, plus `include`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Axes {
    /// Seeds.
    pub seeds: Vec<u64>,
    /// φ̃0 values.
    #[schemars(extend("items" = {"type": "number", "format": "double", "exclusiveMinimum": 0, "maximum": 1}))]
    pub phi0: Vec<Real>,
    /// μp values.
    #[schemars(extend("items" = {"type": "number", "format": "double", "minimum": 0}))]
    pub mu_p: Vec<Real>,
    /// Dispersities.
    #[serde(default = "default_dispersities")]
    pub dispersity: Vec<Dispersity>,
    /// Materials by name; absent: each μp takes the material whose `default_for` lists it.
    #[serde(default)]
    pub material: Option<Vec<String>>,
    /// Points removed from the product; each gives some axes (not seeds).
    #[serde(default)]
    pub exclude: Vec<Point>,
    /// Points added after exclusion (for every seed); each gives every axis but seeds.
    #[serde(default)]
    pub include: Vec<Point>,
}

fn default_dispersities() -> Vec<Dispersity> {
    vec![Dispersity::Bi]
}

/// A (partial) point of the axes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Point {
    /// φ̃0.
    #[serde(default)]
    pub phi0: Option<Real>,
    /// μp.
    #[serde(default)]
    pub mu_p: Option<Real>,
    /// Dispersity.
    #[serde(default)]
    pub dispersity: Option<Dispersity>,
    /// Material name.
    #[serde(default)]
    pub material: Option<String>,
}

impl Point {
    /// `mu_p = 0.4, dispersity = mono`: the axes it gives.
    pub fn describe(&self) -> String {
        let mut v = Vec::new();
        if let Some(p) = self.phi0 {
            v.push(format!("phi0 = {p}"));
        }
        if let Some(m) = self.mu_p {
            v.push(format!("mu_p = {m}"));
        }
        if let Some(d) = self.dispersity {
            v.push(format!("dispersity = {}", format!("{d:?}").to_lowercase()));
        }
        if let Some(m) = &self.material {
            v.push(format!("material = {m:?}"));
        }
        v.join(", ")
    }
}

/// One job of a campaign.
#[derive(Clone, Debug, PartialEq)]
pub struct CampaignJob {
    /// Content-hash id.
    pub id: String,
    /// Seed.
    pub seed: u64,
    /// φ̃0.
    pub phi0: Real,
    /// μp.
    pub mu_p: Real,
    /// Dispersity.
    pub dispersity: Dispersity,
    /// Material name.
    pub material: String,
    /// The fully resolved job.
    pub spec: JobSpec,
}

/// A campaign read, checked and expanded.
#[derive(Clone, Debug)]
pub struct Campaign {
    /// Name.
    pub name: String,
    /// The file.
    pub path: PathBuf,
    /// Jobs, in expansion order (dispersity, μp, material, φ̃0, seed).
    pub jobs: Vec<CampaignJob>,
}

impl Campaign {
    /// Read, check and expand a campaign file. Nothing is written.
    pub fn load(path: &Path) -> Result<Campaign> {
        let bytes = read_limited(path, MAX_CAMPAIGN_FILE, CAMPAIGN_FILE_LIMIT)?;
        Self::parse(path, &bytes)
    }

    /// Parse, check and expand the bytes of a campaign file; `path` names it
    /// in errors and gives the default name (nothing is read or written).
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Campaign> {
        let text = utf8_text(path, bytes)?;
        let file: CampaignFile = crate::scene::parse_toml(path, text)?;
        file.expand(path)
            .map_err(|(field, msg)| Error::input(path, locate(text, &field), msg))
    }
}

type Fail = (String, String);

/// A mistake at `field` (a dotted key path, also used to find its line).
fn fail(field: &str, msg: impl Into<String>) -> Fail {
    (
        field.to_string(),
        format!("field `{field}`: {}", msg.into()),
    )
}

/// A mistake the job validation found in the template: its message names the
/// field as `field `a.b``, which sits under `[template.a]` in the campaign.
fn template_fail(msg: String) -> Fail {
    let field = msg
        .split_once("field `")
        .and_then(|(_, rest)| rest.split_once('`'))
        .map(|(f, _)| f.replace("scene.jet.", "jet."))
        .unwrap_or_default();
    (
        format!("template.{field}"),
        format!("in [template]: {}", msg.replace("`scene.jet.", "`jet.")),
    )
}

fn check_axis<T: PartialEq + std::fmt::Debug>(
    field: &str,
    v: &[T],
) -> std::result::Result<(), Fail> {
    if v.is_empty() {
        return Err(fail(field, "the axis is empty; give at least one value"));
    }
    if v.len() > MAX_AXIS {
        return Err(fail(
            field,
            format!(
                "{} values, more than the {MAX_AXIS} an axis may list",
                v.len()
            ),
        ));
    }
    for (i, a) in v.iter().enumerate() {
        if v[..i].contains(a) {
            let first = v.iter().position(|b| b == a).unwrap_or(0);
            return Err(fail(
                &format!("{field}[{i}]"),
                format!("value {a:?} is listed twice (first as {field}[{first}]); remove one"),
            ));
        }
    }
    Ok(())
}

impl CampaignFile {
    /// Validate and expand into jobs.
    pub fn expand(&self, path: &Path) -> std::result::Result<Campaign, Fail> {
        let name = match &self.name {
            Some(n) => n.clone(),
            None => path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
        };
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_alphanumeric() || "-_.".contains(c))
            || name.starts_with('.')
        {
            return Err(fail(
                "name",
                format!("{name:?} must be letters, digits, '-', '_' or '.', not starting with '.' (it names a directory)"),
            ));
        }
        let a = &self.axes;
        check_axis("axes.seeds", &a.seeds)?;
        check_axis("axes.phi0", &a.phi0)?;
        check_axis("axes.mu_p", &a.mu_p)?;
        check_axis("axes.dispersity", &a.dispersity)?;
        if let Some(m) = &a.material {
            check_axis("axes.material", m)?;
            for n in m {
                if !self.materials.contains_key(n) {
                    return Err(fail(
                        "axes.material",
                        format!("material {n:?} is not defined under [materials]"),
                    ));
                }
            }
        }
        for &p in &a.phi0 {
            if !(p > 0.0 && p <= 1.0) {
                return Err(fail(
                    "axes.phi0",
                    format!("{p} is outside (0, 1]: φ̃0 is the fraction of lattice sites kept"),
                ));
            }
        }
        for &m in &a.mu_p {
            if !(m.is_finite() && m >= 0.0) {
                return Err(fail("axes.mu_p", format!("{m} must be finite and >= 0")));
            }
        }
        // Materials resolve on their own (μp does not matter for that).
        for (n, m) in &self.materials {
            material_spec(m, 0.0).resolve().map_err(|e| {
                fail(
                    &format!("materials.{n}"),
                    e.replace("field `material.", "`"),
                )
            })?;
        }
        let material_of = |mu: Real| -> std::result::Result<Vec<String>, Fail> {
            if let Some(m) = &a.material {
                return Ok(m.clone());
            }
            let found: Vec<&String> = self
                .materials
                .iter()
                .filter(|(_, m)| m.default_for.contains(&mu))
                .map(|(n, _)| n)
                .collect();
            match found.as_slice() {
                [one] => Ok(vec![(*one).clone()]),
                [] => Err(fail(
                    "axes.mu_p",
                    format!("μp = {mu} has no material: list it in some material's `default_for`, or give `axes.material`"),
                )),
                many => Err(fail(
                    "axes.mu_p",
                    format!("μp = {mu} is in `default_for` of several materials ({many:?}); keep one"),
                )),
            }
        };
        for (field, n) in [
            ("axes.exclude", a.exclude.len()),
            ("axes.include", a.include.len()),
        ] {
            if n > MAX_AXIS {
                return Err(fail(
                    field,
                    format!("{n} entries, more than the {MAX_AXIS} it may list"),
                ));
            }
        }
        // Refuse a product too large before building it.
        let per_mu = a.material.as_ref().map_or(1, Vec::len);
        let jobs = [a.dispersity.len(), a.mu_p.len(), per_mu, a.phi0.len()]
            .iter()
            .fold(1usize, |p, &n| p.saturating_mul(n))
            .saturating_add(a.include.len())
            .saturating_mul(a.seeds.len());
        if jobs > MAX_JOBS {
            return Err(fail(
                "axes",
                format!("the axes make up to {jobs} jobs, more than the {MAX_JOBS} a campaign may have; split it into several campaigns"),
            ));
        }
        // The product, in a fixed order.
        let mut points: Vec<(Dispersity, Real, String, Real)> = Vec::new();
        for &d in &a.dispersity {
            for &mu in &a.mu_p {
                for mat in material_of(mu)? {
                    for &phi in &a.phi0 {
                        points.push((d, mu, mat.clone(), phi));
                    }
                }
            }
        }
        for (k, x) in a.exclude.iter().enumerate() {
            if x.phi0.is_none()
                && x.mu_p.is_none()
                && x.dispersity.is_none()
                && x.material.is_none()
            {
                return Err(fail(
                    "axes.exclude",
                    format!("entry {} names no axis", k + 1),
                ));
            }
            let matches = |p: &(Dispersity, Real, String, Real)| {
                x.dispersity.is_none_or(|d| d == p.0)
                    && x.mu_p.is_none_or(|m| m == p.1)
                    && x.material.as_ref().is_none_or(|m| *m == p.2)
                    && x.phi0.is_none_or(|f| f == p.3)
            };
            let before = points.len();
            points.retain(|p| !matches(p));
            if points.len() == before {
                return Err(fail(
                    "axes.exclude",
                    format!(
                        "entry {} ({}) matches no job; remove it or fix its values",
                        k + 1,
                        x.describe()
                    ),
                ));
            }
        }
        for (k, x) in a.include.iter().enumerate() {
            let (Some(phi), Some(mu), Some(d)) = (x.phi0, x.mu_p, x.dispersity) else {
                return Err(fail("axes.include", format!("entry {} must give phi0, mu_p and dispersity (and material unless μp has a default)", k + 1)));
            };
            if !(phi > 0.0 && phi <= 1.0) {
                return Err(fail(
                    "axes.include",
                    format!("entry {}: phi0 = {phi} is outside (0, 1]", k + 1),
                ));
            }
            let mat = match &x.material {
                Some(m) if self.materials.contains_key(m) => m.clone(),
                Some(m) => {
                    return Err(fail(
                        "axes.include",
                        format!("entry {}: material {m:?} is not defined", k + 1),
                    ))
                }
                None => {
                    let v = material_of(mu).map_err(|(_, m)| fail("axes.include", m))?;
                    v[0].clone()
                }
            };
            let p = (d, mu, mat, phi);
            if points.contains(&p) {
                return Err(fail(
                    "axes.include",
                    format!("entry {} is already in the product", k + 1),
                ));
            }
            points.push(p);
        }
        let mut jobs = Vec::new();
        for (d, mu, mat, phi) in points {
            for &seed in &a.seeds {
                let spec = self.job_spec(&name, seed, phi, mu, d, &mat);
                spec.validate().map_err(template_fail)?;
                jobs.push(CampaignJob {
                    id: job_id(&spec),
                    seed,
                    phi0: phi,
                    mu_p: mu,
                    dispersity: d,
                    material: mat.clone(),
                    spec,
                });
            }
        }
        Ok(Campaign {
            name,
            path: path.to_path_buf(),
            jobs,
        })
    }

    fn job_spec(
        &self,
        campaign: &str,
        seed: u64,
        phi0: Real,
        mu_p: Real,
        d: Dispersity,
        mat: &str,
    ) -> JobSpec {
        let t = &self.template;
        let j = &t.jet;
        let mut spec = JobSpec {
            name: None,
            seed,
            scene: SceneSpec::Jet(JetSpec {
                phi0,
                dispersity: d,
                grains: j.grains,
                r_jet: j.r_jet,
                r_tar: j.r_tar,
                spacing: j.spacing,
                exit_box: j.exit_box,
                test: JetTestSpec::default(),
            }),
            material: material_spec(&self.materials[mat], mu_p),
            wall: t.wall.clone(),
            integrator: t.integrator.clone(),
            run: t.run.clone(),
            output: t.output.clone(),
            health: t.health.clone(),
            measure: t.measure.clone(),
        };
        spec.name = Some(format!("{campaign}/{}", job_id(&spec)));
        spec
    }
}

fn material_spec(m: &NamedMaterial, mu_p: Real) -> MaterialSpec {
    MaterialSpec {
        kn: m.kn,
        eta_n: m.eta_n,
        tc: m.tc,
        e: m.e,
        mu_p,
        kt_over_kn: default_kt_ratio(),
        eta_t_over_eta_n: default_eta_t_ratio(),
    }
}
