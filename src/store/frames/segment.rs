//! A job's frame segments: the frames written between two checkpoints, kept as a plain file
//! of the chunks `frames.h5` stores, and joined into it when the job ends
//! ([`H5mdWriter::append_segment`](super::h5md::H5mdWriter::append_segment)).
//!
//! The frame writer's thread checks and encodes each frame as the HDF5 file's filters would
//! (shuffle, then deflate) and appends its chunks to the segment as one record; the join
//! stores them in `frames.h5` whole, neither decoded nor encoded again. A segment costs an
//! open file and its records. (Each segment used to be an H5MD file of its own: created with
//! its whole structure, finished, and opened again by the join, some milliseconds of HDF5
//! work per checkpoint.)
//!
//! # Format
//!
//! ```text
//! file     magic "GJFRSEG\x01" (8 bytes) | header | frame record … | end record
//! record   kind u8 | body length u64 | body | XXH3-64 of kind, length and body (u64)
//! header   kind 0: format version u32 (1) | storage key (the rest of the body)
//! frame    kind 1: step i64 | time f64 | chunks n u32 | n × chunk size u32 | the chunks
//! end      kind 2: frames u64 (the frame records before it)
//! ```
//!
//! Numbers are little-endian. The storage key says what makes two files' chunks
//! interchangeable: the precision, the deflate level, the slots per chunk, and per group its
//! slots and extra elements. A chunk is stored with every filter applied (filter mask 0).
//!
//! Reading never panics on arbitrary bytes, and refuses, naming the file: a file that does
//! not start with the magic and a header, a record whose length passes the end of the file
//! or whose hash does not match, a header of another format version or storage key, a frame
//! without the layout's number of chunks or whose sizes do not add up to its bytes, a file
//! without its end record (torn) or with anything after it, and an end record whose count
//! is not the frames before it.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::encode::{EncodedFrame, FrameEncoder};
use super::sink::{FrameSink, FrameStore};
use super::{Fail, FileMeta, Frame, GroupLayout, H5mdError, Table};

/// The eight bytes every segment starts with.
pub const MAGIC: [u8; 8] = *b"GJFRSEG\x01";
/// The segment format version this module writes and reads.
pub const FORMAT_VERSION: u32 = 1;
/// The file name extension of a frame segment.
pub const EXTENSION: &str = "chunks";

const HEADER: u8 = 0;
const FRAME: u8 = 1;
const END: u8 = 2;
/// Bytes around a record's body: kind, length, hash.
const FRAMING: usize = 1 + 8 + 8;

/// Writes one segment: the header at creation, a record per frame, the end record at
/// [`FrameStore::finish`]. Run it on a thread of its own with [`sink`].
pub struct SegmentWriter {
    path: PathBuf,
    out: std::io::BufWriter<std::fs::File>,
    encoder: FrameEncoder,
    encoded: EncodedFrame,
    /// The record being written, up to its chunks.
    record: Vec<u8>,
    frames: u64,
}

impl std::fmt::Debug for SegmentWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SegmentWriter")
            .field("path", &self.path)
            .field("frames", &self.frames)
            .finish_non_exhaustive()
    }
}

impl SegmentWriter {
    /// Create (truncate) the segment `path` for frames of `meta`'s storage and `layouts`
    /// (only the precision and the deflate level of `meta` matter: the rest goes into the
    /// joined file).
    ///
    /// # Errors
    ///
    /// [`H5mdError::Input`] for metadata or layouts no H5MD file could take (as
    /// [`H5mdWriter::create`](super::h5md::H5mdWriter::create) checks them, before the
    /// file is touched); [`H5mdError::Io`] when the file cannot be created or written.
    pub fn create(
        path: &Path,
        meta: &FileMeta,
        layouts: &[GroupLayout],
    ) -> Result<Self, H5mdError> {
        let encoder = FrameEncoder::new(meta, layouts).map_err(|e| e.at(path))?;
        let file = std::fs::File::create(path).map_err(|e| io(path, e))?;
        let mut w = Self {
            path: path.to_path_buf(),
            out: std::io::BufWriter::with_capacity(1 << 16, file),
            encoder,
            encoded: EncodedFrame::default(),
            record: Vec::new(),
            frames: 0,
        };
        w.out.write_all(&MAGIC).map_err(|e| io(path, e))?;
        let key = w.encoder.storage_key();
        let head = |r: &mut Vec<u8>| r.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
        write_record(&mut w.out, &mut w.record, HEADER, head, &key).map_err(|e| io(path, e))?;
        Ok(w)
    }
}

