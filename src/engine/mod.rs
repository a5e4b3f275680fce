//! Running jobs: the step loop with health checks, frames and progress.

pub mod campaign;
pub mod cost;
pub mod job;
pub mod lock;
pub mod run;
pub mod signals;
pub mod slurm;
pub mod status;
