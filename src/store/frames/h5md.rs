//! H5MD 1.1 trajectory files (<https://www.nongnu.org/h5md/h5md.html>).
//!
//! [`H5mdWriter`] writes a 2-D particle simulation as an H5MD 1.1 structure at the root of an
//! HDF5 file; [`FrameSink`] runs one on a thread of its own behind a bounded channel.
//!
//! # Layout
//!
//! ```text
//! /h5md                          +-- version: int32[2] = [1, 1]
//!      author                    +-- name: fixed-length string
//!      creator                   +-- name, version: fixed-length strings
//! /particles/<group>
//!      box                       +-- dimension: int32[] = 2, boundary: fixed strings [none, none]
//!      position, velocity        step: int64[var], time: float64[var],
//!                                value: float32|float64[var][slots][2]
//!      id                        step, time, value: int64[var][slots] (fill value -1)
//!      <extra>                   step, time, value: float64[var][slots] (fill value NaN)
//!      species: int32[slots], diameter: float64[slots], mass: float64[slots]
//! /observables/<table>: float64[rows][columns] +-- columns: fixed strings [columns]
//! /parameters                    +-- one attribute per top-level key of the parameter JSON
//! ```
//!
//! A particle group has a fixed number of slots. H5MD lets a particle group's size vary with
//! the fill-value convention of its `id` element: the `id/value` dataset is created with the
//! fill value -1, and a slot whose id equals it holds no particle. The writer keeps that
//! convention strict: a slot given id -1 gets NaN in `position`, `velocity` and every extra
//! element, whatever values the frame carries for it.
//!
//! Every boundary is `none`, and H5MD 1.1 lets `box/edges` be left out in that case, so the
//! box holds the two attributes only. No unit attributes are written: the data are in reduced
//! units and H5MD makes `unit` optional.
//!
//! The same calls give the same file: object modification times are not recorded and no
//! clock value is written anywhere.
//!
//! Frame data are chunked one frame (and up to 16 384 slots) per chunk, with the shuffle and
//! deflate filters. The writer encodes each chunk itself, as those filters would, and stores
//! it whole (`H5Dwrite_chunk`); HDF5 decodes it through the filters on reading, as any
//! chunk.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::str::FromStr;
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread;

use hdf5::types::{FixedAscii, FixedUnicode, TypeDescriptor, VarLenUnicode};
use hdf5::{Attribute, Dataset, Extent, File, Group, H5Type, Location, SimpleExtents};