/// Writes one record of `kind` to `out`: its body is what `head` appends to the buffer
/// `buf`, then `tail` (written from where it is, not copied).
fn write_record(
    out: &mut impl Write,
    buf: &mut Vec<u8>,
    kind: u8,
    head: impl FnOnce(&mut Vec<u8>),
    tail: &[u8],
) -> std::io::Result<()> {
    buf.clear();
    buf.push(kind);
    buf.extend_from_slice(&[0; 8]);
    head(buf);
    let len = (buf.len() - 9 + tail.len()) as u64;
    buf[1..9].copy_from_slice(&len.to_le_bytes());
    let mut hash = xxhash_rust::xxh3::Xxh3::new();
    hash.update(buf);
    hash.update(tail);
    out.write_all(buf)?;
    out.write_all(tail)?;
    out.write_all(&hash.digest().to_le_bytes())
}

impl FrameStore for SegmentWriter {
    /// Checks the frame as an H5MD file would, encodes its chunks and appends them.
    fn write_frame(&mut self, frame: &Frame) -> Result<(), H5mdError> {
        let input = |message| H5mdError::Input {
            path: self.path.clone(),
            message,
        };
        self.encoder.check(frame).map_err(input)?;
        self.encoder
            .encode(frame, &mut self.encoded)
            .map_err(|e| e.at(&self.path))?;
        let f = &self.encoded;
        let head = |r: &mut Vec<u8>| {
            r.extend_from_slice(&f.step.to_le_bytes());
            r.extend_from_slice(&f.time.to_le_bytes());
            let n = u32::try_from(f.sizes.len()).expect("a frame has fewer than 2^32 chunks");
            r.extend_from_slice(&n.to_le_bytes());
            for s in &f.sizes {
                r.extend_from_slice(&s.to_le_bytes());
            }
        };
        write_record(&mut self.out, &mut self.record, FRAME, head, &f.bytes)
            .map_err(|e| io(&self.path, e))?;
        self.frames += 1;
        Ok(())
    }

    /// A segment holds frames only: tables go into the joined file.
    fn write_table(&mut self, table: &Table) -> Result<(), H5mdError> {
        Err(H5mdError::Input {
            path: self.path.clone(),
            message: format!(
                "table {}: a frame segment holds frames only (tables go into the joined file)",
                table.name
            ),
        })
    }

    /// Writes the end record and flushes the file (the caller syncs it).
    fn finish(mut self) -> Result<(), H5mdError> {
        let count = self.frames.to_le_bytes();
        write_record(&mut self.out, &mut self.record, END, |_| {}, &count)
            .map_err(|e| io(&self.path, e))?;
        let path = self.path;
        self.out
            .into_inner()
            .map(drop)
            .map_err(|e| io(&path, e.into_error()))
    }
}

/// A writer thread for the segment `path` (see [`SegmentWriter::create`]).
///
/// # Errors
///
/// Those of [`SegmentWriter::create`] and [`FrameSink::spawn_with`].
pub fn sink(
    path: PathBuf,
    meta: FileMeta,
    layouts: Vec<GroupLayout>,
) -> Result<FrameSink, H5mdError> {
    let at = path.clone();
    FrameSink::spawn_with(path, move || SegmentWriter::create(&at, &meta, &layouts))
}

fn io(path: &Path, source: std::io::Error) -> H5mdError {
    H5mdError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Reads every frame of the segment `path` for a file whose encoder is `encoder` (its
/// storage key and chunks per frame), checking all of the segment (see the module's docs).
///
/// # Errors
///
/// [`H5mdError::Io`] when the file cannot be read; [`H5mdError::Input`] saying what is
/// wrong with a file that is not a whole segment of this storage.
pub(crate) fn read(path: &Path, encoder: &FrameEncoder) -> Result<Vec<EncodedFrame>, H5mdError> {
    let bytes = std::fs::read(path).map_err(|e| io(path, e))?;
    parse(&bytes, &encoder.storage_key(), encoder.chunks_per_frame()).map_err(|message| {
        H5mdError::Input {
            path: path.to_path_buf(),
            message,
        }
    })
}

/// The steps of the frames in the segment `path`, checked whole (see the module's docs), for
/// files of `meta`'s storage and `layouts`: what a resume checks of the segments it keeps.
///
/// # Errors
///
/// [`H5mdError::Io`] when the file cannot be read; [`H5mdError::Input`] saying what is
/// wrong with a file that is not a whole segment of this storage, or for metadata or
/// layouts no file could take.
pub fn read_steps(
    path: &Path,
    meta: &FileMeta,
    layouts: &[GroupLayout],
) -> Result<Vec<i64>, H5mdError> {
    let encoder = FrameEncoder::new(meta, layouts).map_err(|e: Fail| e.at(path))?;
    Ok(read(path, &encoder)?.iter().map(|f| f.step).collect())
}

/// Little-endian numbers at the front of a byte slice.
struct Cursor<'a>(&'a [u8]);

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let (head, rest) = (self.0.get(..n)?, self.0.get(n..)?);
        self.0 = rest;
        Some(head)
    }
    fn u32(&mut self) -> Option<u32> {
        Some(u32::from_le_bytes(self.take(4)?.try_into().ok()?))
    }
    fn u64(&mut self) -> Option<u64> {
        Some(u64::from_le_bytes(self.take(8)?.try_into().ok()?))
    }
}

