//! Per-job telemetry in [MCAP](https://mcap.dev/spec) files.
//!
//! A job logs four topics, each a JSON-encoded message (`message_encoding = "json"`) with a
//! self-contained JSON Schema (`schema encoding = "jsonschema"`, draft 2020-12, no `$ref`), so
//! Foxglove and the official MCAP readers decode and plot them without any granjet code:
//!
//! | topic         | message           | schema name             | schema file                                   |
//! |---------------|-------------------|-------------------------|-----------------------------------------------|
//! | `/energy`     | [`EnergyMsg`]     | `granjet.EnergyMsg`     | `schemas/telemetry/energy.schema.json`        |
//! | `/grains`     | [`GrainsMsg`]     | `granjet.GrainsMsg`     | `schemas/telemetry/grains.schema.json`        |
//! | `/tg_center`  | [`TgMsg`]         | `granjet.TgMsg`         | `schemas/telemetry/tg_center.schema.json`     |
//! | `/checkpoint` | [`CheckpointMsg`] | `granjet.CheckpointMsg` | `schemas/telemetry/checkpoint.schema.json`    |
//!
//! A message's bytes are `serde_json::to_vec` of the struct: its fields in declaration order.
//! Non-finite floats come out as JSON `null` (serde_json's rule), which the schemas (`"number"`)
//! do not admit; the simulation's health checks stop a job before that can happen.
//!
//! # Time
//!
//! MCAP times are unsigned nanoseconds, and a run starts at the negative simulated time
//! `t = -0.5`, so every message gets `log_time = publish_time = round((t + 1000) · 1e9)`
//! ([`TIME_OFFSET`], [`log_time`], [`sim_time`]): a time axis in Foxglove reads as
//! `1000 s + t`. A time for which this is not a valid `u64` (non-finite, or `t < -1000`) is
//! rejected with [`TelemetryError::Time`].
//!
//! # Segments
//!
//! A job writes its telemetry in segments, one file per segment: a new segment after every
//! checkpoint, and on resume the segments newer than the checkpoint are discarded.
//! [`TelemetryWriter`] writes one segment, [`read_all`] reads one back, and [`join`] joins
//! segments into one file. Message sequence numbers count per channel from 0 in every file,
//! so joining segments gives the very bytes of a single file written with all the messages.
//! A job's segments ([`TelemetryWriter::create_segment`]) store their chunks uncompressed:
//! only the join reads them, and it compresses the file it writes.
//!
//! # Determinism
//!
//! The same calls give byte-identical files: no clock value is written anywhere; the four
//! schemas and channels are registered up front in a fixed order (ids 1 to 4); and chunks are
//! compressed (but a segment's) with zstd at level 3 on the calling thread (`compression_threads = 0`; mcap's
//! default starts zstd worker threads, one per physical CPU, outside rayon's pool). Single-
//! threaded zstd output depends only on the input bytes, the level and the zstd version, which
//! Cargo.lock fixes. Chunks close at a fixed uncompressed size (768 KiB), a function of the
//! message bytes only. Every option that shapes the bytes is set explicitly.
//!
//! mcap 0.24 writes the summary section's copies of the schema and channel records in the
//! iteration order of a `HashMap` with a randomly seeded hasher, so [`TelemetryWriter::finish`]
//! puts them back into id order and recomputes the summary CRC. Each group keeps its length,
//! so the summary offsets stay valid. The result is a standard, fully indexed MCAP file.
//! The metadata index records (one per Metadata record, see [`Provenance`]) come from a
//! `Vec` in write order, and the record's map is a `BTreeMap` written in key order: they
//! need no sorting, and the hand sort leaves every run but schemas and channels as written.

