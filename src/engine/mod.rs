//! Running jobs: the step loop with health checks, frames and progress.

pub mod cost;
pub mod job;
pub mod run;
pub mod signals;
