//! The observables archive: one compact, checksummed entry per finished job,
//! holding everything `granjet reduce` reads of the job, so that a campaign
//! survives machines that do not keep job directories.
//!
//! One archive serves a whole results tree (`results/archive/`), shared by
//! its campaigns and keyed by job id: `<root>/<first two characters of the
//! id>/<id>.gja`, so equal jobs of two campaigns have one entry.
//!
//! An entry file is
//!
//! | bytes | what |
//! |---|---|
//! | 8 | [`MAGIC`] |
//! | 4 | [`FORMAT`], little-endian |
//! | 8 | payload length, little-endian |
//! | n | payload: the [`Entry`] encoded with bincode 2 (standard configuration), zstd level [`LEVEL`] |
//! | 16 | XXH3-128 of all the bytes before it, little-endian |
//!
//! The payload holds no time, host or engine version: the same job gives the
//! same bytes on any machine, thread count or interruption pattern.

use crate::store::atomic::write_atomic;
use crate::store::fault::IoFailure;
use crate::store::frames::read::{read_last_particles, read_table, StoredParticle};
use crate::store::frames::{H5mdError, Table};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// The first bytes of every entry.
pub const MAGIC: [u8; 8] = *b"GJARCHV\n";
/// The entry format written and read.
pub const FORMAT: u32 = 1;
/// The file name extension of an entry.
pub const EXT: &str = "gja";
/// The zstd level of the payload.
pub const LEVEL: i32 = 19;
/// The `/observables` tables an entry keeps (what reduce reads of every
/// job), with the columns kept (`None`: all of them).
pub const TABLES: [(&str, Option<&[&str]>); 5] = [
    ("meshes", None),
    ("meshes_first_half", None),
    ("meshes_second_half", None),
    ("tg_center", None),
    ("exits", Some(&["vx", "vy"])),
];
/// The particle groups of the snapshot frame.
pub const SNAPSHOT_GROUPS: [&str; 2] = ["jet", "wall"];
/// The `/observables` table of the snapshot's contact forces.
pub const SNAPSHOT_CONTACTS: &str = "contacts_final";

const HEADER: usize = 8 + 4 + 8;
const CHECKSUM: usize = 16;
/// Largest decoded payload accepted (a guard against a forged length).
const DECODED_LIMIT: usize = 1 << 30;

/// Errors of the archive; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum ArchiveError {
    /// An entry or a job directory's file could not be read or written.
    #[error("{op} {}: {source}", .0.path.display(), op = .0.op, source = .0.source)]
    Io(IoFailure),
    /// A job directory's frames could not be read.
    #[error(transparent)]
    Frames(#[from] H5mdError),
    /// A job directory's `DONE`, or an entry to write, is not what it must be.
    #[error("{}: {why}", path.display())]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong, and the fix.
        why: String,
    },
}

/// The facts of the run that the job's `DONE` records (without the products'
/// hashes, which belong to the job directory).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DoneFacts {
    /// Steps of the job.
    pub steps: u64,
    /// Frames written.
    pub frames: u64,
    /// Grains deleted at the exits.
    pub exits: u64,
    /// Grains left.
    pub grains_left: u64,
    /// Largest overlap, as a ratio to the smaller diameter.
    pub max_overlap: f64,
}

/// A column of numbers, kept as `f32` when every value is one exactly
/// (bit for bit, as the `f32` frames are), else as `f64`: lossless either way.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub enum Column {
    /// Every value is an `f32`.
    F32(Vec<f32>),
    /// The values.
    F64(Vec<f64>),
}

impl Column {
    /// The column of `v`.
    pub fn of(v: Vec<f64>) -> Self {
        if v.iter()
            .all(|&x| f64::from(x as f32).to_bits() == x.to_bits())
        {
            Column::F32(v.iter().map(|&x| x as f32).collect())
        } else {
            Column::F64(v)
        }
    }

    /// Value `k`.
    pub fn get(&self, k: usize) -> f64 {
        match self {
            Column::F32(v) => f64::from(v[k]),
            Column::F64(v) => v[k],
        }
    }

    /// Its length.
    pub fn len(&self) -> usize {
        match self {
            Column::F32(v) => v.len(),
            Column::F64(v) => v.len(),
        }
    }

    /// No values.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The values.
    pub fn values(&self) -> Vec<f64> {
        (0..self.len()).map(|k| self.get(k)).collect()
    }
}

/// A table kept column by column (neighbouring values of a column are alike,
/// so they compress well).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArchivedTable {
    /// The dataset's name under `/observables`.
    pub name: String,
    /// Column names.
    pub columns: Vec<String>,
    /// Rows.
    pub rows: u64,
    /// The values, one [`Column`] per column.
    pub values: Vec<Column>,
}

impl ArchivedTable {
    /// A table's columns.
    pub fn of(t: &Table) -> Self {
        Self::select(t, None)
    }

