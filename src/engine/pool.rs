//! The threads of one job's steps, and when the steps take them.

use crate::error::{Error, Result};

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
                    "environment variable {PARALLEL_MIN_ACTIVE_VAR} = `{v}` is not a whole \
                     number of grains; unset it (default {PARALLEL_MIN_ACTIVE}) or give e.g. 0 \
                     to use the threads at every step"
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