/// The frames of a segment's bytes, for the storage `key` and `chunks` chunks per frame; on
/// failure, what is wrong.
fn parse(bytes: &[u8], key: &[u8], chunks: usize) -> Result<Vec<EncodedFrame>, String> {
    let torn = "it ends inside a record (torn: its writer stopped before finishing it)";
    if bytes.get(..MAGIC.len()) != Some(&MAGIC[..]) {
        return Err(if bytes.len() < MAGIC.len() && MAGIC.starts_with(bytes) {
            torn.to_owned()
        } else {
            "it does not start with the bytes of a granjet frame segment".to_owned()
        });
    }
    let mut c = Cursor(&bytes[MAGIC.len()..]);
    let mut frames = Vec::new();
    let mut header = false;
    loop {
        let at = bytes.len() - c.0.len();
        if c.0.is_empty() {
            return Err(
                "it has no end record (torn: its writer stopped before finishing it)".into(),
            );
        }
        let kind = c.take(1).ok_or(torn)?[0];
        let len = c.u64().ok_or(torn)?;
        let body = usize::try_from(len)
            .ok()
            .and_then(|n| c.take(n))
            .ok_or(torn)?;
        let hash = c.u64().ok_or(torn)?;
        let record = &bytes[at..at + FRAMING - 8 + body.len()];
        if xxhash_rust::xxh3::xxh3_64(record) != hash {
            return Err(format!(
                "the record at byte {at} does not match its checksum (altered or damaged)"
            ));
        }
        let mut b = Cursor(body);
        match kind {
            HEADER if !header => {
                let version = b.u32().ok_or("its header is cut short")?;
                if version != FORMAT_VERSION {
                    return Err(format!(
                        "it is of segment format {version}; this granjet reads format \
                         {FORMAT_VERSION}"
                    ));
                }
                if b.0 != key {
                    return Err("it was written for another storage (precision, deflate \
                                level or layout) than the file it is read for"
                        .into());
                }
                header = true;
            }
            HEADER => return Err(format!("the record at byte {at} is a second header")),
            _ if !header => return Err("it does not start with a header record".into()),
            FRAME => {
                let frame = (|| {
                    let step = i64::from_le_bytes(b.take(8)?.try_into().ok()?);
                    let time = f64::from_le_bytes(b.take(8)?.try_into().ok()?);
                    let n = usize::try_from(b.u32()?).ok()?;
                    let sizes: Vec<u32> = (0..n).map(|_| b.u32()).collect::<Option<_>>()?;
                    let total: u64 = sizes.iter().map(|&s| u64::from(s)).sum();
                    (n == chunks && total == b.0.len() as u64).then(|| EncodedFrame {
                        step,
                        time,
                        sizes,
                        bytes: b.0.to_vec(),
                    })
                })();
                frames.push(frame.ok_or_else(|| {
                    format!(
                        "frame record {} does not hold the {chunks} chunks of the layout",
                        frames.len()
                    )
                })?);
            }
            END => {
                let count = b.u64().filter(|_| b.0.is_empty());
                if count != Some(frames.len() as u64) {
                    return Err(format!(
                        "its end record does not count the {} frames before it",
                        frames.len()
                    ));
                }
                if !c.0.is_empty() {
                    return Err(format!("{} bytes follow its end record", c.0.len()));
                }
                return Ok(frames);
            }
            k => return Err(format!("the record at byte {at} is of unknown kind {k}")),
        }
    }
}

#[cfg(test)]
mod tests;
