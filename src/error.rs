//! The library's errors. [`Error`] is the top-level type, the one most of
//! the library returns. Each store has an error type of its own that keeps
//! its cause (the I/O, HDF5, MCAP, JSON, bincode or zstd error) as its
//! source: the frame files' [`H5mdError`], the checkpoints'
//! [`CheckpointError`] and the telemetry's [`TelemetryError`]; [`Error`]
//! carries each of them whole, in [`Error::Frames`],
//! [`Error::Checkpoint`] and [`Error::Telemetry`]. The figures and the curve
//! fits report errors of their own (`FigureError`, `FitError`), which
//! [`Error`] does not carry. Every variant names the file, job or quantity
//! involved and, where it can, the fix.

use crate::store::checkpoint::CheckpointError;
use crate::store::fault::{IoFailure, StorageFailure};
use crate::store::frames::H5mdError;
use crate::store::telemetry::TelemetryError;
use std::path::{Path, PathBuf};

/// Errors of granjet.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A job, campaign or grain-list file is malformed or out of range.
    #[error("{path}{}: {message}", location.as_ref().map(|l| format!(":{l}")).unwrap_or_default())]
    Input {
        /// The file.
        path: PathBuf,
        /// `line` or `line:column`, when known.
        location: Option<String>,
        /// What is wrong and how to fix it, naming the field.
        message: String,
    },
    /// The HDF5 frame writer failed.
    #[error(transparent)]
    Frames(#[from] H5mdError),
    /// Stopped by a signal after checkpointing; the message says how to resume.
    #[error("interrupted: {0}")]
    Interrupted(String),
    /// A checkpoint could not be written or read.
    #[error("checkpoint: {0}")]
    Checkpoint(#[from] CheckpointError),
    /// Telemetry could not be written.
    #[error("telemetry: {0}")]
    Telemetry(#[from] TelemetryError),
    /// A command-line value is out of range.
    #[error("{0}")]
    Usage(String),
    /// Worker threads could not be started, or their setting is not valid.
    #[error("threads: {message}")]
    Threads {
        /// What failed and how to fix it.
        message: String,
        /// The cause: rayon's error when the pool could not be built, the
        /// environment's or the parser's when a setting could not be read.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// The simulation left the bounds of numerical health; nothing after it was written.
    #[error("numerical health: at step {step} (t = {time:.4}), {quantity} = {value:.6e} exceeds its bound {bound:.6e}; grains {grains:?}. {hint}")]
    Health {
        /// Step at which it was detected.
        step: u64,
        /// Simulated time.
        time: f64,
        /// What was measured.
        quantity: String,
        /// Its value.
        value: f64,
        /// Its bound.
        bound: f64,
        /// Stable ids of the grains involved (may be empty).
        grains: Vec<u32>,
        /// What to try.
        hint: String,
    },
    /// A job's storage failed (full, read-only, removed, …): the job stopped and
    /// kept its last checkpoint; the message names the path, the operation and
    /// how to recover.
    #[error("{0}")]
    Storage(Box<StorageFailure>),
}

impl Error {
    /// An input error at a location.
    pub fn input(
        path: impl Into<PathBuf>,
        location: Option<String>,
        message: impl Into<String>,
    ) -> Self {
        Error::Input {
            path: path.into(),
            location,
            message: message.into(),
        }
    }

    /// Wrap an I/O error with its path.
    pub fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> Error {
        let path = path.into();
        move |source| Error::Io { path, source }
    }

    /// An I/O error of the storage operation `op` on `path`: [`Error::Storage`] when the
    /// storage failed (full, read-only, removed, …), else [`Error::Io`].
    pub fn io_during<'a>(op: &'a str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Error + 'a {
        move |e| IoFailure::of(op, path)(e).into()
    }

    /// A checkpoint error of `op`: [`Error::Storage`] when the storage failed.
    pub fn checkpoint_during(op: &str) -> impl FnOnce(CheckpointError) -> Error + '_ {
        move |e| match StorageFailure::of_checkpoint(op, &e) {
            Some(f) => Error::Storage(Box::new(f)),
            None => Error::Checkpoint(e),
        }
    }

    /// A telemetry error of `op`: [`Error::Storage`] when the storage failed.
    pub fn telemetry_during(op: &str) -> impl FnOnce(TelemetryError) -> Error + '_ {
        move |e| match StorageFailure::of_telemetry(op, &e) {
            Some(f) => Error::Storage(Box::new(f)),
            None => Error::Telemetry(e),
        }
    }

    /// A frame store's error of `op`: [`Error::Storage`] when the storage failed.
    pub fn frames_during(op: &str) -> impl FnOnce(H5mdError) -> Error + '_ {
        move |e| match StorageFailure::of_frames(op, &e) {
            Some(f) => Error::Storage(Box::new(f)),
            None => Error::Frames(e),
        }
    }
}

impl From<crate::store::archive::ArchiveError> for Error {
    fn from(e: crate::store::archive::ArchiveError) -> Self {
        use crate::store::archive::ArchiveError as A;
        match e {
            A::Io(f) => f.into(),
            A::Frames(f) => Error::Frames(f),
            A::Invalid { path, why } => Error::input(path, None, why),
        }
    }
}

impl From<IoFailure> for Error {
    fn from(e: IoFailure) -> Self {
        match StorageFailure::of_io(&e.op, &e.path, &e.source) {
            Some(f) => Error::Storage(Box::new(f)),
            None => Error::Io {
                path: e.path,
                source: e.source,
            },
        }
    }
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