    /// A table's columns `keep` (those of them it has; all with `None`).
    pub fn select(t: &Table, keep: Option<&[&str]>) -> Self {
        let cols: Vec<usize> = (0..t.columns.len())
            .filter(|&c| keep.is_none_or(|k| k.contains(&t.columns[c].as_str())))
            .collect();
        ArchivedTable {
            name: t.name.clone(),
            columns: cols.iter().map(|&c| t.columns[c].clone()).collect(),
            rows: t.rows.len() as u64,
            values: cols
                .iter()
                .map(|&c| Column::of(t.rows.iter().map(|r| r[c]).collect()))
                .collect(),
        }
    }

    /// The table as the frames store reads it (row by row).
    pub fn table(&self) -> Table {
        Table {
            name: self.name.clone(),
            columns: self.columns.clone(),
            rows: (0..self.rows as usize)
                .map(|r| self.values.iter().map(|c| c.get(r)).collect())
                .collect(),
        }
    }
}

/// One particle group of the snapshot frame, column by column.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArchivedGroup {
    /// The group's name under `/particles`.
    pub name: String,
    /// Particle ids.
    pub id: Vec<i64>,
    /// Positions `x`.
    pub x: Column,
    /// Positions `y`.
    pub y: Column,
    /// Diameters.
    pub diameter: Column,
    /// Species.
    pub species: Vec<i32>,
}

impl ArchivedGroup {
    /// The group's particles as the frames store reads them.
    pub fn particles(&self) -> Vec<StoredParticle> {
        (0..self.id.len())
            .map(|k| StoredParticle {
                id: self.id[k],
                pos: [self.x.get(k), self.y.get(k)],
                diameter: self.diameter.get(k),
                species: self.species[k],
            })
            .collect()
    }
}

/// The job's last stored frame and its final contact forces.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Snapshot {
    /// Time of the frame.
    pub t: f64,
    /// The groups of [`SNAPSHOT_GROUPS`], in that order.
    pub groups: Vec<ArchivedGroup>,
    /// The table [`SNAPSHOT_CONTACTS`].
    pub contacts: ArchivedTable,
}

/// What the archive keeps of one finished job.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// The job id.
    pub job_id: String,
    /// The resolved job (the text of its `job.toml`).
    pub job: String,
    /// What its `DONE` records.
    pub done: DoneFacts,
    /// The tables of [`TABLES`], in that order.
    pub tables: Vec<ArchivedTable>,
    /// The snapshot frame.
    pub snapshot: Snapshot,
}

impl Entry {
    /// Read the entry of job `id` (resolved job `job`) from its finished job
    /// directory `dir` (the caller checks `DONE` against the products first).
    pub fn from_job_dir(dir: &Path, id: &str, job: &str) -> Result<Entry, ArchiveError> {
        let done = read_done(dir)?;
        let frames = dir.join("frames.h5");
        let tables = TABLES
            .iter()
            .map(|(n, keep)| read_table(&frames, n).map(|t| ArchivedTable::select(&t, *keep)))
            .collect::<Result<_, _>>()?;
        let mut t = f64::NAN;
        let mut groups = Vec::new();
        for (k, g) in SNAPSHOT_GROUPS.iter().enumerate() {
            let (tg, ps) = read_last_particles(&frames, g)?;
            if k == 0 {
                t = tg;
            }
            groups.push(ArchivedGroup {
                name: g.to_string(),
                id: ps.iter().map(|p| p.id).collect(),
                x: Column::of(ps.iter().map(|p| p.pos[0]).collect()),
                y: Column::of(ps.iter().map(|p| p.pos[1]).collect()),
                diameter: Column::of(ps.iter().map(|p| p.diameter).collect()),
                species: ps.iter().map(|p| p.species).collect(),
            });
        }
        let contacts = ArchivedTable::of(&read_table(&frames, SNAPSHOT_CONTACTS)?);
        Ok(Entry {
            job_id: id.to_string(),
            job: job.to_string(),
            done,
            tables,
            snapshot: Snapshot {
                t,
                groups,
                contacts,
            },
        })
    }

    /// Table `name` of [`TABLES`].
    pub fn table(&self, name: &str) -> Option<Table> {
        self.tables
            .iter()
            .find(|t| t.name == name)
            .map(ArchivedTable::table)
    }

    /// The entry's bytes (see the module's documentation).
    pub fn encode(&self) -> Vec<u8> {
        let raw = bincode::serde::encode_to_vec(self, bincode::config::standard())
            .expect("an entry always encodes");
        let payload = zstd::bulk::compress(&raw, LEVEL).expect("zstd compresses in memory");
        let mut out = Vec::with_capacity(HEADER + payload.len() + CHECKSUM);
        out.extend_from_slice(&MAGIC);
        out.extend_from_slice(&FORMAT.to_le_bytes());
        out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        out.extend_from_slice(&payload);
        let sum = xxhash_rust::xxh3::xxh3_128(&out);
        out.extend_from_slice(&sum.to_le_bytes());
        out
    }

