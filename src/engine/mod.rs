//! Running jobs: the step loop with health checks, frames and progress.

pub mod job;