/// Errors of the frame writer; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum H5mdError {
    /// A call into the HDF5 library failed.
    #[error("HDF5 file {}: {source}", path.display())]
    Hdf5 {
        /// The file being written.
        path: PathBuf,
        /// The error the HDF5 library reported.
        source: hdf5::Error,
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
    /// A frame segment (a plain file, see [`crate::store::frames::segment`]) could not be read or
    /// written.
    #[error("frame segment {}: {source}", path.display())]
    Io {
        /// The file being read or written.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The writer thread of a [`FrameSink`] could not be started, or stopped without a
    /// result (it panicked).
    #[error("HDF5 file {}: writer thread: {message}", path.display())]
    Thread {
        /// The file being written.
        path: PathBuf,
        /// What happened to the thread.
        message: String,
    },
}

impl H5mdError {
    /// A copy of the error (`hdf5::Error` is reference-counted, so this is cheap; an I/O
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
    Hdf5(hdf5::Error),
    Input(String),
}

impl From<hdf5::Error> for Fail {
    fn from(e: hdf5::Error) -> Self {
        Self::Hdf5(e)
    }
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

/// The H5MD version the files conform to.
const H5MD_VERSION: [i32; 2] = [1, 1];
/// Spatial dimension.
const DIM: usize = 2;
/// Most slots in one chunk of a per-slot dataset.
const CHUNK_SLOTS: usize = 16384;
/// Frames per chunk of the `step` and `time` datasets.
const CHUNK_FRAMES: usize = 1024;
/// Rows of about this many values make one chunk of a table dataset.
const CHUNK_TABLE_VALUES: usize = 16384;
/// Longest fixed-length string attribute, in bytes.
const MAX_FIXED_STRING: usize = 65536;
/// Frames (or tables) the channel of a [`FrameSink`] holds before `send` blocks.
const SINK_CAPACITY: usize = 4;
/// Element names an extra element may not take: the writer's own and those H5MD
/// standardises with another meaning.
const RESERVED_NAMES: [&str; 10] = [
    "box", "position", "velocity", "id", "species", "diameter", "mass", "image", "force", "charge",
];

/// A time-dependent H5MD element: the group's `step`, `time` and `value` datasets.
struct Element {
    step: Dataset,
    time: Dataset,
    value: Dataset,
    /// Shape of `value` after the time axis.
    tail: Vec<usize>,
}

/// Open handles of one particle group.
struct GroupHandles {
    name: String,
    slots: usize,
    position: Element,
    velocity: Element,
    id: Element,
    extra: Vec<Element>,
    /// Names of the extra elements, in the order of `extra`.
    extra_names: Vec<String>,
}

impl GroupHandles {
    /// Every time-dependent element with its name.
    fn elements(&self) -> impl Iterator<Item = (&str, &Element)> {
        [
            ("id", &self.id),
            ("position", &self.position),
            ("velocity", &self.velocity),
        ]
        .into_iter()
        .chain(self.extra_names.iter().map(String::as_str).zip(&self.extra))
    }
}

/// Reused buffers for one frame's masked copies, and the chunk encoder.
struct Scratch {
    vec64: Vec<[f64; 2]>,
    vec32: Vec<[f32; 2]>,
    scalar: Vec<f64>,
    ids: Vec<i64>,
    encoder: ChunkEncoder,
}

impl Scratch {
    fn new(level: u8) -> Self {
        Self {
            vec64: Vec::new(),
            vec32: Vec::new(),
            scalar: Vec::new(),
            ids: Vec::new(),
            encoder: ChunkEncoder::new(level),
        }
    }
}

/// A number stored in a frame's `value` datasets, as its little-endian bytes (the byte
/// order of the datasets' types).
trait LeBytes<const N: usize>: Copy {
    fn le(self) -> [u8; N];
}

impl LeBytes<4> for f32 {
    fn le(self) -> [u8; 4] {
        self.to_le_bytes()
    }
}

impl LeBytes<8> for f64 {
    fn le(self) -> [u8; 8] {
        self.to_le_bytes()
    }
}

impl LeBytes<8> for i64 {
    fn le(self) -> [u8; 8] {
        self.to_le_bytes()
    }
}

/// Encodes a frame's chunks as the datasets' filters (shuffle, then deflate) would, so that
/// they are stored whole (`H5Dwrite_chunk`) and HDF5 neither caches nor filters them: the
/// frame writer's work is then the compression alone.
struct ChunkEncoder {
    deflate: flate2::Compress,
    shuffled: Vec<u8>,
    out: Vec<u8>,
}

impl ChunkEncoder {
    fn new(level: u8) -> Self {
        Self {
            // The zlib format (header and Adler-32), which the deflate filter stores.
            deflate: flate2::Compress::new(flate2::Compression::new(u32::from(level)), true),
            shuffled: Vec::new(),
            out: Vec::new(),
        }
    }

    /// Encodes one chunk of `len` values: `values`, then `fill` up to `len`. The shuffle
    /// filter's layout is every value's first byte, then every value's second, and so on.
    fn encode<T: LeBytes<N>, const N: usize>(
        &mut self,
        values: &[T],
        fill: T,
        len: usize,
    ) -> R<&[u8]> {
        self.shuffled.clear();
        self.shuffled.resize(len * N, 0);
        let all = values
            .iter()
            .copied()
            .chain(std::iter::repeat(fill))
            .take(len);
        for (e, v) in all.enumerate() {
            for (b, byte) in v.le().into_iter().enumerate() {
                self.shuffled[b * len + e] = byte;
            }
        }
        self.deflate.reset();
        self.out.clear();
        // zlib's bound on the stored size (`compressBound`); grown if ever short.
        let n = self.shuffled.len();
        self.out.reserve(n + (n >> 12) + (n >> 14) + (n >> 25) + 13);
        loop {
            let used = usize::try_from(self.deflate.total_in()).expect("chunk fits in memory");
            let status = self
                .deflate
                .compress_vec(
                    &self.shuffled[used..],
                    &mut self.out,
                    flate2::FlushCompress::Finish,
                )
                .map_err(|e| Fail::Hdf5(format!("cannot deflate a chunk ({e})").into()))?;
            if status == flate2::Status::StreamEnd {
                return Ok(&self.out);
            }
            self.out.reserve(self.out.capacity().max(64));
        }
    }
}

/// `Ok` for a non-negative `code` of a raw chunk call, else HDF5's error stack (whose
/// messages carry the `errno` of a storage fault, see [`crate::store::fault`]).
fn checked(code: hdf5_sys::h5::herr_t, what: &str, offset: &[u64]) -> hdf5::Result<()> {
    if code >= 0 {
        return Ok(());
    }
    Err(hdf5::Error::query()
        .unwrap_or_else(|_| format!("cannot {what} the stored chunk at {offset:?}").into()))
}

/// Writes `bytes` as the stored chunk at `offset`, with filter mask `mask`.
fn write_chunk(ds: &Dataset, offset: &[u64], mask: u32, bytes: &[u8]) -> hdf5::Result<()> {
    // SAFETY: `offset` has one entry per axis of `ds` (the callers build it from the
    // dataset's rank, or copy a chunk's record of a dataset of the same shape) and HDF5
    // reads `bytes.len()` bytes from `bytes`.
    hdf5::sync::sync(|| {
        let code = unsafe {
            hdf5_sys::h5d::H5Dwrite_chunk(
                ds.id(),
                hdf5_sys::h5p::H5P_DEFAULT,
                mask,
                offset.as_ptr(),
                bytes.len(),
                bytes.as_ptr().cast(),
            )
        };
        checked(code, "write", offset)
    })
}

/// One group's shape, all a frame's checks and chunks depend on.
#[derive(Clone, Debug)]
struct GroupShape {
    name: String,
    slots: usize,
    extra: usize,
}

/// Slots per chunk of the per-slot datasets of a group of `slots` slots, and chunks per row.
fn chunking(slots: usize) -> (usize, usize) {
    let per_chunk = slots.clamp(1, CHUNK_SLOTS);
    (per_chunk, slots.div_ceil(per_chunk))
}

/// One frame as the file stores it: its step and time, and the encoded chunks of its rows
/// (shuffle, then deflate) in the order the file takes them: group by group, a group's
/// elements as [`GroupHandles::elements`] lists them, an element's chunks by slot.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct EncodedFrame {
    pub(crate) step: i64,
    pub(crate) time: f64,
    /// Stored size of every chunk, in order.
    pub(crate) sizes: Vec<u32>,
    /// The chunks' bytes, one after the other.
    pub(crate) bytes: Vec<u8>,
}

/// Checks frames against the layouts and the H5MD rules, and encodes them as the file stores
/// them: the work shared by [`H5mdWriter`] and a job's segment writer
/// ([`crate::store::frames::segment`]), whose chunks the join stores as they are.
pub(crate) struct FrameEncoder {
    groups: Vec<GroupShape>,
    precision: Precision,
    deflate_level: u8,
    /// Step and time of the last frame encoded (or stored by a join).
    last: Option<(i64, f64)>,
    scratch: Scratch,
}

impl FrameEncoder {
    /// An encoder for files of `meta` and `layouts`, which it validates.
    pub(crate) fn new(meta: &FileMeta, layouts: &[GroupLayout]) -> R<Self> {
        validate_meta(meta)?;
        validate_layouts(layouts)?;
        Ok(Self {
            groups: layouts
                .iter()
                .map(|l| GroupShape {
                    name: l.name.clone(),
                    slots: l.slots,
                    extra: l.extra.len(),
                })
                .collect(),
            precision: meta.precision,
            deflate_level: meta.deflate_level,
            last: None,
            scratch: Scratch::new(meta.deflate_level),
        })
    }

    /// What makes two files' chunks interchangeable, as bytes: the precision, the deflate
    /// level, the slots per chunk, and per group its slots and extra elements.
    pub(crate) fn storage_key(&self) -> Vec<u8> {
        let mut k = vec![
            match self.precision {
                Precision::F32 => 4,
                Precision::F64 => 8,
            },
            self.deflate_level,
        ];
        let count = |n: usize| u64::try_from(n).expect("a count fits in 64 bits");
        k.extend_from_slice(&count(CHUNK_SLOTS).to_le_bytes());
        k.extend_from_slice(&count(self.groups.len()).to_le_bytes());
        for g in &self.groups {
            k.extend_from_slice(&count(g.slots).to_le_bytes());
            k.extend_from_slice(&count(g.extra).to_le_bytes());
        }
        k
    }

    /// Chunks of one frame: per group, its time-dependent elements (id, position, velocity
    /// and the extras) times its chunks per row.
    pub(crate) fn chunks_per_frame(&self) -> usize {
        self.groups
            .iter()
            .map(|g| (3 + g.extra) * chunking(g.slots).1)
            .sum()
    }

    /// Whether a frame of `step` and `time` may follow the last one.
    pub(crate) fn follows(&self, step: i64, time: f64) -> Result<(), String> {
        if !time.is_finite() {
            return Err(format!("frame time {time} is not finite"));
        }
        if let Some((last_step, last_time)) = self.last {
            if step <= last_step {
                return Err(format!(
                    "frame step {step} does not increase (previous frame: step {last_step})"
                ));
            }
            if time < last_time {
                return Err(format!(
                    "frame time {time} decreases (previous frame: time {last_time})"
                ));
            }
        }
        Ok(())
    }

    /// Marks a frame of `step` and `time` as the last one.
    pub(crate) fn advance(&mut self, step: i64, time: f64) {
        self.last = Some((step, time));
    }

    /// Checks a frame against the layouts and the H5MD rules.
    pub(crate) fn check(&mut self, frame: &Frame) -> Result<(), String> {
        self.follows(frame.step, frame.time)?;
        if frame.groups.len() != self.groups.len() {
            return Err(format!(
                "frame has {} groups, the file has {}",
                frame.groups.len(),
                self.groups.len()
            ));
        }
        for (g, data) in self.groups.iter().zip(&frame.groups) {
            let n = g.slots;
            let lens = [
                ("id", data.id.len()),
                ("position", data.position.len()),
                ("velocity", data.velocity.len()),
            ];
            for (what, len) in lens {
                if len != n {
                    return Err(format!(
                        "group {}: {what} has {len} entries for {n} slots",
                        g.name
                    ));
                }
            }
            if data.extra.len() != g.extra {
                return Err(format!(
                    "group {}: {} extra arrays for {} extra elements",
                    g.name,
                    data.extra.len(),
                    g.extra
                ));
            }
            for (k, values) in data.extra.iter().enumerate() {
                if values.len() != n {
                    return Err(format!(
                        "group {}: extra array {k} has {} entries for {n} slots",
                        g.name,
                        values.len()
                    ));
                }
            }
            let ids = &mut self.scratch.ids;
            ids.clear();
            for (slot, &id) in data.id.iter().enumerate() {
                match id {
                    -1 => {}
                    id if id < 0 => {
                        return Err(format!(
                            "group {}: slot {slot} has id {id} (ids are >= 0, or -1 for an \
                             empty slot)",
                            g.name
                        ));
                    }
                    id => ids.push(id),
                }
            }
            ids.sort_unstable();
            if let Some(&[id, _]) = ids.windows(2).find(|w| w[0] == w[1]) {
                return Err(format!(
                    "group {}: id {id} is in more than one slot",
                    g.name
                ));
            }
        }
        Ok(())
    }

    /// Encodes a frame that passed [`FrameEncoder::check`] into `out`, and marks it as the
    /// last one. A slot of id -1 gets NaN in every element but `id`.
    pub(crate) fn encode(&mut self, frame: &Frame, out: &mut EncodedFrame) -> R<()> {
        out.step = frame.step;
        out.time = frame.time;
        out.sizes.clear();
        out.bytes.clear();
        let s = &mut self.scratch;
        for (g, data) in self.groups.iter().zip(&frame.groups) {
            let (per_chunk, _) = chunking(g.slots);
            let ids = &data.id[..];
            push_row(out, &mut s.encoder, ids, -1, per_chunk)?;
            for values in [&data.position, &data.velocity] {
                match self.precision {
                    Precision::F64 => {
                        masked_into(&mut s.vec64, values, ids, |v| v, [f64::NAN; 2]);
                        push_row(
                            out,
                            &mut s.encoder,
                            s.vec64.as_flattened(),
                            f64::NAN,
                            DIM * per_chunk,
                        )?;
                    }
                    Precision::F32 => {
                        #[allow(clippy::cast_possible_truncation)] // rounding to f32 is the point
                        let narrow = |v: [f64; 2]| [v[0] as f32, v[1] as f32];
                        masked_into(&mut s.vec32, values, ids, narrow, [f32::NAN; 2]);
                        push_row(
                            out,
                            &mut s.encoder,
                            s.vec32.as_flattened(),
                            f32::NAN,
                            DIM * per_chunk,
                        )?;
                    }
                }
            }
            for values in &data.extra {
                masked_into(&mut s.scalar, values, ids, |v| v, f64::NAN);
                push_row(out, &mut s.encoder, &s.scalar, f64::NAN, per_chunk)?;
            }
        }
        self.advance(frame.step, frame.time);
        Ok(())
    }
}

/// Appends the chunks of one row, `values` cut into chunks of `len` values (the last padded
/// with `fill`), each encoded by `encoder`, to `out`.
fn push_row<T: LeBytes<N>, const N: usize>(
    out: &mut EncodedFrame,
    encoder: &mut ChunkEncoder,
    values: &[T],
    fill: T,
    len: usize,
) -> R<()> {
    for part in values.chunks(len) {
        let bytes = encoder.encode(part, fill, len)?;
        let size = u32::try_from(bytes.len())
            .map_err(|_| Fail::Input(format!("a chunk of {} bytes", bytes.len())))?;
        out.sizes.push(size);
        out.bytes.extend_from_slice(bytes);
    }
    Ok(())
}

/// Writes one H5MD 1.1 file: the static structure at creation, then frames and tables.
///
/// HDF5 serialises all its calls behind one global lock; use one writer per file from one
/// thread (see [`FrameSink`] for a writer on a thread of its own).
pub struct H5mdWriter {
    path: PathBuf,
    file: File,
    deflate_level: u8,
    flush_each_frame: bool,
    observables: Group,
    groups: Vec<GroupHandles>,
    frames: usize,
    poisoned: bool,
    encoder: FrameEncoder,
    /// The frame being written, encoded.
    encoded: EncodedFrame,
}

impl std::fmt::Debug for H5mdWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("H5mdWriter")
            .field("path", &self.path)
            .field(
                "groups",
                &self.groups.iter().map(|g| &g.name).collect::<Vec<_>>(),
            )
            .field("frames", &self.frames)
            .field("poisoned", &self.poisoned)
            .finish_non_exhaustive()
    }
}

impl H5mdWriter {
    /// Create (truncate) the file and write the static structure.
    ///
    /// # Errors
    ///
    /// [`H5mdError::Input`] for metadata or layouts that cannot be stored (checked before
    /// the file is touched): a deflate level outside 1..=9, per-slot arrays whose length is
    /// not `slots`, empty, repeated or reserved names, parameters that are not a JSON object,
    /// strings with NUL characters; [`H5mdError::Hdf5`] when HDF5 cannot create or write the
    /// file.
    pub fn create(
        path: &Path,
        meta: &FileMeta,
        layouts: Vec<GroupLayout>,
    ) -> Result<Self, H5mdError> {
        Self::create_inner(path, meta, &layouts).map_err(|e| e.at(path))
    }

