//! Running jobs: the step loop with health checks, frames and progress.

pub mod archived;
pub mod campaign;
pub mod cost;
pub mod frame;
pub mod health;
pub mod job;
pub mod jobdir;
pub mod lock;
pub mod pool;
pub mod run;
pub mod signals;
pub mod slurm;
pub mod state;
pub mod status;
