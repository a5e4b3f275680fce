//! A job file (TOML): one simulation, fully specified.
//!
//! Every section but `[scene]` has defaults, which are the source study's
//! choices (model.md). Unknown keys are refused.

use crate::dem::jet::{Dispersity, JetGeometry};
use crate::dem::material::Material;
use crate::dem::system::Scheme;
use crate::error::{Error, Result};
use crate::math::Real;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// Largest job file read (bytes): a job file is a few hundred bytes of settings.
pub const MAX_JOB_FILE: u64 = 1 << 20;

/// What a job file is, for the message refusing a larger one.
const JOB_FILE_LIMIT: &str = "a job file (a few hundred bytes of settings)";

/// One job: a scene, its material and how to run and record it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JobSpec {
    /// A name for logs and file metadata.
    #[serde(default)]
    pub name: Option<String>,
    /// Seed of the scene's random draws (lattice thinning, species).
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// What is simulated.
    pub scene: SceneSpec,
    /// Contact material.
    pub material: MaterialSpec,
    /// Springs of the target.
    #[serde(default)]
    pub wall: WallSpec,
    /// Time integration.
    #[serde(default)]
    pub integrator: IntegratorSpec,
    /// Duration.
    #[serde(default)]
    pub run: RunSpec,
    /// Frames.
    #[serde(default)]
    pub output: OutputSpec,
    /// Numerical-health bounds.
    #[serde(default)]
    pub health: HealthSpec,
    /// Measurement on the meshes near the target (jet scenes only); default
    /// the source's window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measure: Option<MeasureSpec>,
}

/// When the meshes near the target are sampled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MeasureSpec {
    /// Window `(start, end)` (d/u0): samples with `start ≤ t < end` enter the
    /// means; default `(0.6 T, T)` with `T` the earlier of `run.t_end` and the
    /// time the jet's tail reaches the target: the source's `(180, 300)` for
    /// its runs.
    #[serde(default)]
    pub window: Option<[Real; 2]>,
    /// Sampling interval (d/u0); the `Tg(t)` series of the centre mesh is
    /// sampled at the same times, from the impact on.
    #[serde(default = "default_sample_interval")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub interval: Real,
}

pub(crate) fn default_sample_interval() -> Real {
    0.5
}

impl Default for MeasureSpec {
    fn default() -> Self {
        MeasureSpec {
            window: None,
            interval: default_sample_interval(),
        }
    }
}

impl MeasureSpec {
    /// The window, with its default resolved for a run to `t_end` whose
    /// jet's tail reaches the target at `t_tail`.
    pub fn window(&self, t_end: Real, t_tail: Real) -> [Real; 2] {
        let t = t_end.min(t_tail);
        self.window.unwrap_or([0.6 * t, t])
    }
}

fn default_seed() -> u64 {
    1
}

/// The scene: the model's jet, or an explicit grain list.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum SceneSpec {
    /// The granular jet of model.md.
    Jet(JetSpec),
    /// Grains from a grain-list file (JSON Lines, see README).
    Grains(GrainListSpec),
}

/// The granular jet on the tethered target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JetSpec {
    /// `φ̃0 = φ0/φ_ini`, the fraction of lattice sites kept, in (0, 1].
    #[schemars(range(max = 1), extend("exclusiveMinimum" = 0))]
    pub phi0: Real,
    /// Bi- or mono-disperse grains.
    #[serde(default = "default_dispersity")]
    pub dispersity: Dispersity,
    /// Number of jet grains `N` kept.
    #[serde(default = "default_grains")]
    #[schemars(range(min = 1, max = crate::scene::MAX_GRAINS))]
    pub grains: usize,
    /// Jet half-width `R_jet` (d).
    #[serde(default = "default_r_jet")]
    #[schemars(range(min = 1))]
    pub r_jet: Real,
    /// Target half-width `R_tar` (d); default `2.2 R_jet`.
    #[serde(default)]
    pub r_tar: Option<Real>,
    /// Lattice spacing (d).
    #[serde(default = "default_spacing")]
    #[schemars(range(min = 1))]
    pub spacing: Real,
    /// Exit box; default `x < −20`, `|y| > 80`, `x >` back row `+ 5`.
    #[serde(default)]
    pub exit_box: Option<ExitBoxSpec>,
    /// Test-only switches of the target.
    #[serde(default)]
    pub test: JetTestSpec,
}

impl JetSpec {
    /// The jet's geometry: front row at `x = 1`, speed `u0 = 1`.
    pub fn geometry(&self) -> JetGeometry {
        JetGeometry {
            grains: self.grains,
            phi0_tilde: self.phi0,
            dispersity: self.dispersity,
            r_jet: self.r_jet,
            r_tar: self.r_tar(),
            spacing: self.spacing,
            front_x: 1.0,
            u0: 1.0,
        }
    }

