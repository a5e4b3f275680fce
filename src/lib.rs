//! granjet: a checkpointed batch-ensemble workflow engine for 2D
//! discrete-element simulations of granular jets hitting a target.
//!
//! Modules, from the bottom layer up; each uses only those before it in this
//! list (`DESIGN.md` draws the data flow):
//! - [`math`]: `Real`, the 2D vector `V2`.
//! - [`dem`]: the DEM core, pure computation: grains, contacts, neighbours, the step.
//! - [`store`]: files, knowing no physics: frames (HDF5/H5MD and segments),
//!   telemetry (MCAP), checkpoints, atomic writes, `DONE`, storage faults.
//! - [`error`]: the library's top-level error, carrying the stores' errors as causes.
//! - [`measure`]: the in-job measurement on the meshes near the target.
//! - [`scene`]: job files and grain lists, and the `System` built from them.
//! - [`campaign`]: campaign files, their expansion into jobs, content-hash job ids.
//! - [`schema`]: the JSON Schemas of the job, grain-list and campaign files.
//! - [`export`]: a job's scene for LAMMPS.
//! - [`engine`]: running jobs: the step loop, the job directory, the local
//!   executor, locks, status, Slurm, cost estimates.
//! - [`reduce`]: a campaign's finished jobs into ensemble tables, fits and a report.
//! - [`figures`]: the study's figures, from the reduce tables only.
//!
//! The command line (`main.rs`, `cli`) sits on top and only parses and dispatches.

pub mod campaign;
pub mod dem;
pub mod engine;
pub mod error;
pub mod export;
pub mod figures;
pub mod math;
pub mod measure;
pub mod reduce;
pub mod scene;
pub mod schema;
pub mod store;

/// Version of the numerics: bumped whenever a change can alter any
/// simulated number (contact law, integrator, scene generation, ordering).
/// It enters every output file and, later, every job id.
pub const PHYSICS_VERSION: u32 = 2;

/// Build facts recorded in every output file.
pub mod build_info {
    /// `git describe` of the source tree.
    pub const ENGINE_VERSION: &str = env!("GRANJET_GIT_DESCRIBE");
    /// `rustc -V` of the compiler.
    pub const RUSTC_VERSION: &str = env!("GRANJET_RUSTC_VERSION");
    /// `sha256:` and the SHA-256 of Cargo.lock, as `sha256sum Cargo.lock` prints it.
    pub const CARGO_LOCK_HASH: &str = env!("GRANJET_CARGO_LOCK_HASH");
}