    fn create_inner(path: &Path, meta: &FileMeta, layouts: &[GroupLayout]) -> R<Self> {
        let encoder = FrameEncoder::new(meta, layouts)?;

        let mut builder = File::with_options();
        // At least the 1.8 object formats: superblock version 2 (as H5MD recommends) and
        // dense attribute storage. No modification times, for identical files from
        // identical calls.
        builder
            .with_fapl(|p| p.libver_v18())
            .with_fcpl(|p| p.obj_track_times(false));
        let file = builder.create(path)?;

        let h5md = new_group(&file, "h5md")?;
        h5md.new_attr_builder()
            .with_data(&H5MD_VERSION[..])
            .create("version")?;
        let author = new_group(&h5md, "author")?;
        write_fixed_string(&author, "name", &meta.author)?;
        let creator = new_group(&h5md, "creator")?;
        write_fixed_string(&creator, "name", &meta.creator)?;
        write_fixed_string(&creator, "version", &meta.creator_version)?;

        let particles = new_group(&file, "particles")?;
        let mut groups = Vec::with_capacity(layouts.len());
        for layout in layouts {
            groups.push(create_particle_group(&particles, layout, meta)?);
        }

        let observables = new_group(&file, "observables")?;
        let parameters = new_group(&file, "parameters")?;
        write_parameters(&parameters, &meta.parameters)?;
        file.flush()?;

        Ok(Self {
            path: path.to_path_buf(),
            file,
            deflate_level: meta.deflate_level,
            flush_each_frame: meta.flush_each_frame,
            observables,
            groups,
            frames: 0,
            poisoned: false,
            encoder,
            encoded: EncodedFrame::default(),
        })
    }

    /// Append one frame to every group (extends each time-dependent element by one along its
    /// first axis).
    ///
    /// The frame is checked whole before anything is written: a rejected frame
    /// ([`H5mdError::Input`]) leaves the file as it was. After an HDF5 failure the writer is
    /// poisoned and refuses further data.
    ///
    /// # Errors
    ///
    /// [`H5mdError::Input`] if the frame does not match the layouts (number of groups, array
    /// lengths, extra arrays), an occupied slot has a negative id or two slots share an id,
    /// the step does not increase, or the time is not finite or decreases;
    /// [`H5mdError::Hdf5`] if HDF5 fails; [`H5mdError::Poisoned`] after an earlier HDF5
    /// failure.
    pub fn write_frame(&mut self, frame: &Frame) -> Result<(), H5mdError> {
        if self.poisoned {
            return Err(H5mdError::Poisoned {
                path: self.path.clone(),
            });
        }
        if let Err(message) = self.encoder.check(frame) {
            return Err(H5mdError::Input {
                path: self.path.clone(),
                message,
            });
        }
        let stored = self
            .encoder
            .encode(frame, &mut self.encoded)
            .and_then(|()| self.store(&self.encoded));
        match stored {
            Ok(()) => {
                self.frames += 1;
                Ok(())
            }
            Err(e) => {
                self.poisoned = true;
                Err(e.at(&self.path))
            }
        }
    }

    /// Stores an encoded frame as the next row of every element: the element grown, then
    /// its chunks written whole (`H5Dwrite_chunk`), element by element, then a flush if
    /// the file takes one per frame. The calls depend on the frame alone, not on how it
    /// came (written here or joined from a segment), so neither do the file's bytes.
    fn store(&self, frame: &EncodedFrame) -> R<()> {
        let row = self.frames;
        let (mut sizes, mut at) = (frame.sizes.iter(), 0);
        let short = || Fail::Input("an encoded frame has fewer chunks than the layout".into());
        for g in &self.groups {
            let (per_chunk, chunks) = chunking(g.slots);
            for (_, elem) in g.elements() {
                elem.grow(row, &[frame.step], &[frame.time])?;
                let mut offset = vec![0u64; elem.tail.len() + 1];
                offset[0] = row as u64;
                for j in 0..chunks {
                    let size = *sizes.next().ok_or_else(short)? as usize;
                    let bytes = frame.bytes.get(at..at + size).ok_or_else(short)?;
                    offset[1] = (j * per_chunk) as u64;
                    write_chunk(&elem.value, &offset, 0, bytes)?;
                    at += size;
                }
            }
        }
        if self.flush_each_frame {
            self.file.flush()?;
        }
        Ok(())
    }

    /// Write a table under `/observables/<name>` as a 2-D f64 dataset (rows, columns) with a
    /// string-array attribute "columns".
    ///
    /// The columns are a fixed-length string array; a table with rows is chunked and
    /// compressed like the frame data.
    ///
    /// # Errors
    ///
    /// [`H5mdError::Input`] if the name is empty, has a `/` or is taken, there are no
    /// columns, column names repeat, or a row's length differs from the number of columns;
    /// [`H5mdError::Hdf5`] if HDF5 fails; [`H5mdError::Poisoned`] after an earlier HDF5
    /// failure.
    pub fn write_table(&mut self, table: &Table) -> Result<(), H5mdError> {
        if self.poisoned {
            return Err(H5mdError::Poisoned {
                path: self.path.clone(),
            });
        }
        if let Err(message) = self.check_table(table) {
            return Err(H5mdError::Input {
                path: self.path.clone(),
                message,
            });
        }
        self.write_table_unchecked(table).map_err(|e| {
            self.poisoned = true;
            e.at(&self.path)
        })
    }

    fn check_table(&self, table: &Table) -> Result<(), String> {
        check_name("table", &table.name)?;
        if self.observables.link_exists(&table.name) {
            return Err(format!(
                "table {}: /observables already has an object of that name",
                table.name
            ));
        }
        if table.columns.is_empty() {
            return Err(format!("table {}: no columns", table.name));
        }
        let unique: BTreeSet<&str> = table.columns.iter().map(String::as_str).collect();
        if unique.len() != table.columns.len() {
            return Err(format!("table {}: column names repeat", table.name));
        }
        for c in &table.columns {
            check_fixed_string(c).map_err(|m| format!("table {}: column name: {m}", table.name))?;
        }
        let cols = table.columns.len();
        if let Some((i, row)) = table.rows.iter().enumerate().find(|(_, r)| r.len() != cols) {
            return Err(format!(
                "table {}: row {i} has {} values for {cols} columns",
                table.name,
                row.len()
            ));
        }
        Ok(())
    }

    fn write_table_unchecked(&mut self, table: &Table) -> R<()> {
        let (rows, cols) = (table.rows.len(), table.columns.len());
        let flat: Vec<f64> = table.rows.iter().flatten().copied().collect();
        let chunk_rows = (CHUNK_TABLE_VALUES / cols).clamp(1, rows.max(1));
        let mut builder = self.observables.new_dataset_builder().empty::<f64>();
        builder = if rows == 0 {
            builder.no_chunk()
        } else {
            builder
                .chunk(vec![chunk_rows, cols])
                .shuffle()
                .deflate(self.deflate_level)
        };
        let ds = builder
            .shape(vec![rows, cols])
            .create(table.name.as_str())?;
        if rows > 0 {
            // Chunk by chunk through the frames' encoder, stored whole, as the dataset's
            // filters would store them (HDF5's own pipeline took some 40 MB/s here); the last
            // chunk is filled up with zeros, as HDF5 fills an edge chunk.
            let chunk_values = chunk_rows * cols;
            let encoder = &mut self.encoder.scratch.encoder;
            for (c, values) in flat.chunks(chunk_values).enumerate() {
                let bytes = encoder.encode(values, 0.0, chunk_values)?;
                write_chunk(&ds, &[(c * chunk_rows) as u64, 0], 0, bytes)?;
            }
        }
        let columns: Vec<&str> = table.columns.iter().map(String::as_str).collect();
        write_fixed_strings(&ds, "columns", &columns, false)?;
        if self.flush_each_frame {
            self.file.flush()?;
        }
        Ok(())
    }

    /// Append every frame of the segment `path` (a plain file of encoded chunks that
    /// [`crate::store::frames::segment::SegmentWriter`] wrote with the same layouts and storage): the
    /// joining of a job's segments. The chunks are stored as they are, neither decoded nor
    /// encoded again, so the frames keep their bits, and the file's bytes do not depend on
    /// how its frames were split into segments.
    ///
    /// The segment is read and checked whole first; a segment that is damaged, of another
    /// storage, or whose frames do not follow this file's leaves the file as it was.
    ///
    /// # Errors
    ///
    /// [`H5mdError::Io`] when the segment cannot be read; [`H5mdError::Input`] naming `path`
    /// when it is not a whole segment of this file's storage (see [`crate::store::frames::segment`]
    /// for what is checked), or when its frames do not follow this file's, as
    /// [`H5mdWriter::write_frame`] refuses them; [`H5mdError::Hdf5`] when a chunk cannot be
    /// written (the file is then poisoned).
    pub fn append_segment(&mut self, path: &Path) -> Result<(), H5mdError> {
        if self.poisoned {
            return Err(H5mdError::Poisoned {
                path: self.path.clone(),
            });
        }
        let frames = crate::store::frames::segment::read(path, &self.encoder)?;
        let last = self.encoder.last;
        for f in &frames {
            if let Err(message) = self.encoder.follows(f.step, f.time) {
                self.encoder.last = last;
                return Err(H5mdError::Input {
                    path: path.to_path_buf(),
                    message,
                });
            }
            self.encoder.advance(f.step, f.time);
        }
        for f in &frames {
            if let Err(e) = self.store(f) {
                // Rows may be half written: this file takes no more data.
                self.poisoned = true;
                return Err(e.at(&self.path));
            }
            self.frames += 1;
        }
        Ok(())
    }