use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::{self, BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use mcap::records::{op, MessageHeader, Metadata, Record as McapRecord};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::{Compression, McapError, WriteOptions, Writer};
use serde::{Deserialize, Serialize};

/// Topic of [`EnergyMsg`].
pub const TOPIC_ENERGY: &str = "/energy";
/// Topic of [`GrainsMsg`].
pub const TOPIC_GRAINS: &str = "/grains";
/// Topic of [`TgMsg`].
pub const TOPIC_TG_CENTER: &str = "/tg_center";
/// Topic of [`CheckpointMsg`].
pub const TOPIC_CHECKPOINT: &str = "/checkpoint";

/// Seconds added to the simulated time before it becomes an MCAP time, so that the run's
/// negative start time (`t = -0.5`) maps to a non-negative count of nanoseconds.
pub const TIME_OFFSET: f64 = 1000.0;

/// MCAP `log_time` (and `publish_time`) of simulated time `t`: `round((t + 1000) · 1e9)`
/// nanoseconds; `None` if that is not a `u64` (`t` non-finite, below -1000 or above ~1.8e10).
pub fn log_time(t: f64) -> Option<u64> {
    let ns = ((t + TIME_OFFSET) * 1e9).round();
    // 2^64 is exact in f64; NaN fails both comparisons.
    (0.0..18_446_744_073_709_551_616.0)
        .contains(&ns)
        .then_some(ns as u64)
}

/// Simulated time of an MCAP `log_time`: the inverse of [`log_time`], up to its rounding to
/// whole nanoseconds.
pub fn sim_time(log_time: u64) -> f64 {
    log_time as f64 / 1e9 - TIME_OFFSET
}

/// Errors of telemetry files; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum TelemetryError {
    /// Creating, writing, syncing or reading the file failed.
    #[error("telemetry file {}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The error of the operating system.
        source: io::Error,
    },
    /// The MCAP library rejected a write, or could not read the file (bad magic, CRC
    /// mismatch, truncated record, …).
    #[error("telemetry file {}: MCAP: {source}", path.display())]
    Mcap {
        /// The file.
        path: PathBuf,
        /// What the MCAP library reported.
        source: McapError,
    },
    /// An earlier failed write gave the writer up (see [`TelemetryWriter`]), so the segment
    /// takes no more data.
    #[error(
        "telemetry file {}: MCAP: an earlier write failed; the segment takes no more data",
        path.display()
    )]
    Poisoned {
        /// The file.
        path: PathBuf,
    },
    /// A message could not be encoded to, or decoded from, JSON.
    #[error("telemetry file {}: topic {topic}: JSON: {source}", path.display())]
    Json {
        /// The file.
        path: PathBuf,
        /// The message's topic.
        topic: String,
        /// What serde_json reported.
        source: serde_json::Error,
    },
    /// A message's simulated time has no MCAP time (see [`log_time`]); nothing was written.
    #[error(
        "telemetry file {}: topic {topic}: simulated time {t} has no MCAP log time \
         (needs a finite t >= -{TIME_OFFSET})",
        path.display()
    )]
    Time {
        /// The file.
        path: PathBuf,
        /// The message's topic.
        topic: &'static str,
        /// The rejected simulated time.
        t: f64,
    },
    /// The file is a valid MCAP file but not granjet telemetry as this build writes it
    /// (unknown topic, other encoding or schema), or its layout is not what the writer
    /// expects.
    #[error("telemetry file {}: {message}", path.display())]
    Format {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// The parts of the mechanical energy at one step (topic `/energy`), in `m u0²`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EnergyMsg {
    /// Simulated time (d/u0).
    pub t: f64,
    /// Steps taken since the start of the run.
    pub step: u64,
    /// `Σ ½ m v²`.
    pub kinetic: f64,
    /// `Σ ½ I ω²`.
    pub rotational: f64,
    /// Elastic energy in the contacts.
    pub contacts: f64,
    /// Elastic energy of the tethers.
    pub tethers: f64,
    /// Elastic energy of the bonds.
    pub bonds: f64,
    /// Potential of the constant body forces, `−Σ F·x`.
    pub body: f64,
    /// Kinetic plus rotational energy carried away at the exits, cumulative.
    pub exited: f64,
    /// Energy dissipated by dashpots and friction, cumulative.
    pub dissipated: f64,
    /// Mechanical energy in the system: kinetic + rotational + contacts + tethers + bonds +
    /// body.
    pub total: f64,
}

