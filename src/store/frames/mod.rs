//! The frames store: a run's frames (per particle group and slot: id, position, velocity and
//! extra scalars) and its tables, checked, encoded and written as H5MD 1.1 files, or as a
//! job's frame segments between two checkpoints.
//!
//! One concept per file, each using only this file's types and the files before it in this
//! list:
//!
//! - this file: the frame data types, their validation, and the error type (no HDF5 here);
//! - `encode`: the chunk encoder, a frame's checks and its chunks encoded as HDF5's shuffle
//!   and deflate filters would;
//! - [`sink`]: the writer thread and its bounded channel;
//! - [`segment`]: a job's frame segments, plain files of encoded chunks;
//! - [`h5md`]: the HDF5/H5MD writer, which also joins segments;
//! - [`read`]: reading frames and tables back.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::sync::Arc;

mod encode;
pub mod h5md;
pub mod read;
pub mod segment;
pub mod sink;
#[cfg(test)]
pub(crate) mod tests;

/// Errors of the frame writer; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum H5mdError {
    /// A call into the HDF5 library failed.
    #[error("HDF5 file {}: {source}", path.display())]
    Hdf5 {
        /// The file being written.
        path: PathBuf,
        /// The error the HDF5 library reported (shared, so that a copy is cheap).
        source: Arc<dyn std::error::Error + Send + Sync>,
    },
    /// The data handed to the writer do not fit the file's layout or the H5MD rules; nothing
    /// of the rejected call was written.
    #[error("HDF5 file {}: invalid input: {message}", path.display())]
    Input {
        /// The file being written.
        path: PathBuf,
        /// What is wrong with the input.
        message: String,
    },
    /// An earlier HDF5 failure may have left a partial frame or table in the file, so the
    /// writer takes no more data.
    #[error("HDF5 file {}: an earlier write failed; the writer takes no more data", path.display())]
    Poisoned {
        /// The file being written.
        path: PathBuf,
    },
    /// A frame segment (a plain file, see [`segment`]) could not be read or written.
    #[error("frame segment {}: {source}", path.display())]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The writer thread of a [`FrameSink`](sink::FrameSink) could not be started, or stopped
    /// without a result (it panicked).
    #[error("HDF5 file {}: writer thread: {message}", path.display())]
    Thread {
        /// The file being written.
        path: PathBuf,
        /// What happened to the thread.
        message: String,
    },
}

impl H5mdError {
    /// A copy of the error (the HDF5 library's error is shared, so this is cheap; an I/O
    /// error keeps its `errno`).
    pub(crate) fn duplicate(&self) -> Self {
        match self {
            Self::Hdf5 { path, source } => Self::Hdf5 {
                path: path.clone(),
                source: source.clone(),
            },
            Self::Input { path, message } => Self::Input {
                path: path.clone(),
                message: message.clone(),
            },
            Self::Io { path, source } => Self::Io {
                path: path.clone(),
                source: source.raw_os_error().map_or_else(
                    || std::io::Error::new(source.kind(), source.to_string()),
                    std::io::Error::from_raw_os_error,
                ),
            },
            Self::Poisoned { path } => Self::Poisoned { path: path.clone() },
            Self::Thread { path, message } => Self::Thread {
                path: path.clone(),
                message: message.clone(),
            },
        }
    }
}

/// Storage precision for positions and velocities.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    /// IEEE single precision (`float32` in the file).
    F32,
    /// IEEE double precision (`float64` in the file).
    F64,
}

/// One particle group of the file (e.g. "jet", "wall").
#[derive(Clone, Debug, PartialEq)]
pub struct GroupLayout {
    /// Name of the group under `/particles`; non-empty, without `/`.
    pub name: String,
    /// Fixed number of slots (particle places) of the group.
    pub slots: usize,
    /// Species per slot, time-independent: dataset `particles/<name>/species`, shape `[slots]`.
    pub species: Vec<i32>,
    /// Diameter per slot, time-independent: dataset `particles/<name>/diameter`, shape `[slots]`.
    pub diameter: Vec<f64>,
    /// Mass per slot, time-independent: dataset `particles/<name>/mass`, shape `[slots]`.
    pub mass: Vec<f64>,
    /// Names of extra time-dependent per-slot scalar `f64` elements, e.g.
    /// `"angular_velocity"`; may be empty. A name may not be one the writer or H5MD uses for
    /// something else (`box`, `position`, `velocity`, `id`, `species`, `diameter`, `mass`,
    /// `image`, `force`, `charge`).
    pub extra: Vec<String>,
}