    /// Flush and close the file.
    ///
    /// # Errors
    ///
    /// [`H5mdError::Hdf5`] if flushing or closing fails. On a poisoned writer the file is
    /// closed all the same and [`H5mdError::Poisoned`] returned.
    pub fn finish(self) -> Result<(), H5mdError> {
        let Self {
            path,
            file,
            observables,
            groups,
            poisoned,
            ..
        } = self;
        // Every handle into the file goes before the file itself, so that H5Fclose really
        // closes it.
        drop(groups);
        drop(observables);
        let flushed = file.flush();
        let closed = file.close();
        if poisoned {
            return Err(H5mdError::Poisoned { path });
        }
        flushed
            .and(closed)
            .map_err(|source| H5mdError::Hdf5 { path, source })
    }
}

impl Element {
    /// Creates a time-dependent element `parent/name` whose `value` has shape
    /// `[var][slots][tail...]`, element type `T` and fill value `fill`.
    fn create<T: H5Type>(
        parent: &Group,
        name: &str,
        slots: usize,
        tail: &[usize],
        fill: T,
        deflate: u8,
    ) -> R<Self> {
        let group = new_group(parent, name)?;
        let step = time_series::<i64>(&group, "step")?;
        let time = time_series::<f64>(&group, "time")?;

        // A group without slots keeps its slot axis resizable: HDF5 wants chunk sizes that
        // fit the maximum size of a fixed axis.
        let slot_extent = if slots == 0 {
            Extent::resizable(0)
        } else {
            Extent::fixed(slots)
        };
        let mut extents = vec![Extent::resizable(0), slot_extent];
        extents.extend(tail.iter().map(|&d| Extent::fixed(d)));
        let mut chunk = vec![1, chunking(slots).0];
        chunk.extend_from_slice(tail);
        let value = group
            .new_dataset_builder()
            .empty::<T>()
            .chunk(chunk)
            .shuffle()
            .deflate(deflate)
            .fill_value(fill)
            .shape(SimpleExtents::from_vec(extents))
            .create("value")?;

        let mut value_tail = vec![slots];
        value_tail.extend_from_slice(tail);
        Ok(Self {
            step,
            time,
            value,
            tail: value_tail,
        })
    }

    /// Grows the element to hold rows `row..row + steps.len()` and writes their steps
    /// and times (`times` as long as `steps`); the values are the caller's to write.
    fn grow(&self, row: usize, steps: &[i64], times: &[f64]) -> R<()> {
        let n = row + steps.len();
        self.step.resize(n)?;
        self.step.write_slice(steps, row..n)?;
        self.time.resize(n)?;
        self.time.write_slice(times, row..n)?;
        let mut shape = vec![n];
        shape.extend_from_slice(&self.tail);
        self.value.resize(shape)?;
        Ok(())
    }
}

/// Creates a resizable, chunked 1-D dataset of `T` for one value per frame.
fn time_series<T: H5Type>(group: &Group, name: &str) -> R<Dataset> {
    Ok(group
        .new_dataset_builder()
        .empty::<T>()
        .chunk(vec![CHUNK_FRAMES])
        .shape(SimpleExtents::from_vec(vec![Extent::resizable(0)]))
        .create(name)?)
}

/// Copies `src` into `out` through `conv`, with `nan` in every slot whose id is -1.
fn masked_into<S: Copy, T: Copy>(
    out: &mut Vec<T>,
    src: &[S],
    ids: &[i64],
    conv: impl Fn(S) -> T,
    nan: T,
) {
    out.clear();
    out.extend(
        src.iter()
            .zip(ids)
            .map(|(&v, &id)| if id == -1 { nan } else { conv(v) }),
    );
}

/// Creates `parent/name` without recorded times.
fn new_group(parent: &Group, name: &str) -> R<Group> {
    Ok(parent
        .create_group_builder()
        .obj_track_times(false)
        .create(name)?)
}

/// Writes one particle group's static structure and creates its time-dependent elements.
fn create_particle_group(
    particles: &Group,
    layout: &GroupLayout,
    meta: &FileMeta,
) -> R<GroupHandles> {
    let group = new_group(particles, &layout.name)?;
    let slots = layout.slots;
    let level = meta.deflate_level;

    let bx = new_group(&group, "box")?;
    #[allow(clippy::cast_possible_truncation, clippy::cast_possible_wrap)] // DIM is 2
    let dimension = DIM as i32;
    bx.new_attr::<i32>()
        .create("dimension")?
        .write_scalar(&dimension)?;
    write_fixed_strings(&bx, "boundary", &["none"; DIM], false)?;

    let (position, velocity) = match meta.precision {
        Precision::F64 => (
            Element::create(&group, "position", slots, &[DIM], f64::NAN, level)?,
            Element::create(&group, "velocity", slots, &[DIM], f64::NAN, level)?,
        ),
        Precision::F32 => (
            Element::create(&group, "position", slots, &[DIM], f32::NAN, level)?,
            Element::create(&group, "velocity", slots, &[DIM], f32::NAN, level)?,
        ),
    };
    let id = Element::create(&group, "id", slots, &[], -1_i64, level)?;
    let mut extra = Vec::with_capacity(layout.extra.len());
    for name in &layout.extra {
        extra.push(Element::create(&group, name, slots, &[], f64::NAN, level)?);
    }

    group
        .new_dataset_builder()
        .with_data(&layout.species[..])
        .no_chunk()
        .create("species")?;
    group
        .new_dataset_builder()
        .with_data(&layout.diameter[..])
        .no_chunk()
        .create("diameter")?;
    group
        .new_dataset_builder()
        .with_data(&layout.mass[..])
        .no_chunk()
        .create("mass")?;

    Ok(GroupHandles {
        name: layout.name.clone(),
        slots,
        position,
        velocity,
        id,
        extra,
        extra_names: layout.extra.clone(),
    })
}

/// Writes the parameter JSON as attributes of `group`.
fn write_parameters(group: &Group, parameters: &serde_json::Value) -> R<()> {
    use serde_json::Value;
    let map = match parameters {
        Value::Null => return Ok(()),
        Value::Object(map) => map,
        other => {
            return input(format!(
                "parameters must be a JSON object, not {}",
                json_kind(other)
            ))
        }
    };
    for (key, value) in map {
        let name = key.as_str();
        match value {
            Value::String(s) => write_varlen_string(group, name, s)?,
            Value::Bool(b) => group
                .new_attr::<u8>()
                .create(name)?
                .write_scalar(&u8::from(*b))?,
            Value::Number(n) => {
                if let Some(i) = n.as_i64() {
                    group.new_attr::<i64>().create(name)?.write_scalar(&i)?;
                } else if let Some(u) = n.as_u64() {
                    group.new_attr::<u64>().create(name)?.write_scalar(&u)?;
                } else {
                    // Without serde_json's arbitrary_precision every other number is an f64.
                    let x = n.as_f64().unwrap_or(f64::NAN);
                    group.new_attr::<f64>().create(name)?.write_scalar(&x)?;
                }
            }
            Value::Null | Value::Array(_) | Value::Object(_) => {
                let text = serde_json::to_string(value)
                    .map_err(|e| Fail::Input(format!("parameter {key}: {e}")))?;
                write_varlen_string(group, name, &text)?;
            }
        }
    }
    Ok(())
}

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

/// Writes a scalar variable-length UTF-8 string attribute.
fn write_varlen_string(loc: &Location, name: &str, value: &str) -> R<()> {
    let v = VarLenUnicode::from_str(value)
        .map_err(|e| Fail::Input(format!("attribute {name}: {e}")))?;
    loc.new_attr::<VarLenUnicode>()
        .create(name)?
        .write_scalar(&v)?;
    Ok(())
}