/// Grain and contact counts and the overlap indicator at one step (topic `/grains`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GrainsMsg {
    /// Simulated time (d/u0).
    pub t: f64,
    /// Steps taken since the start of the run.
    pub step: u64,
    /// Grains in the system.
    pub grains: u64,
    /// Contacts (touching pairs) at the last force evaluation.
    pub contacts: u64,
    /// Largest overlap since the start, over the smaller diameter of the pair.
    pub max_overlap: f64,
    /// Grains deleted at the exits, cumulative.
    pub exits: u64,
}

/// Granular temperature in the (a)-layer centre bin at one step (topic `/tg_center`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TgMsg {
    /// Simulated time (d/u0).
    pub t: f64,
    /// Steps taken since the start of the run.
    pub step: u64,
    /// Granular temperature (u0²).
    pub tg: f64,
    /// Grain samples averaged into `tg`.
    pub samples: u64,
}

/// A checkpoint was written at this step (topic `/checkpoint`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMsg {
    /// Simulated time (d/u0).
    pub t: f64,
    /// Steps taken since the start of the run.
    pub step: u64,
    /// The checkpoint file.
    pub file: String,
}

/// The header's `library` of a file written without [`Provenance`] (a job's segments, a
/// [`TelemetryWriter::create`] file): where this module is, the engine's version is not
/// known, so it names the package's version.
const PACKAGE_LIBRARY: &str = concat!("granjet-", env!("CARGO_PKG_VERSION"));

/// Name of the Metadata record a joined job file carries ([`Provenance`]).
pub const METADATA_NAME: &str = "granjet";

/// Where a job's joined telemetry comes from, given by the engine (this layer knows neither
/// the build nor the job). [`join`] writes it as the Metadata record [`METADATA_NAME`], whose
/// keys are the field names, and names `granjet <engine_version>` in the header.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Provenance {
    /// The job's id, as in its `DONE`.
    pub job_id: String,
    /// The engine's version (`git describe` of the build).
    pub engine_version: String,
    /// The physics version the job ran with.
    pub physics_version: String,
    /// SHA-256 of the build's Cargo.lock, `sha256:<hex>`.
    pub cargo_lock_sha256: String,
    /// The resolved job, as JSON.
    pub job: String,
}

impl Provenance {
    /// The record's key-value map (sorted by key, as MCAP writes a map).
    pub fn to_map(&self) -> BTreeMap<String, String> {
        [
            ("job_id", &self.job_id),
            ("engine_version", &self.engine_version),
            ("physics_version", &self.physics_version),
            ("cargo_lock_sha256", &self.cargo_lock_sha256),
            ("job", &self.job),
        ]
        .into_iter()
        .map(|(k, v)| (k.to_string(), v.clone()))
        .collect()
    }
}

/// One topic: its name, schema name and schema text.
struct TopicSpec {
    topic: &'static str,
    schema_name: &'static str,
    schema: &'static str,
}

/// The topics in registration order: index `i` has schema id and channel id `i + 1`.
const TOPICS: [TopicSpec; 4] = [
    TopicSpec {
        topic: TOPIC_ENERGY,
        schema_name: "granjet.EnergyMsg",
        schema: include_str!("../../schemas/telemetry/energy.schema.json"),
    },
    TopicSpec {
        topic: TOPIC_GRAINS,
        schema_name: "granjet.GrainsMsg",
        schema: include_str!("../../schemas/telemetry/grains.schema.json"),
    },
    TopicSpec {
        topic: TOPIC_TG_CENTER,
        schema_name: "granjet.TgMsg",
        schema: include_str!("../../schemas/telemetry/tg_center.schema.json"),
    },
    TopicSpec {
        topic: TOPIC_CHECKPOINT,
        schema_name: "granjet.CheckpointMsg",
        schema: include_str!("../../schemas/telemetry/checkpoint.schema.json"),
    },
];
const ENERGY: usize = 0;
const GRAINS: usize = 1;
const TG_CENTER: usize = 2;
const CHECKPOINT: usize = 3;

const MESSAGE_ENCODING: &str = "json";
const SCHEMA_ENCODING: &str = "jsonschema";