    /// `R_tar`, resolved.
    pub fn r_tar(&self) -> Real {
        self.r_tar.unwrap_or(2.2 * self.r_jet)
    }
}

fn default_dispersity() -> Dispersity {
    Dispersity::Bi
}
pub(crate) fn default_grains() -> usize {
    8000
}
pub(crate) fn default_r_jet() -> Real {
    15.0
}
pub(crate) fn default_spacing() -> Real {
    1.1
}

/// Test-only switches of the jet scene's target.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct JetTestSpec {
    /// Tethers on.
    #[serde(default = "yes")]
    pub tethers: bool,
    /// Bonds on.
    #[serde(default = "yes")]
    pub bonds: bool,
}

impl Default for JetTestSpec {
    fn default() -> Self {
        JetTestSpec {
            tethers: true,
            bonds: true,
        }
    }
}

fn yes() -> bool {
    true
}

/// An exit box.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct ExitBoxSpec {
    /// Grains with `x` below are deleted.
    pub x_min: Real,
    /// Grains with `x` above are deleted.
    pub x_max: Real,
    /// Grains with `|y|` above are deleted.
    pub y_abs_max: Real,
}

/// A grain-list scene.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct GrainListSpec {
    /// The grain-list file, relative to the job file.
    pub file: PathBuf,
}

/// A material as `(kn, eta_n)` or as `(tc, e)`, plus friction.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Normal stiffness `kn` (m u0²/d²) (with `eta_n`).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub kn: Option<Real>,
    /// Normal dashpot `ηn` (m u0/d) (with `kn`).
    #[serde(default)]
    #[schemars(range(min = 0))]
    pub eta_n: Option<Real>,
    /// Binary-collision time `tc` (d/u0) of two unit-mass grains (with `e`).
    #[serde(default)]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub tc: Option<Real>,
    /// Normal restitution `e` (with `tc`).
    #[serde(default)]
    #[schemars(range(max = 1), extend("exclusiveMinimum" = 0))]
    pub e: Option<Real>,
    /// Grain friction `μp`; 0 is frictionless.
    #[serde(default)]
    #[schemars(range(min = 0))]
    pub mu_p: Real,
    /// `kt/kn`.
    #[serde(default = "default_kt_ratio")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub kt_over_kn: Real,
    /// `ηt/ηn`.
    #[serde(default = "default_eta_t_ratio")]
    #[schemars(range(min = 0))]
    pub eta_t_over_eta_n: Real,
}

pub(crate) fn default_kt_ratio() -> Real {
    0.2
}
pub(crate) fn default_eta_t_ratio() -> Real {
    0.5
}

/// The target's springs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct WallSpec {
    /// Tether and bond stiffness `kw` (m u0²/d²).
    #[serde(default = "default_kw")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub kw: Real,
    /// Tether and bond dashpot as a multiple of `ηn`.
    #[serde(default = "default_eta_w")]
    #[schemars(range(min = 0))]
    pub eta_w_over_eta_n: Real,
    /// The bonds' dashpot alone, as a multiple of `ηn`, where it should
    /// differ from `eta_w_over_eta_n` (not the model's: for comparisons,
    /// e.g. with a LAMMPS export, whose bonds have none). Left out of the
    /// serialised job when unset, so job ids do not change.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    #[schemars(range(min = 0))]
    pub eta_bond_over_eta_n: Option<Real>,
}

fn default_kw() -> Real {
    10.0
}
fn default_eta_w() -> Real {
    5.0
}

impl Default for WallSpec {
    fn default() -> Self {
        WallSpec {
            kw: default_kw(),
            eta_w_over_eta_n: default_eta_w(),
            eta_bond_over_eta_n: None,
        }
    }
}

impl WallSpec {
    /// The bonds' dashpot as a multiple of `ηn`: `eta_bond_over_eta_n`
    /// where set, else the tethers' `eta_w_over_eta_n`.
    pub fn bond_eta_over_eta_n(&self) -> Real {
        self.eta_bond_over_eta_n.unwrap_or(self.eta_w_over_eta_n)
    }
}