/// Writes a scalar fixed-length string attribute (the type H5MD gives its string attributes).
fn write_fixed_string(loc: &Location, name: &str, value: &str) -> R<()> {
    write_fixed_strings(loc, name, &[value], true)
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

/// Writes a fixed-length string attribute: scalar (`values` holds one string) or 1-D.
///
/// The file type is exactly as long as the longest string (at least 1 byte), null-padded,
/// ASCII if every string is ASCII and UTF-8 otherwise.
fn write_fixed_strings(loc: &Location, name: &str, values: &[&str], scalar: bool) -> R<()> {
    debug_assert!(!scalar || values.len() == 1);
    for s in values {
        check_fixed_string(s).map_err(|m| Fail::Input(format!("attribute {name}: {m}")))?;
    }
    let ascii = values.iter().all(|s| s.is_ascii());
    let len = values.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
    let desc = if ascii {
        TypeDescriptor::FixedAscii(len)
    } else {
        TypeDescriptor::FixedUnicode(len)
    };
    let builder = loc.new_attr_builder().empty_as(&desc);
    let attr = if scalar {
        builder.create(name)?
    } else {
        builder.shape(values.len()).create(name)?
    };
    // The memory strings have a capacity from a short list; HDF5 converts them to the
    // exact file length.
    match len {
        0..=16 => put_strings::<16>(&attr, values, ascii, scalar),
        17..=64 => put_strings::<64>(&attr, values, ascii, scalar),
        65..=256 => put_strings::<256>(&attr, values, ascii, scalar),
        257..=1024 => put_strings::<1024>(&attr, values, ascii, scalar),
        1025..=4096 => put_strings::<4096>(&attr, values, ascii, scalar),
        4097..=16384 => put_strings::<16384>(&attr, values, ascii, scalar),
        _ => put_strings::<MAX_FIXED_STRING>(&attr, values, ascii, scalar),
    }
}

fn put_strings<const N: usize>(
    attr: &Attribute,
    values: &[&str],
    ascii: bool,
    scalar: bool,
) -> R<()> {
    let bad = |e: hdf5::types::StringError| Fail::Input(format!("string attribute: {e}"));
    if ascii {
        let v = values
            .iter()
            .map(FixedAscii::<N>::from_ascii)
            .collect::<Result<Vec<_>, _>>();
        let v = v.map_err(bad)?;
        if scalar {
            attr.write_scalar(&v[0])?;
        } else {
            attr.write_raw(&v[..])?;
        }
    } else {
        let v = values
            .iter()
            .map(|s| FixedUnicode::<N>::from_str(s))
            .collect::<Result<Vec<_>, _>>();
        let v = v.map_err(bad)?;
        if scalar {
            attr.write_scalar(&v[0])?;
        } else {
            attr.write_raw(&v[..])?;
        }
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

/// What a [`FrameSink`]'s thread writes into: an H5MD file ([`H5mdWriter`]) or a job's
/// frame segment ([`crate::store::frames::segment::SegmentWriter`]).
pub trait FrameStore {
    /// Append one frame.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::write_frame`].
    fn write_frame(&mut self, frame: &Frame) -> Result<(), H5mdError>;
    /// Write a table.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::write_table`].
    fn write_table(&mut self, table: &Table) -> Result<(), H5mdError>;
    /// Finish and close the file.
    ///
    /// # Errors
    ///
    /// The store's own, see [`H5mdWriter::finish`].
    fn finish(self) -> Result<(), H5mdError>;
}

impl FrameStore for H5mdWriter {
    fn write_frame(&mut self, frame: &Frame) -> Result<(), H5mdError> {
        H5mdWriter::write_frame(self, frame)
    }
    fn write_table(&mut self, table: &Table) -> Result<(), H5mdError> {
        H5mdWriter::write_table(self, table)
    }
    fn finish(self) -> Result<(), H5mdError> {
        H5mdWriter::finish(self)
    }
}

/// A message for the writer thread.
enum Msg {
    Frame(Frame),
    Table(Table),
}

/// A writer ([`FrameStore`]) running on its own thread, fed by a bounded channel (HDF5
/// serialises every call behind one lock, so exactly one thread touches the file).
///
/// Dropping a sink without [`finish`](Self::finish) still closes the channel and waits for
/// the thread, so the file is complete, but the thread's result is lost.
pub struct FrameSink {
    path: PathBuf,
    tx: Option<mpsc::SyncSender<Msg>>,
    thread: Option<thread::JoinHandle<Result<(), H5mdError>>>,
    /// The thread's error, once it has failed.
    failure: Arc<Mutex<Option<H5mdError>>>,
}

impl std::fmt::Debug for FrameSink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FrameSink")
            .field("path", &self.path)
            .finish_non_exhaustive()
    }
}

impl FrameSink {
    /// Start the writer thread of an H5MD file; the file is created on that thread;
    /// creation errors are returned here (wait for the thread's first reply).
    ///
    /// # Errors
    ///
    /// Those of [`H5mdWriter::create`], and [`H5mdError::Thread`] if the thread cannot be
    /// started or dies before it replies.
    pub fn spawn(
        path: PathBuf,
        meta: FileMeta,
        layouts: Vec<GroupLayout>,
    ) -> Result<Self, H5mdError> {
        let at = path.clone();
        Self::spawn_with(path, move || H5mdWriter::create(&at, &meta, layouts))
    }

    /// Start a writer thread that writes into what `create` makes on it (at `path`, which
    /// errors name); creation errors are returned here.
    ///
    /// # Errors
    ///
    /// Those of `create`, and [`H5mdError::Thread`] if the thread cannot be started or dies
    /// before it replies.
    pub fn spawn_with<W: FrameStore>(
        path: PathBuf,
        create: impl FnOnce() -> Result<W, H5mdError> + Send + 'static,
    ) -> Result<Self, H5mdError> {
        let (tx, rx) = mpsc::sync_channel::<Msg>(SINK_CAPACITY);
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), H5mdError>>();
        let failure = Arc::new(Mutex::new(None));
        let thread_failure = Arc::clone(&failure);
        let thread = thread::Builder::new()
            .name("h5md-writer".to_owned())
            .spawn(move || {
                let writer = match create() {
                    Ok(w) => w,
                    Err(e) => {
                        // spawn() is waiting for this reply; if it is gone, nobody listens.
                        let _ = ready_tx.send(Err(e));
                        return Ok(());
                    }
                };
                let _ = ready_tx.send(Ok(()));
                drop(ready_tx);
                run_sink(writer, &rx, &thread_failure)
            })
            .map_err(|e| H5mdError::Thread {
                path: path.clone(),
                message: e.to_string(),
            })?;

        match ready_rx.recv() {
            Ok(Ok(())) => Ok(Self {
                path,
                tx: Some(tx),
                thread: Some(thread),
                failure,
            }),
            Ok(Err(e)) => {
                let _ = thread.join();
                Err(e)
            }
            Err(_) => {
                let message = panic_message(thread.join().err());
                Err(H5mdError::Thread { path, message })
            }
        }
    }

    /// Send a frame; returns the writer's error if the thread has already failed.
    ///
    /// Blocks while the channel is full. A frame sent shortly before the thread fails may be
    /// accepted and then dropped; [`finish`](Self::finish) reports the failure in any case.
    ///
    /// # Errors
    ///
    /// A copy of the error the writer thread stopped with (see
    /// [`H5mdWriter::write_frame`]), or [`H5mdError::Thread`] if it died without one.
    pub fn send(&self, frame: Frame) -> Result<(), H5mdError> {
        self.send_msg(Msg::Frame(frame))
    }

    /// Send a table (written under /observables); returns the writer's error if the thread
    /// has already failed.
    ///
    /// # Errors
    ///
    /// As [`send`](Self::send); the table's own errors are those of
    /// [`H5mdWriter::write_table`].
    pub fn send_table(&self, table: Table) -> Result<(), H5mdError> {
        self.send_msg(Msg::Table(table))
    }

    fn send_msg(&self, msg: Msg) -> Result<(), H5mdError> {
        if let Some(e) = self.stored_failure() {
            return Err(e);
        }
        let sent = self.tx.as_ref().map(|tx| tx.send(msg));
        match sent {
            Some(Ok(())) => Ok(()),
            // The receiver is gone: the thread stopped, after storing its error if it had one.
            _ => Err(self.stored_failure().unwrap_or_else(|| H5mdError::Thread {
                path: self.path.clone(),
                message: "the writer thread stopped".to_owned(),
            })),
        }
    }

    fn stored_failure(&self) -> Option<H5mdError> {
        let slot = self
            .failure
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        slot.as_ref().map(H5mdError::duplicate)
    }

    /// Close the channel, join the thread, return its result.
    ///
    /// # Errors
    ///
    /// The error the writer thread stopped with (the first one: after it the thread takes no
    /// more messages), or that of closing the file; [`H5mdError::Thread`] if the thread
    /// panicked.
    pub fn finish(mut self) -> Result<(), H5mdError> {
        self.shut_down()
    }

    fn shut_down(&mut self) -> Result<(), H5mdError> {
        drop(self.tx.take());
        match self.thread.take() {
            None => Ok(()),
            Some(thread) => match thread.join() {
                Ok(result) => result,
                Err(payload) => Err(H5mdError::Thread {
                    path: self.path.clone(),
                    message: panic_message(Some(payload)),
                }),
            },
        }
    }
}

impl Drop for FrameSink {
    fn drop(&mut self) {
        let _ = self.shut_down();
    }
}

/// The writer thread's loop: write every message, then finish the file.
fn run_sink<W: FrameStore>(
    mut writer: W,
    rx: &mpsc::Receiver<Msg>,
    failure: &Mutex<Option<H5mdError>>,
) -> Result<(), H5mdError> {
    let mut result = Ok(());
    for msg in rx {
        result = match msg {
            Msg::Frame(frame) => writer.write_frame(&frame),
            Msg::Table(table) => writer.write_table(&table),
        };
        if result.is_err() {
            break;
        }
    }
    match result {
        Ok(()) => writer.finish(),
        Err(e) => {
            // Store the error before the receiver goes (when this function returns), so a
            // sender that finds the channel closed also finds the error.
            let mut slot = failure
                .lock()
                .unwrap_or_else(std::sync::PoisonError::into_inner);
            *slot = Some(e.duplicate());
            drop(slot);
            // Close the file; its own result adds nothing to the first error.
            drop(writer);
            Err(e)
        }
    }
}

fn panic_message(payload: Option<Box<dyn std::any::Any + Send>>) -> String {
    match payload {
        None => "the writer thread stopped before replying".to_owned(),
        Some(p) => {
            let text = p
                .downcast_ref::<&str>()
                .map(|s| (*s).to_owned())
                .or_else(|| p.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "non-text panic payload".to_owned());
            format!("the writer thread panicked: {text}")
        }
    }
}