/// The embedded schemas as `(MCAP schema name, JSON Schema text)`, in registration order
/// (`/energy`, `/grains`, `/tg_center`, `/checkpoint`).
pub fn schemas() -> Vec<(&'static str, &'static str)> {
    TOPICS.iter().map(|s| (s.schema_name, s.schema)).collect()
}

/// The writer's options; every one that shapes the bytes is spelled out, none left to a
/// library default. `library` goes into the header.
/// The writer's options; `compression` of the chunks: zstd for a file that stays, none for
/// a segment (which only the join reads, decompressing what it compressed).
fn write_options(compression: Option<Compression>, library: &str) -> WriteOptions {
    WriteOptions::new()
        .profile("")
        .library(library)
        .compression(compression)
        .compression_level(3)
        .compression_threads(0)
        .use_chunks(true)
        .chunk_size(Some(768 * 1024))
        .disable_seeking(false)
        .emit_summary_records(true)
        .emit_summary_offsets(true)
        .emit_message_indexes(true)
        .emit_metadata_indexes(true)
        .calculate_chunk_crcs(true)
        .calculate_data_section_crc(true)
        .calculate_summary_section_crc(true)
}

fn io_err(path: &Path) -> impl FnOnce(io::Error) -> TelemetryError + '_ {
    move |source| TelemetryError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn mcap_err(path: &Path) -> impl FnOnce(McapError) -> TelemetryError + '_ {
    move |e| match e {
        McapError::Io(source) => TelemetryError::Io {
            path: path.to_path_buf(),
            source,
        },
        source => TelemetryError::Mcap {
            path: path.to_path_buf(),
            source,
        },
    }
}

fn format_err(path: &Path, message: String) -> TelemetryError {
    TelemetryError::Format {
        path: path.to_path_buf(),
        message,
    }
}

/// Writes one telemetry segment file.
///
/// Dropping a writer without [`finish`](Self::finish) still finishes the file (the same
/// bytes), but ignores errors and does not fsync. After a failed write the writer takes
/// no more data, and `finish` returns an error.
pub struct TelemetryWriter {
    path: PathBuf,
    /// `Some` until the file is finished.
    writer: Option<Writer<BufWriter<File>>>,
    /// Channel id of each topic.
    channels: [u16; 4],
    /// Next sequence number of each topic.
    sequence: [u32; 4],
}

impl TelemetryWriter {
    /// Create (truncate) a telemetry file, its chunks compressed (zstd, level 3); registers
    /// the four schemas and channels up front in a fixed order.
    pub fn create(path: &Path) -> Result<Self, TelemetryError> {
        Self::create_with(path, Some(Compression::Zstd), PACKAGE_LIBRARY)
    }

    /// Create (truncate) a job's segment file, as [`create`](Self::create) but with its
    /// chunks stored uncompressed: [`join`] reads every segment back and compresses the
    /// joined file, so compressing a segment would be work thrown away.
    pub fn create_segment(path: &Path) -> Result<Self, TelemetryError> {
        Self::create_with(path, None, PACKAGE_LIBRARY)
    }

    fn create_with(
        path: &Path,
        compression: Option<Compression>,
        library: &str,
    ) -> Result<Self, TelemetryError> {
        // Read access too: `finish` reads the summary back to put it in order.
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(true)
            .open(path)
            .map_err(io_err(path))?;
        let mut writer = write_options(compression, library)
            .create(BufWriter::new(file))
            .map_err(mcap_err(path))?;
        let mut channels = [0u16; 4];
        let mut register = || -> Result<(), McapError> {
            for (spec, channel) in TOPICS.iter().zip(&mut channels) {
                let schema =
                    writer.add_schema(spec.schema_name, SCHEMA_ENCODING, spec.schema.as_bytes())?;
                *channel =
                    writer.add_channel(schema, spec.topic, MESSAGE_ENCODING, &BTreeMap::new())?;
            }
            Ok(())
        };
        if let Err(e) = register() {
            abandon(writer);
            return Err(mcap_err(path)(e));
        }
        Ok(Self {
            path: path.to_path_buf(),
            writer: Some(writer),
            channels,
            sequence: [0; 4],
        })
    }