/// Time integration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct IntegratorSpec {
    /// `ab2` (the source's) or `velocity-verlet`.
    #[serde(default = "default_scheme")]
    pub scheme: Scheme,
    /// `Δt/tc`; at most [`MAX_DT_OVER_TC`] unless
    /// `allow_dt_over_tc_above_bound` is set.
    #[serde(default = "default_dt_ratio")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub dt_over_tc: Real,
    /// Neighbour-list skin (d). Below the lattice gap (0.1 d) the free jet has no listed pairs.
    #[serde(default = "default_skin")]
    #[schemars(range(min = 0))]
    pub skin: Real,
    /// Accept `dt_over_tc` above [`MAX_DT_OVER_TC`] (for stability studies):
    /// the numerical-health checks then stop a run that goes wrong. Left out
    /// of the serialised job when false, so job ids do not change.
    #[serde(default, skip_serializing_if = "is_false")]
    pub allow_dt_over_tc_above_bound: bool,
}

fn is_false(b: &bool) -> bool {
    !*b
}

fn default_scheme() -> Scheme {
    Scheme::Ab2
}
fn default_dt_ratio() -> Real {
    0.02
}
fn default_skin() -> Real {
    0.08
}

impl Default for IntegratorSpec {
    fn default() -> Self {
        IntegratorSpec {
            scheme: default_scheme(),
            dt_over_tc: default_dt_ratio(),
            skin: default_skin(),
            allow_dt_over_tc_above_bound: false,
        }
    }
}

/// Duration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct RunSpec {
    /// End time (d/u0) (for the jet: after the impact, `t = 0`).
    #[serde(default = "default_t_end")]
    pub t_end: Real,
}

fn default_t_end() -> Real {
    300.0
}

impl Default for RunSpec {
    fn default() -> Self {
        RunSpec {
            t_end: default_t_end(),
        }
    }
}

/// Storage precision of frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum PrecisionSpec {
    /// 32-bit floats.
    F32,
    /// 64-bit floats.
    F64,
}

/// Frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct OutputSpec {
    /// Time between frames (d/u0); frames at `t = 0, Δ, 2Δ, …` and at the start.
    #[serde(default = "default_frame_interval")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub frame_interval: Real,
    /// Precision of positions and velocities.
    #[serde(default = "default_precision")]
    pub precision: PrecisionSpec,
    /// Deflate level 1–4.
    #[serde(default = "default_deflate")]
    #[schemars(range(min = 1, max = 4))]
    pub deflate: u8,
    /// Simulated time between checkpoints (d/u0); signals add one at once.
    #[serde(default = "default_checkpoint_interval")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub checkpoint_interval: Real,
}

fn default_checkpoint_interval() -> Real {
    20.0
}

fn default_frame_interval() -> Real {
    10.0
}
fn default_precision() -> PrecisionSpec {
    PrecisionSpec::F32
}
fn default_deflate() -> u8 {
    2
}

impl Default for OutputSpec {
    fn default() -> Self {
        OutputSpec {
            frame_interval: default_frame_interval(),
            precision: default_precision(),
            deflate: default_deflate(),
            checkpoint_interval: default_checkpoint_interval(),
        }
    }
}

/// Bounds of numerical health.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct HealthSpec {
    /// Largest overlap allowed, as a fraction of the smaller diameter of the pair.
    #[serde(default = "default_max_overlap")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub max_overlap: Real,
    /// Largest relative growth of the total mechanical energy (plus what exits
    /// carried away) over its initial value, in a dissipative scene.
    #[serde(default = "default_energy_growth")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub energy_growth: Real,
    /// Time between energy checks (d/u0).
    #[serde(default = "default_check_interval")]
    #[schemars(extend("exclusiveMinimum" = 0))]
    pub check_interval: Real,
}

fn default_max_overlap() -> Real {
    0.2
}
fn default_energy_growth() -> Real {
    0.01
}
fn default_check_interval() -> Real {
    1.0
}

impl Default for HealthSpec {
    fn default() -> Self {
        HealthSpec {
            max_overlap: default_max_overlap(),
            energy_growth: default_energy_growth(),
            check_interval: default_check_interval(),
        }
    }
}