/// File-level metadata.
#[derive(Clone, Debug, PartialEq)]
pub struct FileMeta {
    /// The person responsible for the run (`h5md/author/name`).
    pub author: String,
    /// The program that wrote the file (`h5md/creator/name`), i.e. "granjet".
    pub creator: String,
    /// The program's version (`h5md/creator/version`).
    pub creator_version: String,
    /// JSON text of the resolved job parameters etc.; each top-level key of this JSON object
    /// becomes an attribute of the /parameters group: strings as variable-length UTF-8 string
    /// attributes, numbers as f64 (or i64 if integral in the JSON), booleans as u8, nested
    /// objects/arrays as their JSON text string.
    ///
    /// `null` (as the whole value) gives an empty /parameters group; a `null` member is
    /// written as the string `"null"`, and an integer above `i64::MAX` as u64.
    pub parameters: serde_json::Value,
    /// Storage precision of positions and velocities.
    pub precision: Precision,
    /// zlib (deflate) level of the time-dependent per-slot data, 1..=9 (1..=4 is the useful
    /// range for trajectories: higher levels cost time for little gain). The shuffle filter
    /// runs before it.
    pub deflate_level: u8,
    /// Flush the file after every frame and table, so that a run that dies later leaves it
    /// readable with every frame before. A file that is thrown away when its writer dies (a job's
    /// joined products, written to a temp file and renamed) does without: it is flushed
    /// when it is finished.
    pub flush_each_frame: bool,
}

/// One group's data at one frame: arrays indexed by slot, all of length `slots`.
#[derive(Clone, Debug, PartialEq)]
pub struct GroupFrame {
    /// Particle id per slot, -1 for an empty slot; the ids of occupied slots are distinct and
    /// non-negative.
    pub id: Vec<i64>,
    /// Position per slot (NaN for an empty slot; the writer enforces it).
    pub position: Vec<[f64; 2]>,
    /// Velocity per slot (NaN for an empty slot; the writer enforces it).
    pub velocity: Vec<[f64; 2]>,
    /// One `Vec` per name in [`GroupLayout::extra`], in that order.
    pub extra: Vec<Vec<f64>>,
}

/// One frame (all groups, in the order of the layouts given at creation).
#[derive(Clone, Debug, PartialEq)]
pub struct Frame {
    /// Integration step; strictly increasing from frame to frame.
    pub step: i64,
    /// Simulation time; finite and non-decreasing from frame to frame.
    pub time: f64,
    /// One entry per group layout, in creation order.
    pub groups: Vec<GroupFrame>,
}

/// Extra time-independent or whole-run data written at the end, e.g. exit records: named 1-D
/// or 2-D f64 tables.
///
/// A table is stored as a 2-D dataset `[rows][columns]` (a 1-D table is one with a single
/// column).
#[derive(Clone, Debug, PartialEq)]
pub struct Table {
    /// Name of the dataset under `/observables`; non-empty, without `/`, not used before.
    pub name: String,
    /// Column names, stored as the string-array attribute `columns`; at least one.
    pub columns: Vec<String>,
    /// The rows, each as long as `columns`; may be empty.
    pub rows: Vec<Vec<f64>>,
}
/// Internal error, turned into an [`H5mdError`] (which names the file) at the public boundary.
pub(crate) enum Fail {
    Hdf5(Arc<dyn std::error::Error + Send + Sync>),
    Input(String),
}

impl Fail {
    pub(crate) fn at(self, path: &Path) -> H5mdError {
        match self {
            Self::Hdf5(source) => H5mdError::Hdf5 {
                path: path.to_path_buf(),
                source,
            },
            Self::Input(message) => H5mdError::Input {
                path: path.to_path_buf(),
                message,
            },
        }
    }
}