    /// Log an energy message on `/energy` at its time `m.t`.
    pub fn energy(&mut self, m: &EnergyMsg) -> Result<(), TelemetryError> {
        self.message(ENERGY, m.t, m)
    }

    /// Log a grains message on `/grains` at its time `m.t`.
    pub fn grains(&mut self, m: &GrainsMsg) -> Result<(), TelemetryError> {
        self.message(GRAINS, m.t, m)
    }

    /// Log a granular-temperature message on `/tg_center` at its time `m.t`.
    pub fn tg_center(&mut self, m: &TgMsg) -> Result<(), TelemetryError> {
        self.message(TG_CENTER, m.t, m)
    }

    /// Log a checkpoint message on `/checkpoint` at its time `m.t`.
    pub fn checkpoint(&mut self, m: &CheckpointMsg) -> Result<(), TelemetryError> {
        self.message(CHECKPOINT, m.t, m)
    }

    fn message<T: Serialize>(&mut self, k: usize, t: f64, m: &T) -> Result<(), TelemetryError> {
        let topic = TOPICS[k].topic;
        let time = log_time(t).ok_or_else(|| TelemetryError::Time {
            path: self.path.clone(),
            topic,
            t,
        })?;
        let data = serde_json::to_vec(m).map_err(|source| TelemetryError::Json {
            path: self.path.clone(),
            topic: topic.into(),
            source,
        })?;
        self.raw(k, time, time, &data)
    }

