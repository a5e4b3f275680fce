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

/// The two-thread speed-up of a whole job, and the grains at the start from
/// which it applies, as measured on the 512 529-grain jet (`benches/threads_job.sh`:
/// frames, telemetry, checkpoints and the in-job measurement as a job runs them):
/// 1.23× for 40 d/u0 after the impact (`campaigns/jobs/wide.toml`,
/// `results/bench/threads_job.md`) and 1.44× for 120 (`wide-long.toml`,
/// `results/bench/threads_job_long.md`), as the pile grows. The estimate takes
/// the shorter job's, rounded down: it errs on the slow side. Smaller jobs get
/// none: the DEM core alone gains 1.08× at 128 000 grains (the scaling bench),
/// and a whole job less than its DEM core. More than two threads were not
/// measured: they count as two.
pub const THREAD_SPEEDUP: (usize, f64) = (512_000, 1.2);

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

    /// The speed-up of `threads` threads (a core each) over one
    /// ([`THREAD_SPEEDUP`]).
    pub fn speedup(&self, threads: usize) -> f64 {
        let (grains, speedup) = THREAD_SPEEDUP;
        if threads >= 2 && self.grains >= grains {
            speedup
        } else {
            1.0
        }
    }

    /// Estimated wall seconds on `threads` threads, a core each.
    pub fn seconds_on(&self, threads: usize) -> f64 {
        self.seconds() / self.speedup(threads)
    }
}

/// Wall seconds to run jobs of `seconds` each, in this order, `jobs` at a
/// time, each started when a worker is free (as `granjet run` hands them
/// out, a core per thread).
pub fn makespan(seconds: impl IntoIterator<Item = f64>, jobs: usize) -> f64 {
    let mut free = vec![0.0_f64; jobs.max(1)];
    for s in seconds {
        let k = (0..free.len())
            .min_by(|&a, &b| free[a].total_cmp(&free[b]))
            .expect("at least one worker");
        free[k] += s;
    }
    free.into_iter().fold(0.0, f64::max)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn makespan_hands_each_job_to_the_first_free_worker() {
        // One worker: the sum.
        assert_eq!(makespan([3.0, 1.0, 2.0], 1), 6.0);
        // Two: 3 | 1 then 2 on the worker free at 1 -> 3 and 3.
        assert_eq!(makespan([3.0, 1.0, 2.0], 2), 3.0);
        // In order, not sorted: 1 | 1, then 4 on one of them -> 5.
        assert_eq!(makespan([1.0, 1.0, 4.0], 2), 5.0);
        // More workers than jobs: the longest job.
        assert_eq!(makespan([2.0, 5.0], 8), 5.0);
        assert_eq!(makespan([], 2), 0.0);
    }

    #[test]
    fn threads_speed_up_only_the_measured_sizes() {
        let job = |grains| JobCost {
            grains,
            steps: 1000,
            frictional: false,
        };
        assert_eq!(job(8067).speedup(2), 1.0);
        assert_eq!(job(511_999).speedup(2), 1.0);
        assert_eq!(job(512_529).speedup(2), 1.2);
        assert_eq!(job(600_000).speedup(4), 1.2);
        assert_eq!(job(600_000).speedup(1), 1.0);
        let j = job(512_529);
        assert!((j.seconds_on(2) * 1.2 - j.seconds()).abs() < 1e-9 * j.seconds());
    }
}