    /// Decode an entry's bytes; what is wrong when they are not one.
    pub fn decode(bytes: &[u8]) -> Result<Entry, String> {
        if bytes.len() < HEADER + CHECKSUM {
            return Err(format!("{} bytes, shorter than any entry", bytes.len()));
        }
        if bytes[..8] != MAGIC {
            return Err("does not start as an archive entry".into());
        }
        let (body, sum) = bytes.split_at(bytes.len() - CHECKSUM);
        let sum = u128::from_le_bytes(sum.try_into().expect("16 bytes"));
        if xxhash_rust::xxh3::xxh3_128(body) != sum {
            return Err("checksum mismatch (the file is damaged)".into());
        }
        let format = u32::from_le_bytes(bytes[8..12].try_into().expect("4 bytes"));
        if format != FORMAT {
            return Err(format!(
                "entry format {format}, this granjet reads format {FORMAT}: use the granjet that wrote it"
            ));
        }
        let len = u64::from_le_bytes(bytes[12..20].try_into().expect("8 bytes"));
        if len != (body.len() - HEADER) as u64 {
            return Err(format!(
                "payload of {} bytes, the header says {len}",
                body.len() - HEADER
            ));
        }
        let raw = zstd::bulk::decompress(&body[HEADER..], DECODED_LIMIT)
            .map_err(|e| format!("payload does not decompress: {e}"))?;
        let (e, n): (Entry, usize) =
            bincode::serde::decode_from_slice(&raw, bincode::config::standard())
                .map_err(|e| format!("payload does not decode: {e}"))?;
        if n != raw.len() {
            return Err(format!("{} bytes after the payload", raw.len() - n));
        }
        Ok(e)
    }
}

/// Read the run facts of `dir/DONE`.
fn read_done(dir: &Path) -> Result<DoneFacts, ArchiveError> {
    let path = dir.join("DONE");
    let text = std::fs::read_to_string(&path)
        .map_err(|e| ArchiveError::Io(IoFailure::of("read", &path)(e)))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ArchiveError::Invalid {
        path: path.clone(),
        why: format!("not the JSON granjet writes ({e}); run the job again"),
    })?;
    let int = |k: &str| {
        v[k].as_u64().ok_or_else(|| ArchiveError::Invalid {
            path: path.clone(),
            why: format!("field `{k}` is missing or not a whole number; run the job again"),
        })
    };
    Ok(DoneFacts {
        steps: int("steps")?,
        frames: int("frames")?,
        exits: int("exits")?,
        grains_left: int("grains_left")?,
        max_overlap: v["max_overlap"]
            .as_f64()
            .ok_or_else(|| ArchiveError::Invalid {
                path: path.clone(),
                why: "field `max_overlap` is missing or not a number; run the job again".into(),
            })?,
    })
}

/// What the archive holds for one job.
#[derive(Clone, Debug, PartialEq)]
pub enum Lookup {
    /// No entry.
    Absent,
    /// A valid entry of that job.
    Valid(Box<Entry>),
    /// An entry that cannot be used.
    Damaged {
        /// The entry.
        path: PathBuf,
        /// What is wrong.
        why: String,
    },
}

/// The archive of a results tree.
#[derive(Clone, Debug)]
pub struct Archive {
    root: PathBuf,
}

impl Archive {
    /// The archive under `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Archive { root: root.into() }
    }

    /// The archive of the results tree `results`: `results/archive`.
    pub fn of_results(results: &Path) -> Self {
        Archive::new(results.join("archive"))
    }

    /// The archive's directory.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The file of job `id`'s entry.
    pub fn path(&self, id: &str) -> PathBuf {
        let shard: String = id.chars().take(2).collect();
        self.root.join(shard).join(format!("{id}.{EXT}"))
    }

    /// The entry of job `id`, checked (checksum, format, id).
    pub fn lookup(&self, id: &str) -> Lookup {
        let path = self.path(id);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Lookup::Absent,
            Err(e) => {
                return Lookup::Damaged {
                    path,
                    why: format!("cannot be read: {e}"),
                }
            }
        };
        match Entry::decode(&bytes) {
            Ok(e) if e.job_id == id => Lookup::Valid(Box::new(e)),
            Ok(e) => Lookup::Damaged {
                path,
                why: format!("holds job {}, not {id}", e.job_id),
            },
            Err(why) => Lookup::Damaged { path, why },
        }
    }

    /// Write `entry` atomically; its file.
    pub fn write(&self, entry: &Entry) -> Result<PathBuf, ArchiveError> {
        let path = self.path(&entry.job_id);
        if entry.job_id.is_empty() || entry.job_id.contains(['/', '\\', '.']) {
            return Err(ArchiveError::Invalid {
                path,
                why: format!("`{}` is not a job id", entry.job_id),
            });
        }
        let dir = path.parent().expect("an entry's file has a directory");
        std::fs::create_dir_all(dir)
            .map_err(|e| ArchiveError::Io(IoFailure::of("create", dir)(e)))?;
        write_atomic(&path, &entry.encode()).map_err(ArchiveError::Io)?;
        Ok(path)
    }
}

#[cfg(test)]
mod tests;