pub(crate) type R<T> = Result<T, Fail>;

/// Input error with a formatted message.
fn input<T>(message: impl Into<String>) -> R<T> {
    Err(Fail::Input(message.into()))
}

/// Spatial dimension.
const DIM: usize = 2;
/// Longest fixed-length string attribute, in bytes.
const MAX_FIXED_STRING: usize = 65536;
/// Element names an extra element may not take: the writer's own and those H5MD
/// standardises with another meaning.
const RESERVED_NAMES: [&str; 10] = [
    "box", "position", "velocity", "id", "species", "diameter", "mass", "image", "force", "charge",
];

fn json_kind(v: &serde_json::Value) -> &'static str {
    match v {
        serde_json::Value::Null => "null",
        serde_json::Value::Bool(_) => "a boolean",
        serde_json::Value::Number(_) => "a number",
        serde_json::Value::String(_) => "a string",
        serde_json::Value::Array(_) => "an array",
        serde_json::Value::Object(_) => "an object",
    }
}

/// Checks that a string can be stored as a fixed-length HDF5 string.
fn check_fixed_string(s: &str) -> Result<(), String> {
    if s.contains('\0') {
        return Err(format!("{s:?} contains a NUL character"));
    }
    if s.len() > MAX_FIXED_STRING {
        return Err(format!("{} bytes, more than {MAX_FIXED_STRING}", s.len()));
    }
    Ok(())
}

/// Checks a group, element or table name.
fn check_name(what: &str, name: &str) -> Result<(), String> {
    if name.is_empty() || name == "." || name.contains('/') || name.contains('\0') {
        return Err(format!(
            "{what} name {name:?} is empty, \".\", or has a '/' or NUL"
        ));
    }
    Ok(())
}

fn validate_meta(meta: &FileMeta) -> R<()> {
    if !(1..=9).contains(&meta.deflate_level) {
        return input(format!(
            "deflate level {} is not in 1..=9",
            meta.deflate_level
        ));
    }
    for (what, s) in [
        ("author", &meta.author),
        ("creator", &meta.creator),
        ("creator version", &meta.creator_version),
    ] {
        check_fixed_string(s).map_err(|m| Fail::Input(format!("{what}: {m}")))?;
    }
    if let serde_json::Value::Object(map) = &meta.parameters {
        for (key, value) in map {
            if key.is_empty() || key == "." || key.contains('\0') {
                return input(format!(
                    "parameter name {key:?} is empty, \".\" or has a NUL"
                ));
            }
            if let serde_json::Value::String(s) = value {
                if s.contains('\0') {
                    return input(format!("parameter {key}: the string has a NUL character"));
                }
            }
        }
    } else if !meta.parameters.is_null() {
        return input(format!(
            "parameters must be a JSON object, not {}",
            json_kind(&meta.parameters)
        ));
    }
    Ok(())
}

fn validate_layouts(layouts: &[GroupLayout]) -> R<()> {
    let mut names = BTreeSet::new();
    for l in layouts {
        check_name("group", &l.name).map_err(Fail::Input)?;
        if !names.insert(l.name.as_str()) {
            return input(format!("group name {} repeats", l.name));
        }
        for (what, len) in [
            ("species", l.species.len()),
            ("diameter", l.diameter.len()),
            ("mass", l.mass.len()),
        ] {
            if len != l.slots {
                return input(format!(
                    "group {}: {what} has {len} entries for {} slots",
                    l.name, l.slots
                ));
            }
        }
        let mut extra = BTreeSet::new();
        for e in &l.extra {
            check_name("element", e).map_err(|m| Fail::Input(format!("group {}: {m}", l.name)))?;
            if RESERVED_NAMES.contains(&e.as_str()) {
                return input(format!(
                    "group {}: extra element name {e} is reserved",
                    l.name
                ));
            }
            if !extra.insert(e.as_str()) {
                return input(format!("group {}: extra element name {e} repeats", l.name));
            }
        }
    }
    Ok(())
}