    /// Write encoded message bytes on topic `k`, with the next sequence number.
    fn raw(
        &mut self,
        k: usize,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<(), TelemetryError> {
        let writer = self
            .writer
            .as_mut()
            .ok_or_else(|| failed_before(&self.path))?;
        let header = MessageHeader {
            channel_id: self.channels[k],
            sequence: self.sequence[k],
            log_time,
            publish_time,
        };
        if let Err(e) = writer.write_to_known_channel(&header, data) {
            if let Some(w) = self.writer.take() {
                abandon(w);
            }
            return Err(mcap_err(&self.path)(e));
        }
        self.sequence[k] = self.sequence[k].wrapping_add(1);
        Ok(())
    }

    /// Write a Metadata record (which closes the open chunk) and its index.
    fn metadata(
        &mut self,
        name: &str,
        map: BTreeMap<String, String>,
    ) -> Result<(), TelemetryError> {
        let writer = self
            .writer
            .as_mut()
            .ok_or_else(|| failed_before(&self.path))?;
        let record = Metadata {
            name: name.to_string(),
            metadata: map,
        };
        if let Err(e) = writer.write_metadata(&record) {
            if let Some(w) = self.writer.take() {
                abandon(w);
            }
            return Err(mcap_err(&self.path)(e));
        }
        Ok(())
    }

    /// Finish the file (summary, footer), flush and fsync it.
    pub fn finish(mut self) -> Result<(), TelemetryError> {
        let writer = self
            .writer
            .take()
            .ok_or_else(|| failed_before(&self.path))?;
        let file = complete(&self.path, writer)?;
        file.sync_all().map_err(io_err(&self.path))
    }
}

impl Drop for TelemetryWriter {
    fn drop(&mut self) {
        if let Some(writer) = self.writer.take() {
            let _ = complete(&self.path, writer);
        }
    }
}

/// Give up a writer an MCAP call failed on. After an I/O error in the middle
/// of a chunk the crate may have taken the stream out of it, and finishing
/// it again (as its `Drop` does) then panics inside the crate; so it is
/// forgotten, not dropped. Its file stays open until the process ends (one
/// descriptor per failed segment, which the job's resume discards anyway).
fn abandon(writer: Writer<BufWriter<File>>) {
    std::mem::forget(writer);
}

/// The error of a call on a writer that an earlier failure gave up.
fn failed_before(path: &Path) -> TelemetryError {
    TelemetryError::Poisoned {
        path: path.to_path_buf(),
    }
}

/// Write the summary and footer, flush, and put the summary's schema and channel records in
/// id order.
fn complete(path: &Path, mut writer: Writer<BufWriter<File>>) -> Result<File, TelemetryError> {
    if let Err(e) = writer.finish() {
        abandon(writer);
        return Err(mcap_err(path)(e));
    }
    let mut file = writer
        .into_inner()
        .into_inner()
        .map_err(|e| io_err(path)(e.into_error()))?;
    canonical_summary(path, &mut file)?;
    Ok(file)
}

/// Length of the footer record: opcode, record length, summary start, summary offset start,
/// summary CRC.
const FOOTER_RECORD: u64 = 1 + 8 + 8 + 8 + 4;
/// The bytes of the footer record the summary CRC covers (all but the CRC).
const FOOTER_CRC_PART: usize = 1 + 8 + 8 + 8;

fn u64_at(b: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(b[at..at + 8].try_into().expect("8 bytes"))
}

/// Sort each run of schema records and each run of channel records of the summary section by
/// id, and rewrite the summary CRC. The file's layout is checked first (footer, record
/// framing, the CRC as written), so a change in the MCAP library shows up as an error rather
/// than a corrupt file.
fn canonical_summary(path: &Path, file: &mut File) -> Result<(), TelemetryError> {
    let bad = |what: &str| format_err(path, format!("unexpected layout after writing: {what}"));
    let len = file.seek(SeekFrom::End(0)).map_err(io_err(path))?;
    let magic = mcap::MAGIC.len() as u64;
    if len < 2 * magic + FOOTER_RECORD {
        return Err(bad("file too short"));
    }
    let footer_at = len - magic - FOOTER_RECORD;
    let mut footer = [0u8; FOOTER_RECORD as usize];
    file.seek(SeekFrom::Start(footer_at))
        .map_err(io_err(path))?;
    file.read_exact(&mut footer).map_err(io_err(path))?;
    if footer[0] != op::FOOTER || u64_at(&footer, 1) != FOOTER_RECORD - 9 {
        return Err(bad("no footer record before the end magic"));
    }
    let summary_start = u64_at(&footer, 9);
    let crc_written = u32::from_le_bytes(footer[25..29].try_into().expect("4 bytes"));
    if summary_start == 0 {
        return Ok(());
    }
    if summary_start < magic || summary_start > footer_at {
        return Err(bad("summary start out of range"));
    }
    let mut summary = vec![0u8; (footer_at - summary_start) as usize];
    file.seek(SeekFrom::Start(summary_start))
        .map_err(io_err(path))?;
    file.read_exact(&mut summary).map_err(io_err(path))?;
    if crc32(&[&summary, &footer[..FOOTER_CRC_PART]]) != crc_written {
        return Err(bad("summary CRC does not match"));
    }

    // Records as (opcode, byte range), in file order.
    let mut records = Vec::new();
    let mut at = 0usize;
    while at < summary.len() {
        if summary.len() - at < 9 {
            return Err(bad("truncated record in the summary"));
        }
        let body = u64_at(&summary, at + 1);
        let end = (at as u64 + 9)
            .checked_add(body)
            .filter(|&e| e <= summary.len() as u64)
            .ok_or_else(|| bad("record overruns the summary"))? as usize;
        records.push((summary[at], at..end));
        at = end;
    }
    let mut sorted = Vec::with_capacity(summary.len());
    let mut i = 0;
    while i < records.len() {
        let opcode = records[i].0;
        let mut j = i + 1;
        while j < records.len() && records[j].0 == opcode {
            j += 1;
        }
        let mut run = records[i..j].to_vec();
        if opcode == op::SCHEMA || opcode == op::CHANNEL {
            // Both records begin with their u16 id.
            if run.iter().any(|(_, r)| r.len() < 9 + 2) {
                return Err(bad("schema or channel record without an id"));
            }
            run.sort_by_key(|(_, r)| {
                u16::from_le_bytes([summary[r.start + 9], summary[r.start + 10]])
            });
        }
        for (_, r) in run {
            sorted.extend_from_slice(&summary[r]);
        }
        i = j;
    }
    debug_assert_eq!(sorted.len(), summary.len());
    if sorted == summary {
        return Ok(());
    }
    let crc = crc32(&[&sorted, &footer[..FOOTER_CRC_PART]]);
    file.seek(SeekFrom::Start(summary_start))
        .map_err(io_err(path))?;
    file.write_all(&sorted).map_err(io_err(path))?;
    file.seek(SeekFrom::Start(footer_at + FOOTER_CRC_PART as u64))
        .map_err(io_err(path))?;
    file.write_all(&crc.to_le_bytes()).map_err(io_err(path))?;
    file.flush().map_err(io_err(path))
}

/// CRC-32 (ISO-HDLC, the one MCAP uses) of the concatenated parts.
fn crc32(parts: &[&[u8]]) -> u32 {
    let mut c = !0u32;
    for &b in parts.iter().flat_map(|p| p.iter()) {
        c ^= u32::from(b);
        for _ in 0..8 {
            c = (c >> 1) ^ (0xEDB8_8320 & (c & 1).wrapping_neg());
        }
    }
    !c
}

/// One decoded message.
#[derive(Clone, Debug, PartialEq)]
pub struct Record {
    /// The channel's topic.
    pub topic: String,
    /// MCAP log time in nanoseconds (see [`log_time`]).
    pub log_time: u64,
    /// The message, parsed.
    pub json: serde_json::Value,
}

/// A channel as read from a file.
#[derive(Clone, Debug, PartialEq)]
struct ChannelInfo {
    topic: String,
    message_encoding: String,
    /// `(name, encoding, data)`, if the channel has a schema.
    schema: Option<(String, String, Vec<u8>)>,
}

/// A message as read from a file, undecoded.
struct RawMessage {
    channel: u16,
    log_time: u64,
    publish_time: u64,
    data: Vec<u8>,
}

/// The channels and the messages (in file order) of one file.
struct Contents {
    channels: BTreeMap<u16, ChannelInfo>,
    messages: Vec<RawMessage>,
}

/// Read a whole file front to back, checking the magic at both ends and every CRC (chunks,
/// data section, summary section).
fn read_contents(path: &Path) -> Result<Contents, TelemetryError> {
    let mut file = File::open(path).map_err(io_err(path))?;
    let size = file.metadata().map_err(io_err(path))?.len();
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_validate_chunk_crcs(true)
            .with_validate_data_section_crc(true)
            .with_validate_summary_section_crc(true)
            .with_check_finishes_after_end_magic(true)
            .with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX)),
    );
    let mut schemas: BTreeMap<u16, (String, String, Vec<u8>)> = BTreeMap::new();
    let mut channels: BTreeMap<u16, ChannelInfo> = BTreeMap::new();
    let mut messages = Vec::new();
    // A mismatch between a record and its summary copy is reported only once the whole file
    // has been read, so that a failed CRC (the likely cause) is the error reported.
    let mut conflict = None;
    while let Some(event) = reader.next_event() {
        let (opcode, data) = match event.map_err(mcap_err(path))? {
            LinearReadEvent::ReadRequest(n) => {
                let got = file.read(reader.insert(n)).map_err(io_err(path))?;
                reader.notify_read(got);
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        match mcap::parse_record(opcode, data).map_err(mcap_err(path))? {
            McapRecord::Schema { header, data } => {
                let schema = (header.name, header.encoding, data.into_owned());
                if let Some(old) = schemas.insert(header.id, schema.clone()) {
                    if old != schema && conflict.is_none() {
                        conflict = Some(format!("two different schemas have id {}", header.id));
                    }
                }
            }
            McapRecord::Channel(c) => {
                let schema = match c.schema_id {
                    0 => None,
                    id => Some(schemas.get(&id).cloned().ok_or_else(|| {
                        format_err(
                            path,
                            format!("channel {} ({}) has unknown schema {id}", c.id, c.topic),
                        )
                    })?),
                };
                let info = ChannelInfo {
                    topic: c.topic,
                    message_encoding: c.message_encoding,
                    schema,
                };
                if let Some(old) = channels.insert(c.id, info.clone()) {
                    if old != info && conflict.is_none() {
                        conflict = Some(format!("two different channels have id {}", c.id));
                    }
                }
            }
            McapRecord::Message { header, data } => {
                if !channels.contains_key(&header.channel_id) {
                    return Err(format_err(
                        path,
                        format!(
                            "message {} on unknown channel {}",
                            header.sequence, header.channel_id
                        ),
                    ));
                }
                messages.push(RawMessage {
                    channel: header.channel_id,
                    log_time: header.log_time,
                    publish_time: header.publish_time,
                    data: data.into_owned(),
                });
            }
            _ => {}
        }
    }
    match conflict {
        Some(message) => Err(format_err(path, message)),
        None => Ok(Contents { channels, messages }),
    }
}

/// Read every message of a file in log-time order (ties in file order).
///
/// The whole file is checked: magic at both ends and every CRC. Channels need not be this
/// module's, but every message must be JSON.
pub fn read_all(path: &Path) -> Result<Vec<Record>, TelemetryError> {
    let contents = read_contents(path)?;
    let mut records = contents
        .messages
        .into_iter()
        .map(|m| {
            let topic = contents.channels[&m.channel].topic.clone();
            // `float_roundtrip` (on in Cargo.toml): every float reads back as written.
            match serde_json::from_slice(&m.data) {
                Ok(json) => Ok(Record {
                    topic,
                    log_time: m.log_time,
                    json,
                }),
                Err(source) => Err(TelemetryError::Json {
                    path: path.to_path_buf(),
                    topic,
                    source,
                }),
            }
        })
        .collect::<Result<Vec<_>, _>>()?;
    records.sort_by_key(|r| r.log_time); // stable: ties stay in file order
    Ok(records)
}

/// Join segment files (given in order) into one file with the same messages, deterministically.
///
/// The messages are copied byte for byte (data, log and publish times) in segment order and,
/// within a segment, in file order; sequence numbers are counted afresh per channel, so the
/// result is byte-identical to one file written with all the messages by a single
/// [`TelemetryWriter`]. Every segment is read (and checked) before `out` is created, so `out`
/// may be one of the segments; if writing `out` fails, it may be left holding only part of the
/// messages. A segment with a topic, message encoding or schema other than this build's is
/// rejected with [`TelemetryError::Format`].
///
/// With a `provenance`, the header names `granjet <engine_version>` and a Metadata record
/// [`METADATA_NAME`] follows the last message (so the message chunks are the same as
/// without it), indexed in the summary; without, the bytes are those of a single file.
pub fn join(
    segments: &[PathBuf],
    out: &Path,
    provenance: Option<&Provenance>,
) -> Result<(), TelemetryError> {
    let mut all = Vec::with_capacity(segments.len());
    for path in segments {
        let contents = read_contents(path)?;
        // Topic index of every channel id.
        let mut topic_of = BTreeMap::new();
        for (&id, c) in &contents.channels {
            let k = TOPICS
                .iter()
                .position(|s| s.topic == c.topic)
                .ok_or_else(|| format_err(path, format!("unknown topic {}", c.topic)))?;
            let spec = &TOPICS[k];
            let ours = Some((
                spec.schema_name.to_string(),
                SCHEMA_ENCODING.to_string(),
                spec.schema.as_bytes().to_vec(),
            ));
            if c.message_encoding != MESSAGE_ENCODING || c.schema != ours {
                return Err(format_err(
                    path,
                    format!(
                        "topic {} has another message encoding or schema than this build writes",
                        c.topic
                    ),
                ));
            }
            topic_of.insert(id, k);
        }
        all.push((topic_of, contents.messages));
    }
    let library = match provenance {
        Some(p) => format!("granjet {}", p.engine_version),
        None => PACKAGE_LIBRARY.to_string(),
    };
    let mut writer = TelemetryWriter::create_with(out, Some(Compression::Zstd), &library)?;
    for (topic_of, messages) in &all {
        for m in messages {
            writer.raw(topic_of[&m.channel], m.log_time, m.publish_time, &m.data)?;
        }
    }
    if let Some(p) = provenance {
        writer.metadata(METADATA_NAME, p.to_map())?;
    }
    writer.finish()
}

#[cfg(test)]
mod tests;
