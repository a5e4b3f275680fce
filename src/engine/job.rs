//! One job from start to finish: build the scene, step it with health
//! checks, stream frames to HDF5 through the writer thread, report.

use crate::engine::jobdir::log;
use crate::engine::pool::job_pool;
use crate::engine::run::{run_in_dir, Outcome, RunContext};
use crate::error::{Error, Result};
use crate::math::Real;
use crate::scene::build::Scene;
use crate::scene::job::{JobSpec, SceneSpec};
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
                "{spinner} [{elapsed_precise}] {wide_bar} {msg} {rate} ETA {eta}",
            )
            .expect("valid template")
            .with_key(
                "rate",
                |s: &indicatif::ProgressState, w: &mut dyn std::fmt::Write| {
                    let _ = write!(w, "{} steps/s", grouped(s.per_sec()));
                },
            )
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
            log(out, &line);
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

/// A rate as a whole number with its thousands apart: `35 083`.
fn grouped(x: f64) -> String {
    if !x.is_finite() || x < 0.0 {
        return "-".into();
    }
    let digits = format!("{:.0}", x);
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (k, c) in digits.chars().enumerate() {
        if k > 0 && (digits.len() - k) % 3 == 0 {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::grouped;

    #[test]
    fn rates_are_whole_numbers_with_their_thousands_apart() {
        assert_eq!(grouped(35_083.375_2), "35 083");
        assert_eq!(grouped(999.6), "1 000");
        assert_eq!(grouped(7.0), "7");
        assert_eq!(grouped(1_234_567.0), "1 234 567");
        assert_eq!(grouped(f64::NAN), "-");
    }
}
