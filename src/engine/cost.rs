//! Cost estimates of jobs before they run.

use crate::scene::job::{JobSpec, SceneSpec};

/// Grain-steps per second of the frictionless reference job
/// (`campaigns/jobs/reference.toml`) on one core of the development machine,
/// as the job reports it at its end (the median of `benches/lammps.sh`,
/// README, Performance): the rate estimates of frictionless jobs use.
pub const GRAIN_STEPS_PER_SECOND_FRICTIONLESS: f64 = 1.9e8;

/// The same for its frictional twin (`reference-mu0.2.toml`): histories and
/// rotation cost about 80 % more.
pub const GRAIN_STEPS_PER_SECOND_FRICTIONAL: f64 = 1.06e8;

/// The size of a job.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JobCost {
    /// Grains at the start (jet and target).
    pub grains: usize,
    /// Steps.
    pub steps: u64,
    /// μp > 0: the frictional rate applies.
    pub frictional: bool,
}

impl JobCost {
    /// Estimate from the resolved job without building it.
    pub fn estimate(spec: &JobSpec) -> JobCost {
        let m = spec.material();
        let (tc, _) = m.tc_e();
        let dt = spec.integrator.dt_over_tc * tc;
        let (grains, t0) = match &spec.scene {
            SceneSpec::Jet(j) => {
                let walls = (2.0 * j.r_tar.unwrap_or(2.2 * j.r_jet)).round() as usize + 1;
                (j.grains + walls, -0.5)
            }
            SceneSpec::Grains(_) => (0, 0.0),
        };
        JobCost {
            grains,
            steps: ((spec.run.t_end - t0) / dt).round().max(0.0) as u64,
            frictional: m.mu_p > 0.0,
        }
    }

    /// Grain-steps (an upper bound: grains leave during the run).
    pub fn grain_steps(&self) -> f64 {
        self.grains as f64 * self.steps as f64
    }

    /// The measured rate that applies (grain-steps per second).
    pub fn rate(&self) -> f64 {
        if self.frictional {
            GRAIN_STEPS_PER_SECOND_FRICTIONAL
        } else {
            GRAIN_STEPS_PER_SECOND_FRICTIONLESS
        }
    }

    /// Estimated wall seconds on one core.
    pub fn seconds(&self) -> f64 {
        self.grain_steps() / self.rate()
    }
}

/// `1h 02m`, `3m 20s`, `12.3 s`.
pub fn human(seconds: f64) -> String {
    if seconds >= 3600.0 {
        let m = (seconds / 60.0).round() as u64;
        format!("{}h {:02}m", m / 60, m % 60)
    } else if seconds >= 60.0 {
        let s = seconds.round() as u64;
        format!("{}m {:02}s", s / 60, s % 60)
    } else {
        format!("{seconds:.1} s")
    }
}
