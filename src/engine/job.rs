//! One job from start to finish: build the scene, step it with health
//! checks, stream frames to HDF5 through the writer thread, report.

use crate::dem::system::System;
use crate::engine::run::{run_in_dir, Outcome, RunContext};
use crate::error::{Error, Result};
use crate::math::Real;
use crate::scene::build::Scene;
use crate::scene::job::{JobSpec, PrecisionSpec, SceneSpec};
use crate::store::h5md::{FileMeta, Frame, GroupFrame, GroupLayout, Precision, Table};
use indicatif::{ProgressBar, ProgressStyle};
use std::path::Path;
use std::time::Instant;

/// How a job reports while it runs.
#[derive(Clone, Copy, Debug, Default)]
pub struct RunOptions {
    /// No progress bar and no summary lines.
    pub quiet: bool,
    /// Threads the job's steps run on (0 or 1: serially); the products do
    /// not depend on it.
    pub threads: usize,
    /// Wall-clock seconds between checkpoints besides the scheduled ones
    /// (`None`: scheduled only).
    pub checkpoint_every: Option<std::time::Duration>,
}

/// Active grains from which a job's steps run on its threads, unless the
/// environment variable [`PARALLEL_MIN_ACTIVE_VAR`] says otherwise. A
/// threaded step meets its threads twice; with few active grains that costs
/// more than the second thread saves (README, "Performance": with threads at
/// every step, the reference job, about 1 000 active grains, runs slower on
/// two threads than on one, a 128 000-grain jet with 5 800 active grains on
/// average 1.1 times faster, a 512 000-grain jet with 12 000 about 1.35
/// times). The bits are the same either way.
pub const PARALLEL_MIN_ACTIVE: usize = 5_000;

/// The environment variable that overrides [`PARALLEL_MIN_ACTIVE`] (`0`:
/// always use the threads).
pub const PARALLEL_MIN_ACTIVE_VAR: &str = "GRANJET_PARALLEL_MIN_ACTIVE";

/// The threads of one job's steps.
pub struct JobPool {
    /// The threads.
    pub pool: rayon::ThreadPool,
    /// Steps run on them while at least this many grains are active, on the
    /// calling thread otherwise.
    pub min_active: usize,
}

impl JobPool {
    /// The pool to run the next steps of `sys` on: `None` (serially) while
    /// fewer than [`JobPool::min_active`] grains are active.
    pub fn for_system<'a>(
        pool: Option<&'a JobPool>,
        sys: &crate::dem::system::System,
    ) -> Option<&'a rayon::ThreadPool> {
        pool.filter(|p| sys.active_grains() >= p.min_active)
            .map(|p| &p.pool)
    }
}

/// [`PARALLEL_MIN_ACTIVE`], or the value of [`PARALLEL_MIN_ACTIVE_VAR`] when
/// it is set (an error, naming it, when that is not a whole number).
pub fn parallel_min_active() -> Result<usize> {
    match std::env::var(PARALLEL_MIN_ACTIVE_VAR) {
        Err(std::env::VarError::NotPresent) => Ok(PARALLEL_MIN_ACTIVE),
        Ok(v) => v
            .trim()
            .parse()
            .map_err(|e: std::num::ParseIntError| Error::Threads {
                message: format!(
                "environment variable {PARALLEL_MIN_ACTIVE_VAR} = `{v}` is not a whole number of \
                 grains; unset it (default {PARALLEL_MIN_ACTIVE}) or give e.g. 0 to use the \
                 threads at every step"
            ),
                source: e.into(),
            }),
        Err(e) => Err(Error::Threads {
            message: format!("environment variable {PARALLEL_MIN_ACTIVE_VAR}: {e}; unset it"),
            source: e.into(),
        }),
    }
}

/// A pool of `threads` threads for one job's steps, or `None` for a serial run.
pub fn job_pool(threads: usize) -> Result<Option<JobPool>> {
    if threads <= 1 {
        return Ok(None);
    }
    let min_active = parallel_min_active()?;
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .thread_name(|k| format!("granjet-step-{k}"))
        .build()
        .map_err(|e| Error::Threads {
            message: format!("cannot start {threads} threads for a job: {e}"),
            source: e.into(),
        })?;
    Ok(Some(JobPool { pool, min_active }))
}