impl MaterialSpec {
    /// Resolve to a [`Material`]: exactly one of the pairs `(kn, eta_n)` and `(tc, e)`.
    pub fn resolve(&self) -> std::result::Result<Material, String> {
        let pos = |name: &str, v: Real| -> std::result::Result<(), String> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!(
                    "field `material.{name}` = {v} must be a finite number > 0"
                ))
            }
        };
        let mut m = match (self.kn, self.eta_n, self.tc, self.e) {
            (Some(kn), Some(eta), None, None) => {
                pos("kn", kn)?;
                if !(eta.is_finite() && eta >= 0.0) {
                    return Err(format!("field `material.eta_n` = {eta} must be finite and >= 0"));
                }
                Material::from_kn_eta(kn, eta, self.mu_p)
            }
            (None, None, Some(tc), Some(e)) => {
                pos("tc", tc)?;
                if !(e > 0.0 && e <= 1.0) {
                    return Err(format!(
                        "field `material.e` = {e} is outside (0, 1]: restitution is a fraction of the normal speed kept"
                    ));
                }
                Material::from_tc_e(tc, e, self.mu_p)
            }
            _ => {
                return Err("give the material either as `kn` and `eta_n`, or as `tc` and `e` (exactly one pair)".into())
            }
        };
        if !(self.mu_p.is_finite() && self.mu_p >= 0.0) {
            return Err(format!(
                "field `material.mu_p` = {} must be finite and >= 0",
                self.mu_p
            ));
        }
        pos("kt_over_kn", self.kt_over_kn)?;
        if !(self.eta_t_over_eta_n.is_finite() && self.eta_t_over_eta_n >= 0.0) {
            return Err("field `material.eta_t_over_eta_n` must be finite and >= 0".into());
        }
        m.kt = self.kt_over_kn * m.kn;
        m.eta_t = self.eta_t_over_eta_n * m.eta_n;
        let (tc, _) = m.tc_e();
        if !tc.is_finite() {
            return Err(format!(
                "material kn = {}, eta_n = {} is overdamped (no binary collision time); lower eta_n",
                m.kn, m.eta_n
            ));
        }
        Ok(m)
    }
}

/// Largest `Δt/tc` accepted without `integrator.allow_dt_over_tc_above_bound`.
///
/// Above it a contact is resolved by fewer than 10 steps, the restitution
/// error (first order, `ηn Δt/M = 2 ln(1/e) Δt/tc`) passes 5 % at `e = 0.75`,
/// and on the reference scene AB2 leaves the bounds of numerical health
/// (`results/bench/dt_sweep.md`). The source runs at 0.02.
pub const MAX_DT_OVER_TC: Real = 0.1;