/// Read back every frame of a file this module wrote, for the groups and
/// extra elements of `layouts`.
pub fn read_frames(path: &Path, layouts: &[GroupLayout]) -> Result<Vec<Frame>, H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source,
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let mut frames: Vec<Frame> = Vec::new();
    for (gi, l) in layouts.iter().enumerate() {
        let base = format!("particles/{}", l.name);
        let steps: Vec<i64> = file
            .dataset(&format!("{base}/position/step"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let times: Vec<f64> = file
            .dataset(&format!("{base}/position/time"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let read = |elem: &str| -> Result<Vec<f64>, H5mdError> {
            file.dataset(&format!("{base}/{elem}/value"))
                .and_then(|d| d.read_raw::<f64>())
                .map_err(h5)
        };
        let ids: Vec<i64> = file
            .dataset(&format!("{base}/id/value"))
            .and_then(|d| d.read_raw())
            .map_err(h5)?;
        let pos = read("position")?;
        let vel = read("velocity")?;
        let extras: Vec<Vec<f64>> = l.extra.iter().map(|e| read(e)).collect::<Result<_, _>>()?;
        let n = l.slots;
        // Every length against the layout before any indexing, so that a
        // file of another layout (or a damaged one) is an error, not a panic.
        let count = if gi == 0 { steps.len() } else { frames.len() };
        let mut lengths = vec![
            ("position/step", steps.len(), count),
            ("position/time", times.len(), count),
            ("id/value", ids.len(), count * n),
            ("position/value", pos.len(), 2 * count * n),
            ("velocity/value", vel.len(), 2 * count * n),
        ];
        for (e, x) in l.extra.iter().zip(&extras) {
            lengths.push((e.as_str(), x.len(), count * n));
        }
        if let Some((what, got, want)) = lengths.into_iter().find(|&(_, g, w)| g != w) {
            return Err(H5mdError::Input {
                path: path.to_path_buf(),
                message: format!(
                    "{base}/{what} holds {got} values where {count} frames of {n} slots \
                     need {want}: the file does not match the layout it is read with (damaged, \
                     or written for another scene)"
                ),
            });
        }
        if gi == 0 {
            frames = steps
                .iter()
                .zip(&times)
                .map(|(&step, &time)| Frame {
                    step,
                    time,
                    groups: Vec::with_capacity(layouts.len()),
                })
                .collect();
        }
        for (k, f) in frames.iter_mut().enumerate() {
            let pair = |v: &[f64]| {
                (0..n)
                    .map(|s| [v[2 * (k * n + s)], v[2 * (k * n + s) + 1]])
                    .collect()
            };
            f.groups.push(GroupFrame {
                id: ids[k * n..(k + 1) * n].to_vec(),
                position: pair(&pos),
                velocity: pair(&vel),
                extra: extras
                    .iter()
                    .map(|x| x[k * n..(k + 1) * n].to_vec())
                    .collect(),
            });
        }
    }
    Ok(frames)
}

/// Read back the table `/observables/<name>` that [`H5mdWriter::write_table`] wrote.
pub fn read_table(path: &Path, name: &str) -> Result<Table, H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source,
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let ds = file.dataset(&format!("observables/{name}")).map_err(h5)?;
    let columns: Vec<String> = ds
        .attr("columns")
        .and_then(|a| a.read_raw::<FixedAscii<256>>())
        .map_err(h5)?
        .iter()
        .map(|s| s.as_str().to_owned())
        .collect();
    let shape = ds.shape();
    let flat: Vec<f64> = ds.read_raw().map_err(h5)?;
    let cols = columns.len();
    if shape.len() != 2 || shape[1] != cols || flat.len() != shape[0] * cols {
        return Err(H5mdError::Input {
            path: path.to_path_buf(),
            message: format!("table {name} has shape {shape:?} but {cols} column names"),
        });
    }
    Ok(Table {
        name: name.to_owned(),
        columns,
        rows: flat.chunks(cols.max(1)).map(<[f64]>::to_vec).collect(),
    })
}

/// One filled slot of a stored frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StoredParticle {
    /// The particle's id (the scene's label).
    pub id: i64,
    /// Position.
    pub pos: [f64; 2],
    /// Diameter.
    pub diameter: f64,
    /// Species.
    pub species: i32,
}

/// The time of the last frame and the particles of group `group` in it.
pub fn read_last_particles(
    path: &Path,
    group: &str,
) -> Result<(f64, Vec<StoredParticle>), H5mdError> {
    let h5 = |source: hdf5::Error| H5mdError::Hdf5 {
        path: path.to_path_buf(),
        source,
    };
    let file = hdf5::File::open(path).map_err(h5)?;
    let base = format!("particles/{group}");
    let times: Vec<f64> = file
        .dataset(&format!("{base}/position/time"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let Some(&time) = times.last() else {
        return Ok((f64::NAN, Vec::new()));
    };
    let ids: Vec<i64> = file
        .dataset(&format!("{base}/id/value"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let pos: Vec<f64> = file
        .dataset(&format!("{base}/position/value"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let diameter: Vec<f64> = file
        .dataset(&format!("{base}/diameter"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let species: Vec<i32> = file
        .dataset(&format!("{base}/species"))
        .and_then(|d| d.read_raw())
        .map_err(h5)?;
    let slots = diameter.len();
    let f = times.len() - 1;
    let mut out = Vec::new();
    for s in 0..slots {
        let id = ids[f * slots + s];
        if id >= 0 {
            let p = &pos[(f * slots + s) * 2..(f * slots + s) * 2 + 2];
            out.push(StoredParticle {
                id,
                pos: [p[0], p[1]],
                diameter: diameter[s],
                species: species[s],
            });
        }
    }
    Ok((time, out))
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use hdf5::filters::Filter;
    use serde_json::json;

    pub(crate) fn meta(precision: Precision) -> FileMeta {
        FileMeta {
            author: "Ada Lovelace".to_owned(),
            creator: "granjet".to_owned(),
            creator_version: "0.1.0".to_owned(),
            parameters: json!({
                "scene": "jet-on-plate",
                "seed": 42,
                "negative": -7,
                "friction": 0.5,
                "restitution": 1.0,
                "cohesive": false,
                "periodic": true,
                "huge": u64::MAX,
                "nothing": null,
                "nozzle": { "width": 8.0, "shape": "slot" },
                "sizes": [1, 2, 3],
                "utf8": "grün",
            }),
            precision,
            deflate_level: 3,
            flush_each_frame: true,
        }
    }

    pub(crate) fn layouts() -> Vec<GroupLayout> {
        vec![
            GroupLayout {
                name: "jet".to_owned(),
                slots: 3,
                species: vec![0, 1, 0],
                diameter: vec![1.0, 1.2, 0.8],
                mass: vec![0.785, 1.13, 0.5],
                extra: vec!["angular_velocity".to_owned()],
            },
            GroupLayout {
                name: "wall".to_owned(),
                slots: 2,
                species: vec![2, 2],
                diameter: vec![2.0, 2.0],
                mass: vec![10.0, 10.0],
                extra: vec![],
            },
        ]
    }

    /// Frame `k` (0, 1, 2); in frame 2 the jet's slot 1 is empty.
    pub(crate) fn frame(k: usize) -> Frame {
        let kf = k as f64;
        let jet_ids = if k == 2 {
            vec![10, -1, 12]
        } else {
            vec![10, 11, 12]
        };
        let jet = GroupFrame {
            position: (0..3)
                .map(|s| {
                    if jet_ids[s] == -1 {
                        [f64::NAN; 2]
                    } else {
                        [s as f64 + kf, 10.0 * kf]
                    }
                })
                .collect(),
            velocity: (0..3).map(|s| [0.5 * s as f64, -kf]).collect(),
            extra: vec![(0..3).map(|s| 0.1 * (s as f64 + kf)).collect()],
            id: jet_ids,
        };
        let wall = GroupFrame {
            id: vec![0, 1],
            position: vec![[-1.0, 0.0], [1.0, 0.0]],
            velocity: vec![[0.0, 0.0]; 2],
            extra: vec![],
        };
        Frame {
            step: 100 * k as i64,
            time: 0.25 * kf,
            groups: vec![jet, wall],
        }
    }

    fn write_file(path: &Path, precision: Precision) {
        let mut w = H5mdWriter::create(path, &meta(precision), layouts()).unwrap();
        for k in 0..3 {
            w.write_frame(&frame(k)).unwrap();
        }
        w.finish().unwrap();
    }

    fn fixed_str(loc: &Location, name: &str) -> String {
        loc.attr(name)
            .unwrap()
            .read_scalar::<FixedAscii<64>>()
            .unwrap()
            .as_str()
            .to_owned()
    }

    fn varlen_str(loc: &Location, name: &str) -> String {
        loc.attr(name)
            .unwrap()
            .read_scalar::<VarLenUnicode>()
            .unwrap()
            .as_str()
            .to_owned()
    }

    #[test]
    fn file_reads_back_as_h5md() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.h5");
        write_file(&path, Precision::F64);

        let file = File::open(&path).unwrap();

        // /h5md metadata.
        let h5md = file.group("h5md").unwrap();
        let version = h5md.attr("version").unwrap();
        assert_eq!(version.shape(), vec![2]);
        assert_eq!(version.read_raw::<i32>().unwrap(), vec![1, 1]);
        assert!(version.dtype().unwrap().is::<i32>());
        let author = h5md.group("author").unwrap();
        assert_eq!(fixed_str(&author, "name"), "Ada Lovelace");
        assert!(author.attr("name").unwrap().is_scalar());
        let creator = h5md.group("creator").unwrap();
        assert_eq!(fixed_str(&creator, "name"), "granjet");
        assert_eq!(fixed_str(&creator, "version"), "0.1.0");
        assert_eq!(
            creator
                .attr("version")
                .unwrap()
                .dtype()
                .unwrap()
                .to_descriptor()
                .unwrap(),
            TypeDescriptor::FixedAscii(5)
        );

        for (g, layout) in layouts().iter().enumerate() {
            let grp = file.group(&format!("particles/{}", layout.name)).unwrap();
            let n = layout.slots;

            // Box: dimension and boundary, no edges.
            let bx = grp.group("box").unwrap();
            let dim = bx.attr("dimension").unwrap();
            assert!(dim.is_scalar());
            assert_eq!(dim.read_scalar::<i32>().unwrap(), 2);
            let boundary = bx.attr("boundary").unwrap();
            assert_eq!(boundary.shape(), vec![2]);
            assert_eq!(
                boundary.dtype().unwrap().to_descriptor().unwrap(),
                TypeDescriptor::FixedAscii(4)
            );
            let b: Vec<String> = boundary
                .read_raw::<FixedAscii<16>>()
                .unwrap()
                .iter()
                .map(|s| s.as_str().to_owned())
                .collect();
            assert_eq!(b, ["none", "none"]);
            assert!(!bx.link_exists("edges"));

            // Time-independent data.
            let species = grp.dataset("species").unwrap();
            assert_eq!(species.shape(), vec![n]);
            assert_eq!(species.read_raw::<i32>().unwrap(), layout.species);
            assert_eq!(
                grp.dataset("diameter").unwrap().read_raw::<f64>().unwrap(),
                layout.diameter
            );
            assert_eq!(
                grp.dataset("mass").unwrap().read_raw::<f64>().unwrap(),
                layout.mass
            );

            // Time-dependent elements: step, time and value shapes.
            let mut elements = vec![("position", vec![3, n, 2]), ("velocity", vec![3, n, 2])];
            elements.push(("id", vec![3, n]));
            elements.extend(layout.extra.iter().map(|e| (e.as_str(), vec![3, n])));
            for (name, shape) in elements {
                let el = grp.group(name).unwrap();
                let step = el.dataset("step").unwrap();
                assert_eq!(step.read_raw::<i64>().unwrap(), vec![0, 100, 200], "{name}");
                assert!(step.dtype().unwrap().is::<i64>());
                assert!(step.is_resizable() && step.is_chunked());
                let time = el.dataset("time").unwrap();
                assert_eq!(
                    time.read_raw::<f64>().unwrap(),
                    vec![0.0, 0.25, 0.5],
                    "{name}"
                );
                let value = el.dataset("value").unwrap();
                assert_eq!(value.shape(), shape, "{name}");
                assert!(value.is_resizable());
                assert_eq!(
                    value.filters(),
                    vec![Filter::Shuffle, Filter::Deflate(3)],
                    "{name}"
                );
                let mut chunk = vec![1, n];
                if shape.len() == 3 {
                    chunk.push(2);
                }
                assert_eq!(value.chunk(), Some(chunk), "{name}");
            }

            // Frame data, including the empty slot of the jet's last frame.
            let id = grp.dataset("id/value").unwrap();
            assert_eq!(id.dcpl().unwrap().fill_value_as::<i64>(), Some(-1));
            let ids = id.read_raw::<i64>().unwrap();
            let pos_ds = grp.dataset("position/value").unwrap();
            assert!(pos_ds.dtype().unwrap().is::<f64>());
            assert!(pos_ds
                .dcpl()
                .unwrap()
                .fill_value_as::<f64>()
                .unwrap()
                .is_nan());
            let pos = pos_ds.read_raw::<f64>().unwrap();
            let vel = grp
                .dataset("velocity/value")
                .unwrap()
                .read_raw::<f64>()
                .unwrap();
            for k in 0..3 {
                let want = &frame(k).groups[g];
                assert_eq!(&ids[k * n..(k + 1) * n], &want.id[..]);
                for s in 0..n {
                    for c in 0..2 {
                        let (p, v) = (pos[(k * n + s) * 2 + c], vel[(k * n + s) * 2 + c]);
                        if want.id[s] == -1 {
                            assert!(p.is_nan() && v.is_nan(), "frame {k} slot {s}");
                        } else {
                            assert_eq!(p, want.position[s][c]);
                            assert_eq!(v, want.velocity[s][c]);
                        }
                    }
                }
            }
            if layout.name == "jet" {
                assert_eq!(ids[2 * n + 1], -1);
                assert!(pos[(2 * n + 1) * 2].is_nan() && pos[(2 * n + 1) * 2 + 1].is_nan());
                // The velocity given for the empty slot was not NaN: the writer masks it.
                assert!(vel[(2 * n + 1) * 2].is_nan());
                let av = grp.dataset("angular_velocity/value").unwrap();
                assert!(av.dcpl().unwrap().fill_value_as::<f64>().unwrap().is_nan());
                let av = av.read_raw::<f64>().unwrap();
                assert_eq!(av[0..3], [0.0, 0.1, 0.2]);
                assert!(av[2 * n + 1].is_nan());
                assert_eq!(av[2 * n + 2], 0.1 * 4.0);
            }
        }

        // /observables exists and is empty; /parameters holds the JSON's top-level keys.
        assert_eq!(file.group("observables").unwrap().len(), 0);
        let p = file.group("parameters").unwrap();
        let mut names = p.attr_names().unwrap();
        names.sort();
        let mut want: Vec<String> = meta(Precision::F64)
            .parameters
            .as_object()
            .unwrap()
            .keys()
            .cloned()
            .collect();
        want.sort();
        assert_eq!(names, want);
        assert_eq!(varlen_str(&p, "scene"), "jet-on-plate");
        assert_eq!(varlen_str(&p, "utf8"), "grün");
        assert!(p.attr("seed").unwrap().dtype().unwrap().is::<i64>());
        assert_eq!(p.attr("seed").unwrap().read_scalar::<i64>().unwrap(), 42);
        assert_eq!(
            p.attr("negative").unwrap().read_scalar::<i64>().unwrap(),
            -7
        );
        assert!(p.attr("friction").unwrap().dtype().unwrap().is::<f64>());
        assert_eq!(
            p.attr("friction").unwrap().read_scalar::<f64>().unwrap(),
            0.5
        );
        // 1.0 is a float in the JSON, so an f64.
        assert!(p.attr("restitution").unwrap().dtype().unwrap().is::<f64>());
        assert!(p.attr("cohesive").unwrap().dtype().unwrap().is::<u8>());
        assert_eq!(p.attr("cohesive").unwrap().read_scalar::<u8>().unwrap(), 0);
        assert_eq!(p.attr("periodic").unwrap().read_scalar::<u8>().unwrap(), 1);
        assert_eq!(
            p.attr("huge").unwrap().read_scalar::<u64>().unwrap(),
            u64::MAX
        );
        assert_eq!(varlen_str(&p, "nothing"), "null");
        let nozzle: serde_json::Value = serde_json::from_str(&varlen_str(&p, "nozzle")).unwrap();
        assert_eq!(nozzle, json!({ "width": 8.0, "shape": "slot" }));
        assert_eq!(varlen_str(&p, "sizes"), "[1,2,3]");
    }

    #[test]
    fn non_ascii_strings_are_fixed_length_utf8() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("utf8.h5");
        let mut m = meta(Precision::F64);
        m.author = "Zoë Ångström".to_owned();
        H5mdWriter::create(&path, &m, layouts())
            .unwrap()
            .finish()
            .unwrap();
        let file = File::open(&path).unwrap();
        let attr = file.group("h5md/author").unwrap().attr("name").unwrap();
        assert_eq!(
            attr.dtype().unwrap().to_descriptor().unwrap(),
            TypeDescriptor::FixedUnicode("Zoë Ångström".len())
        );
        assert_eq!(
            attr.read_scalar::<FixedUnicode<64>>().unwrap().as_str(),
            "Zoë Ångström"
        );
    }

    #[test]
    fn single_precision_stores_f32() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f32.h5");
        write_file(&path, Precision::F32);
        let file = File::open(&path).unwrap();
        let pos = file.dataset("particles/jet/position/value").unwrap();
        assert!(pos.dtype().unwrap().is::<f32>());
        assert!(pos.dcpl().unwrap().fill_value_as::<f32>().unwrap().is_nan());
        let v = pos.read_raw::<f32>().unwrap();
        assert_eq!(v.len(), 18);
        assert_eq!(v[2 * 6 + 2 * 2], 2.0 + 2.0); // frame 2, slot 2, x
        assert!(v[2 * 6 + 2].is_nan()); // frame 2, slot 1 (empty)
        assert!(file
            .dataset("particles/jet/velocity/value")
            .unwrap()
            .dtype()
            .unwrap()
            .is::<f32>());
        // Extra elements stay f64.
        let av = file
            .dataset("particles/jet/angular_velocity/value")
            .unwrap();
        assert!(av.dtype().unwrap().is::<f64>());
    }

    #[test]
    fn same_calls_give_identical_files() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b) = (dir.path().join("a.h5"), dir.path().join("b.h5"));
        write_file(&a, Precision::F64);
        std::thread::sleep(std::time::Duration::from_millis(1100));
        write_file(&b, Precision::F64);
        assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    }

    /// A table of several chunks and an edge chunk, stored by the writer's own encoder,
    /// declares HDF5's shuffle and deflate filters and reads back exactly through them.
    #[test]
    fn a_table_of_several_chunks_reads_back_through_the_filters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("long.h5");
        let cols = 7;
        let rows = 2 * (CHUNK_TABLE_VALUES / cols) + 5;
        let table = Table {
            name: "long".to_owned(),
            columns: (0..cols).map(|c| format!("c{c}")).collect(),
            rows: (0..rows)
                .map(|r| {
                    (0..cols)
                        .map(|c| (r * cols + c) as f64 * 0.37 - 1e3)
                        .collect()
                })
                .collect(),
        };
        let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
        w.write_table(&table).unwrap();
        w.finish().unwrap();

        let file = File::open(&path).unwrap();
        let ds = file.dataset("observables/long").unwrap();
        assert_eq!(ds.shape(), vec![rows, cols]);
        assert_eq!(ds.chunk(), Some(vec![CHUNK_TABLE_VALUES / cols, cols]));
        let level = meta(Precision::F64).deflate_level;
        assert_eq!(
            ds.filters(),
            vec![
                hdf5::filters::Filter::Shuffle,
                hdf5::filters::Filter::Deflate(level)
            ]
        );
        let flat: Vec<f64> = table.rows.iter().flatten().copied().collect();
        assert_eq!(ds.read_raw::<f64>().unwrap(), flat);
    }

    #[test]
    fn tables_go_under_observables() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("tables.h5");
        let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
        w.write_frame(&frame(0)).unwrap();
        let exits = Table {
            name: "exits".to_owned(),
            columns: vec!["step".to_owned(), "id".to_owned(), "vx".to_owned()],
            rows: vec![vec![10.0, 3.0, 0.5], vec![20.0, 4.0, -0.25]],
        };
        w.write_table(&exits).unwrap();
        let empty = Table {
            name: "none_yet".to_owned(),
            columns: vec!["x".to_owned()],
            rows: vec![],
        };
        w.write_table(&empty).unwrap();
        // Rejected tables: repeated name, ragged rows, no columns.
        assert!(matches!(
            w.write_table(&exits),
            Err(H5mdError::Input { .. })
        ));
        let ragged = Table {
            name: "ragged".to_owned(),
            rows: vec![vec![1.0]],
            ..exits.clone()
        };
        assert!(matches!(
            w.write_table(&ragged),
            Err(H5mdError::Input { .. })
        ));
        let bare = Table {
            name: "bare".to_owned(),
            columns: vec![],
            rows: vec![],
        };
        assert!(matches!(w.write_table(&bare), Err(H5mdError::Input { .. })));
        w.write_frame(&frame(1)).unwrap();
        w.finish().unwrap();

        let file = File::open(&path).unwrap();
        let ds = file.dataset("observables/exits").unwrap();
        assert_eq!(ds.shape(), vec![2, 3]);
        assert_eq!(
            ds.read_raw::<f64>().unwrap(),
            vec![10.0, 3.0, 0.5, 20.0, 4.0, -0.25]
        );
        let cols: Vec<String> = ds
            .attr("columns")
            .unwrap()
            .read_raw::<FixedAscii<16>>()
            .unwrap()
            .iter()
            .map(|s| s.as_str().to_owned())
            .collect();
        assert_eq!(cols, ["step", "id", "vx"]);
        assert_eq!(
            file.dataset("observables/none_yet").unwrap().shape(),
            vec![0, 1]
        );
        assert!(!file.link_exists("observables/ragged"));
        assert_eq!(
            file.dataset("particles/wall/id/value").unwrap().shape(),
            vec![2, 2]
        );
    }

    #[test]
    fn bad_frames_are_rejected_whole() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("bad.h5");
        let mut w = H5mdWriter::create(&path, &meta(Precision::F64), layouts()).unwrap();
        w.write_frame(&frame(1)).unwrap();

        let mut short = frame(2);
        short.groups[1].position.pop();
        let mut dup = frame(2);
        dup.groups[0].id = vec![5, 5, -1];
        let mut negative = frame(2);
        negative.groups[0].id[0] = -2;
        let mut no_extra = frame(2);
        no_extra.groups[0].extra.clear();
        let mut one_group = frame(2);
        one_group.groups.pop();
        let mut nan_time = frame(2);
        nan_time.time = f64::NAN;
        let same_step = frame(1);
        let mut back_in_time = frame(2);
        back_in_time.time = 0.0;
        for (what, f) in [
            ("short", short),
            ("dup", dup),
            ("negative", negative),
            ("no_extra", no_extra),
            ("one_group", one_group),
            ("nan_time", nan_time),
            ("same_step", same_step),
            ("back_in_time", back_in_time),
        ] {
            match w.write_frame(&f) {
                Err(H5mdError::Input { path: p, message }) => {
                    assert_eq!(p, path, "{what}");
                    assert!(!message.is_empty());
                }
                other => panic!("{what}: {other:?}"),
            }
        }
        w.write_frame(&frame(2)).unwrap();
        w.finish().unwrap();
        let file = File::open(&path).unwrap();
        let steps = file
            .dataset("particles/jet/position/step")
            .unwrap()
            .read_raw::<i64>()
            .unwrap();
        assert_eq!(steps, vec![100, 200]);
    }

    #[test]
    fn bad_layouts_and_meta_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("never.h5");
        let mut l = layouts();
        l[0].mass.pop();
        assert!(matches!(
            H5mdWriter::create(&path, &meta(Precision::F64), l),
            Err(H5mdError::Input { .. })
        ));
        let mut l = layouts();
        l[1].name = "jet".to_owned();
        assert!(H5mdWriter::create(&path, &meta(Precision::F64), l).is_err());
        let mut l = layouts();
        l[0].extra = vec!["force".to_owned()];
        assert!(H5mdWriter::create(&path, &meta(Precision::F64), l).is_err());
        let mut m = meta(Precision::F64);
        m.deflate_level = 0;
        assert!(H5mdWriter::create(&path, &m, layouts()).is_err());
        let mut m = meta(Precision::F64);
        m.parameters = json!([1, 2]);
        assert!(H5mdWriter::create(&path, &m, layouts()).is_err());
        assert!(
            !path.exists(),
            "input errors come before the file is created"
        );

        let missing = dir.path().join("no/such/dir/x.h5");
        match H5mdWriter::create(&missing, &meta(Precision::F64), layouts()) {
            Err(e @ H5mdError::Hdf5 { .. }) => {
                assert!(e.to_string().contains("no/such/dir/x.h5"), "{e}");
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn empty_group_and_null_parameters() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("empty.h5");
        let mut m = meta(Precision::F32);
        m.parameters = serde_json::Value::Null;
        let l = vec![GroupLayout {
            name: "ghost".to_owned(),
            slots: 0,
            species: vec![],
            diameter: vec![],
            mass: vec![],
            extra: vec!["spin".to_owned()],
        }];
        let mut w = H5mdWriter::create(&path, &m, l).unwrap();
        let empty = GroupFrame {
            id: vec![],
            position: vec![],
            velocity: vec![],
            extra: vec![vec![]],
        };
        for k in 0..2 {
            w.write_frame(&Frame {
                step: k,
                time: k as f64,
                groups: vec![empty.clone()],
            })
            .unwrap();
        }
        w.finish().unwrap();
        let file = File::open(&path).unwrap();
        assert_eq!(
            file.dataset("particles/ghost/position/value")
                .unwrap()
                .shape(),
            vec![2, 0, 2]
        );
        assert_eq!(
            file.dataset("particles/ghost/spin/step")
                .unwrap()
                .read_raw::<i64>()
                .unwrap(),
            [0, 1]
        );
        assert_eq!(
            file.dataset("particles/ghost/species").unwrap().shape(),
            vec![0]
        );
        assert!(file
            .group("parameters")
            .unwrap()
            .attr_names()
            .unwrap()
            .is_empty());
    }

    #[test]
    fn frames_read_with_another_layout_are_an_error_not_a_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("f.h5");
        write_file(&path, Precision::F64);
        let back = read_frames(&path, &layouts()).unwrap();
        assert_eq!(back.len(), 3);
        assert_eq!(back[2].groups[0].id, vec![10, -1, 12]);
        // The error of reading with group `g` given `slots` slots.
        let refused = |g: usize, slots: usize, want: &str| {
            let mut l = layouts();
            l[g].slots = slots;
            let e = read_frames(&path, &l).unwrap_err().to_string();
            assert!(e.contains(want), "{e}");
            assert!(e.contains(&path.display().to_string()), "{e}");
        };
        // More slots than stored: the id dataset is the first too short.
        refused(
            0,
            4,
            "particles/jet/id/value holds 9 values where 3 frames of 4 slots need 12",
        );
        // Fewer slots: the lengths disagree the other way.
        refused(
            1,
            1,
            "particles/wall/id/value holds 6 values where 3 frames of 1 slots need 3",
        );
        // An extra element stored for one group, asked for as another's: missing, an HDF5 error.
        let mut extra = layouts();
        extra[1].extra = vec!["angular_velocity".to_owned()];
        assert!(read_frames(&path, &extra).is_err());
    }

    /// `layouts()` with a third group wider than one chunk, and frame `k` of it.
    pub(crate) fn wide() -> (Vec<GroupLayout>, impl Fn(usize) -> Frame) {
        let n = CHUNK_SLOTS + 5;
        let mut l = layouts();
        l.push(GroupLayout {
            name: "many".to_owned(),
            slots: n,
            species: vec![0; n],
            diameter: vec![1.0; n],
            mass: vec![1.0; n],
            extra: vec![],
        });
        let f = move |k: usize| {
            let mut f = frame(k);
            let kf = k as f64;
            f.groups.push(GroupFrame {
                id: (0..n as i64)
                    .map(|i| if i % 7 == k as i64 { -1 } else { i })
                    .collect(),
                position: (0..n)
                    .map(|i| [(i as f64).sqrt() + kf, -kf / 3.0])
                    .collect(),
                velocity: (0..n).map(|i| [1.0 / (i as f64 + 1.0), kf]).collect(),
                extra: vec![],
            });
            f
        };
        (l, f)
    }

    #[test]
    fn sink_writes_on_its_thread() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("sink.h5");
        let sink = FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()).unwrap();
        for k in 0..3 {
            sink.send(frame(k)).unwrap();
        }
        sink.send_table(Table {
            name: "exits".to_owned(),
            columns: vec!["t".to_owned()],
            rows: vec![vec![1.5]],
        })
        .unwrap();
        sink.finish().unwrap();

        // Same content as the direct writer (plus the table).
        let file = File::open(&path).unwrap();
        let ids = file
            .dataset("particles/jet/id/value")
            .unwrap()
            .read_raw::<i64>()
            .unwrap();
        assert_eq!(ids, vec![10, 11, 12, 10, 11, 12, 10, -1, 12]);
        assert_eq!(
            file.dataset("observables/exits")
                .unwrap()
                .read_raw::<f64>()
                .unwrap(),
            [1.5]
        );
    }

    #[test]
    fn sink_reports_creation_errors_from_spawn() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing/sink.h5");
        match FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()) {
            Err(H5mdError::Hdf5 { path: p, .. }) => assert_eq!(p, path),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn sink_reports_a_failed_thread() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("fail.h5");
        let sink = FrameSink::spawn(path.clone(), meta(Precision::F64), layouts()).unwrap();
        sink.send(frame(0)).unwrap();
        let mut bad = frame(1);
        bad.groups.pop();
        sink.send(bad).unwrap();
        // The thread stops at the bad frame: a later send sees its error (at the latest once
        // the channel has no room left, which the thread no longer drains).
        let mut seen = None;
        for k in 2..(4 + SINK_CAPACITY as i64) {
            let f = Frame {
                step: 100 * k,
                ..frame(2)
            };
            if let Err(e) = sink.send(f) {
                seen = Some(e);
                break;
            }
        }
        assert!(matches!(seen, Some(H5mdError::Input { .. })), "{seen:?}");
        match sink.finish() {
            Err(H5mdError::Input { path: p, message }) => {
                assert_eq!(p, path);
                assert!(message.contains("groups"), "{message}");
            }
            other => panic!("{other:?}"),
        }
        // The frame before the failure is in the file, which is closed and readable.
        let file = File::open(&path).unwrap();
        assert_eq!(
            file.dataset("particles/jet/id/value").unwrap().shape(),
            vec![1, 3]
        );
    }
}