/// Where frames fall: step 0 and the steps nearest to `t = 0, Δ, 2Δ, …`.
pub fn frame_steps(t0: Real, dt: Real, interval: Real, steps: u64) -> Vec<u64> {
    let mut out = vec![0u64];
    let mut k = (t0 / interval).ceil().max(0.0) as u64;
    loop {
        let s = ((k as Real * interval - t0) / dt).round();
        if s > steps as Real {
            break;
        }
        let s = s as u64;
        if s > *out.last().unwrap() {
            out.push(s);
        }
        k += 1;
    }
    out
}

/// Describe the material both ways, as the job prints it.
pub fn material_line(spec: &JobSpec) -> String {
    let m = spec.material();
    let (tc, e) = m.tc_e();
    let given = if spec.material.tc.is_some() {
        "given tc, e"
    } else {
        "given kn, eta_n"
    };
    format!(
        "material ({given}): kn = {:.6} m u0^2/d^2, eta_n = {:.6} m u0/d  <=>  tc = {:.6} d/u0, e = {:.6} (two grains of mass m); kt = {:.4}, eta_t = {:.4}, mu_p = {}",
        m.kn, m.eta_n, tc, e, m.kt, m.eta_t, m.mu_p
    )
}

/// Run the job of `job_path` in `out` (resuming from a checkpoint there if
/// one exists), writing `out/frames.h5` and `out/telemetry.mcap`. Nothing is
/// written if the job file is refused.
pub fn run_job(job_path: &Path, out: &Path, opts: RunOptions) -> Result<Outcome> {
    let spec = JobSpec::load(job_path)?;
    let scene = Scene::build(&spec, job_path)?;
    let say = |s: String| {
        if !opts.quiet {
            eprintln!("{s}");
        }
    };
    describe(&spec, &scene, &say);
    let pool = job_pool(opts.threads)?;
    std::fs::create_dir_all(out).map_err(Error::io(out))?;
    let steps = scene.steps;
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(steps);
        b.set_style(
            ProgressStyle::with_template(
                "{spinner} [{elapsed_precise}] {wide_bar} {msg} {per_sec} ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        b
    };
    let dt = scene.system.dt;
    let t0 = scene.system.t0;
    let progress = |_: &str, step: u64, _: u64| {
        bar.set_position(step);
        bar.set_message(format!("t = {:.2}", t0 + step as Real * dt));
    };
    let stop = crate::engine::signals::install();
    let id = crate::campaign::id::job_id(&spec);
    let ctx = RunContext {
        dir: out,
        id: &id,
        stop,
        progress: &progress,
        pool: pool.as_ref(),
        checkpoint_every: opts.checkpoint_every,
    };
    let started = Instant::now();
    let outcome = run_in_dir(&spec, &scene, &ctx);
    bar.finish_and_clear();
    let outcome = outcome.map_err(|e| match e {
        Error::Storage(mut f) => {
            f.rerun = Some(format!(
                "granjet job {} --out {}",
                job_path.display(),
                out.display()
            ));
            Error::Storage(f)
        }
        e => e,
    })?;
    let wall = started.elapsed().as_secs_f64();
    match &outcome {
        Outcome::Done(Some(r)) => {
            let line = format!(
                "done: {} steps in {:.2} s ({:.0} steps/s, {:.3e} grain-steps/s); {} frames; {} grains left the box, {} remain; largest overlap {:.3} % of the smaller diameter (grains {} and {}, step {})",
                r.steps,
                wall,
                r.steps as f64 / wall,
                r.grain_steps as f64 / wall,
                r.frames,
                r.exits,
                r.grains_left,
                100.0 * r.max_overlap.ratio,
                label(&scene.labels, r.max_overlap.ids[0]),
                label(&scene.labels, r.max_overlap.ids[1]),
                r.max_overlap.step
            );
            let line = match r.dem_cpu {
                Some(dem) => format!(
                    "{line}; CPU: DEM core {dem:.2} s, in-job measurement {:.2} s",
                    r.measure_cpu
                ),
                None => line,
            };
            crate::engine::run::log(out, &line);
            say(line);
        }
        Outcome::Done(None) => say(format!(
            "{} is already complete (DONE present)",
            out.display()
        )),
        Outcome::Interrupted { step } => {
            say(format!("interrupted: checkpoint written at step {step}"))
        }
    }
    Ok(outcome)
}

/// Print what the job is: the material both ways, the step, the jet.
fn describe(spec: &JobSpec, scene: &Scene, say: &dyn Fn(String)) {
    let sys = &scene.system;
    say(material_line(spec));
    say(format!(
        "time step: dt = {:.6} d/u0 (dt/tc = {}), {} steps, t = {:.3} .. {}, integrator {:?}",
        sys.dt, spec.integrator.dt_over_tc, scene.steps, sys.t0, spec.run.t_end, sys.scheme
    ));
    if let Some(j) = scene.jet {
        say(format!(
            "jet: {} grains kept of {} lattice sites; phi_ini = {:.4} (full lattice), phi0 = phi0_tilde * phi_ini = {:.4}; tail reaches the target at t = {:.1}",
            scene.groups[0].ids.len(),
            j.sites,
            j.phi_ini,
            phi0_tilde(spec) * j.phi_ini,
            j.t_tail
        ));
        if spec.run.t_end > j.t_tail {
            say(format!(
                "warning: run.t_end = {} is after the jet's tail reaches the target (t = {:.1}); the flow is no longer fed",
                spec.run.t_end, j.t_tail
            ));
        }
    }
}

fn phi0_tilde(spec: &JobSpec) -> Real {
    match &spec.scene {
        SceneSpec::Jet(j) => j.phi0,
        SceneSpec::Grains(_) => 1.0,
    }
}

fn label(labels: &[i64], id: u32) -> String {
    if id == u32::MAX {
        "plane".into()
    } else {
        labels[id as usize].to_string()
    }
}

/// The numerical-health checks after a chunk of steps, with the mechanical
/// energy `energy` when it is to be checked; an error stops the job before
/// anything of this state is written.
pub(crate) fn health(
    spec: &JobSpec,
    sys: &mut System,
    energy: Option<Real>,
    e_ref: Real,
) -> Result<()> {
    // A step too long for the contact makes the integrator unstable; grains
    // too soft for the flow overlap too far at any step (a shorter `tc` at
    // the same `dt_over_tc` keeps the integrator where it was).
    let unstable =
        "lower integrator.dt_over_tc (0.02 is the source's): the step is too long for the contact";
    let overlap = "stiffen the grains (a shorter material.tc) if they are too soft for the flow, \
                   or lower integrator.dt_over_tc (0.02 is the source's) if the step is too long; \
                   health.max_overlap sets the bound";
    if let Some(step) = sys.monitor.non_finite_step {
        let g = &sys.grains;
        let bad: Vec<u32> = (0..g.len())
            .filter(|&k| !(g.pos[k].is_finite() && g.vel[k].is_finite() && g.omega[k].is_finite()))
            .map(|k| g.id[k])
            .take(10)
            .collect();
        return Err(Error::Health {
            step,
            time: sys.t0 + step as Real * sys.dt,
            quantity: "a position or velocity".into(),
            value: f64::NAN,
            bound: f64::MAX,
            grains: bad,
            hint: unstable.into(),
        });
    }
    let w = sys.monitor.take_window();
    if w.ratio > spec.health.max_overlap {
        return Err(Error::Health {
            step: w.step,
            time: sys.t0 + w.step as Real * sys.dt,
            quantity: "overlap / smaller diameter".into(),
            value: w.ratio,
            bound: spec.health.max_overlap,
            grains: w.ids.into_iter().filter(|&i| i != u32::MAX).collect(),
            hint: overlap.into(),
        });
    }
    if let Some(e) = energy {
        let e = e + sys.energy_exited;
        let bound = spec.health.energy_growth * e_ref.abs().max(Real::MIN_POSITIVE);
        if e - e_ref > bound {
            return Err(Error::Health {
                step: sys.step,
                time: sys.time(),
                quantity: "growth of the mechanical energy (with what left at the exits)".into(),
                value: e - e_ref,
                bound,
                grains: Vec::new(),
                hint: unstable.into(),
            });
        }
    }
    Ok(())
}

pub(crate) fn layouts(scene: &Scene) -> Vec<GroupLayout> {
    let fric = scene.system.frictional();
    scene
        .groups
        .iter()
        .map(|g| GroupLayout {
            name: g.name.to_string(),
            slots: g.ids.len(),
            species: g
                .ids
                .iter()
                .map(|&id| scene.species[id as usize] as i32)
                .collect(),
            diameter: g
                .ids
                .iter()
                .map(|&id| scene.diameter[id as usize])
                .collect(),
            mass: g.ids.iter().map(|&id| scene.mass[id as usize]).collect(),
            extra: if fric && g.kind == crate::dem::grains::Kind::Jet {
                vec!["angular_velocity".into()]
            } else {
                Vec::new()
            },
        })
        .collect()
}

pub(crate) fn frame(sys: &System, groups: &[crate::scene::build::Group], labels: &[i64]) -> Frame {
    let g = &sys.grains;
    let n_ids = labels.len();
    // (group, slot) of each stable id.
    let mut where_: Vec<(u16, u32)> = vec![(u16::MAX, 0); n_ids];
    let mut out: Vec<GroupFrame> = Vec::with_capacity(groups.len());
    for (gi, grp) in groups.iter().enumerate() {
        for (s, &id) in grp.ids.iter().enumerate() {
            where_[id as usize] = (gi as u16, s as u32);
        }
        let slots = grp.ids.len();
        let extra = if sys.frictional() && grp.kind == crate::dem::grains::Kind::Jet {
            vec![vec![f64::NAN; slots]]
        } else {
            Vec::new()
        };
        out.push(GroupFrame {
            id: vec![-1; slots],
            position: vec![[f64::NAN; 2]; slots],
            velocity: vec![[f64::NAN; 2]; slots],
            extra,
        });
    }
    for k in 0..g.len() {
        let id = g.id[k] as usize;
        let (gi, s) = where_[id];
        let f = &mut out[gi as usize];
        let s = s as usize;
        f.id[s] = labels[id];
        f.position[s] = [g.pos[k].x, g.pos[k].y];
        f.velocity[s] = [g.vel[k].x, g.vel[k].y];
        if let Some(w) = f.extra.first_mut() {
            w[s] = g.omega[k];
        }
    }
    Frame {
        step: sys.step as i64,
        time: sys.time(),
        groups: out,
    }
}

pub(crate) fn exit_table(sys: &System, labels: &[i64]) -> Table {
    Table {
        name: "exits".into(),
        columns: ["id", "time", "x", "y", "vx", "vy", "ejecta_angle"]
            .map(String::from)
            .to_vec(),
        rows: sys
            .exits
            .iter()
            .map(|e| {
                vec![
                    labels[e.id as usize] as f64,
                    e.time,
                    e.pos.x,
                    e.pos.y,
                    e.vel.x,
                    e.vel.y,
                    e.ejecta_angle(),
                ]
            })
            .collect(),
    }
}

pub(crate) fn file_meta(spec: &JobSpec, scene: &Scene) -> FileMeta {
    let m = spec.material();
    let (tc, e) = m.tc_e();
    let mut p = serde_json::json!({
        "job": spec,
        "seed": spec.seed,
        "physics_version": crate::PHYSICS_VERSION,
        "engine_version": crate::build_info::ENGINE_VERSION,
        "rustc_version": crate::build_info::RUSTC_VERSION,
        "cargo_lock_hash": crate::build_info::CARGO_LOCK_HASH,
        "kn": m.kn,
        "eta_n": m.eta_n,
        "kt": m.kt,
        "eta_t": m.eta_t,
        "mu_p": m.mu_p,
        "tc": tc,
        "e": e,
        "dt": scene.system.dt,
        "t0": scene.system.t0,
        "steps": scene.steps,
    });
    if let Some(j) = scene.jet {
        p["lattice_sites"] = j.sites.into();
        p["phi_ini"] = j.phi_ini.into();
        p["t_tail"] = j.t_tail.into();
    }
    FileMeta {
        author: "granjet".into(),
        creator: "granjet".into(),
        creator_version: crate::build_info::ENGINE_VERSION.into(),
        parameters: p,
        precision: match spec.output.precision {
            PrecisionSpec::F32 => Precision::F32,
            PrecisionSpec::F64 => Precision::F64,
        },
        deflate_level: spec.output.deflate,
        flush_each_frame: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_at_start_and_multiples() {
        // t0 = −0.5, dt = 0.002: steps of t = 0, 10, 20 are 250, 5250, 10250.
        let f = frame_steps(-0.5, 0.002, 10.0, 10250);
        assert_eq!(f, vec![0, 250, 5250, 10250]);
        assert_eq!(frame_steps(0.0, 0.1, 1.0, 25), vec![0, 10, 20]);
    }
}