impl JobSpec {
    /// Read and validate a job file. Nothing is written.
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = super::input::read_limited(path, MAX_JOB_FILE, JOB_FILE_LIMIT)?;
        Self::parse(path, &bytes)
    }

    /// Parse and validate the bytes of a job file; `path` names it in errors
    /// (and nothing is read from or written to it).
    pub fn parse(path: &Path, bytes: &[u8]) -> Result<Self> {
        let text = super::input::utf8_text(path, bytes)?;
        let spec: JobSpec = super::parse_toml(path, text)?;
        spec.validate().map_err(|m| {
            // The message names the field as `field `a.b``: find its line.
            let at = m
                .split_once("field `")
                .and_then(|(_, rest)| rest.split_once('`'))
                .and_then(|(f, _)| super::input::locate(text, f));
            Error::input(path, at, m)
        })?;
        Ok(spec)
    }

    /// Cross-field checks that serde cannot express.
    pub fn validate(&self) -> std::result::Result<(), String> {
        self.material.resolve()?;
        let fin_pos = |name: &str, v: Real| -> std::result::Result<(), String> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(format!("field `{name}` = {v} must be a finite number > 0"))
            }
        };
        let i = &self.integrator;
        fin_pos("integrator.dt_over_tc", i.dt_over_tc)?;
        if i.dt_over_tc > MAX_DT_OVER_TC && !i.allow_dt_over_tc_above_bound {
            let (_, e) = self.material().tc_e();
            return Err(format!(
                "field `integrator.dt_over_tc` = {} is above the bound {MAX_DT_OVER_TC}: a contact would be resolved by {:.1} steps (fewer than {}), the restitution error ~ eta_n dt/M would be {:.1} % (at e = {e:.3}), and the integrator becomes inaccurate or unstable; use 0.02 (the source's value), or set `integrator.allow_dt_over_tc_above_bound = true` to run it anyway (the numerical-health checks then stop a run that goes wrong)",
                i.dt_over_tc,
                1.0 / i.dt_over_tc,
                (1.0 / MAX_DT_OVER_TC).round() as u32,
                100.0 * 2.0 * (1.0 / e).ln() * i.dt_over_tc,
            ));
        }
        if !(i.skin.is_finite() && i.skin >= 0.0) {
            return Err(format!(
                "field `integrator.skin` = {} must be finite and >= 0",
                i.skin
            ));
        }
        fin_pos("output.frame_interval", self.output.frame_interval)?;
        fin_pos(
            "output.checkpoint_interval",
            self.output.checkpoint_interval,
        )?;
        if !(1..=4).contains(&self.output.deflate) {
            return Err(format!(
                "field `output.deflate` = {} must be 1 to 4",
                self.output.deflate
            ));
        }
        fin_pos("health.max_overlap", self.health.max_overlap)?;
        fin_pos("health.energy_growth", self.health.energy_growth)?;
        fin_pos("health.check_interval", self.health.check_interval)?;
        fin_pos("wall.kw", self.wall.kw)?;
        let dashpots = [
            ("eta_w_over_eta_n", Some(self.wall.eta_w_over_eta_n)),
            ("eta_bond_over_eta_n", self.wall.eta_bond_over_eta_n),
        ];
        for (name, v) in dashpots {
            if let Some(v) = v.filter(|v| !(v.is_finite() && *v >= 0.0)) {
                return Err(format!("field `wall.{name}` = {v} must be finite and >= 0"));
            }
        }
        if !self.run.t_end.is_finite() {
            return Err("field `run.t_end` must be finite".into());
        }
        if let SceneSpec::Jet(j) = &self.scene {
            if !(j.phi0 > 0.0 && j.phi0 <= 1.0) {
                return Err(format!(
                    "field `scene.jet.phi0` = {} is outside (0, 1]: it is the fraction of lattice sites kept (the source uses 0.3 to 0.9)",
                    j.phi0
                ));
            }
            if j.grains == 0 {
                return Err("field `scene.jet.grains` must be at least 1".into());
            }
            if j.grains > crate::scene::MAX_GRAINS {
                return Err(format!(
                    "field `scene.jet.grains` = {} is more than {}, the most grains a scene may hold",
                    j.grains,
                    crate::scene::MAX_GRAINS
                ));
            }
            fin_pos("scene.jet.r_jet", j.r_jet)?;
            if j.r_jet < 1.0 {
                return Err(format!(
                    "field `scene.jet.r_jet` = {} must be at least 1 (one grain wide)",
                    j.r_jet
                ));
            }
            if j.spacing < 1.0 || !j.spacing.is_finite() {
                return Err(format!(
                    "field `scene.jet.spacing` = {} must be at least 1 d, or lattice grains would overlap",
                    j.spacing
                ));
            }
            if let Some(r) = j.r_tar {
                fin_pos("scene.jet.r_tar", r)?;
            }
            if self.run.t_end <= 0.0 {
                return Err(format!(
                    "field `run.t_end` = {} must be after the impact (t = 0)",
                    self.run.t_end
                ));
            }
            self.validate_measure(j)?;
        } else if self.measure.is_some() {
            return Err(
                "section `measure` applies to jet scenes only (the meshes sit on the jet's target); remove it"
                    .into(),
            );
        }
        Ok(())
    }

    /// The measurement window and interval of a jet scene.
    fn validate_measure(&self, j: &JetSpec) -> std::result::Result<(), String> {
        let m = self.measure.clone().unwrap_or_default();
        let t_end = self.run.t_end;
        if !(m.interval.is_finite() && m.interval > 0.0) {
            return Err(format!(
                "field `measure.interval` = {} must be a finite number > 0",
                m.interval
            ));
        }
        let tail = j.geometry().t_tail();
        let [a, b] = m.window(t_end, tail);
        if !(a.is_finite() && b.is_finite() && a >= 0.0 && a < b) {
            return Err(format!(
                "field `measure.window` = [{a}, {b}] must be two finite times with 0 <= start < end (d/u0, from the impact)"
            ));
        }
        if b > t_end {
            return Err(format!(
                "field `measure.window` ends at {b}, after the run's end (run.t_end = {t_end}); end it at or before {t_end}"
            ));
        }
        if b > tail {
            return Err(format!(
                "field `measure.window` ends at {b}, after the jet's tail reaches the target (t = {tail:.1} at phi0 = {}), when the flow is no longer fed; end it before {tail:.1} or use more grains",
                j.phi0
            ));
        }
        if m.interval > b - a {
            return Err(format!(
                "field `measure.interval` = {} is longer than the window ({a} to {b}): no sample would be taken",
                m.interval
            ));
        }
        Ok(())
    }

    /// The measurement of a jet scene, resolved (`None` for grain lists).
    pub fn measurement(&self) -> Option<crate::measure::Measurement> {
        let SceneSpec::Jet(j) = &self.scene else {
            return None;
        };
        let m = self.measure.clone().unwrap_or_default();
        let [a, b] = m.window(self.run.t_end, j.geometry().t_tail());
        Some(crate::measure::Measurement::new(
            crate::measure::MeshGeometry::new(j.r_tar()),
            a,
            b,
            m.interval,
        ))
    }

    /// The resolved material (the spec is validated).
    pub fn material(&self) -> Material {
        self.material.resolve().expect("validated job")
    }
}

#[cfg(test)]
mod tests;
