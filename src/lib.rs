//! granjet: a checkpointed batch-ensemble workflow engine for 2D
//! discrete-element simulations of granular jets hitting a target.
//!
//! Layers, each using only those below it: [`dem`] (pure physics),
//! [`scene`] (job files and grain lists), [`store`] (HDF5 frames),
//! [`engine`] (running a job), and the command line in `main.rs`/`cli`.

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
    /// Digest of Cargo.lock.
    pub const CARGO_LOCK_HASH: &str = env!("GRANJET_CARGO_LOCK_HASH");
}
