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
use std::sync::Arc;

use hdf5::types::{FixedAscii, FixedUnicode, TypeDescriptor, VarLenUnicode};
use hdf5::{Attribute, Dataset, Extent, File, Group, H5Type, Location, SimpleExtents};

use super::encode::{chunking, EncodedFrame, FrameEncoder};
use super::sink::{FrameSink, FrameStore};
use super::{
    check_fixed_string, check_name, input, json_kind, Fail, FileMeta, Frame, GroupLayout,
    H5mdError, Precision, Table, DIM, MAX_FIXED_STRING, R,
};

impl From<hdf5::Error> for Fail {
    fn from(e: hdf5::Error) -> Self {
        Self::Hdf5(Arc::new(e))
    }
}

/// The H5MD version the files conform to.
const H5MD_VERSION: [i32; 2] = [1, 1];
/// Frames per chunk of the `step` and `time` datasets.
const CHUNK_FRAMES: usize = 1024;
/// Rows of about this many values make one chunk of a table dataset.
pub(super) const CHUNK_TABLE_VALUES: usize = 16384;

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
    /// [`SegmentWriter`] wrote with the same layouts and storage): the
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
    ///
    /// [`SegmentWriter`]: super::segment::SegmentWriter
    pub fn append_segment(&mut self, path: &Path) -> Result<(), H5mdError> {
        if self.poisoned {
            return Err(H5mdError::Poisoned {
                path: self.path.clone(),
            });
        }
        let frames = super::segment::read(path, &self.encoder)?;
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
        flushed.and(closed).map_err(|source| H5mdError::Hdf5 {
            path,
            source: Arc::new(source),
        })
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

// The sink of an H5MD file is started here, beside its writer, so that the sink's own file
// knows nothing of HDF5.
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
}
