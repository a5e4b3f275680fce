//! Restartable checkpoints of a simulation job.
//!
//! A checkpoint is the whole state of a job, any serde-serializable value, written to a
//! file of its own. [`CheckpointDir`] writes them atomically (temp file, fsync, rename,
//! fsync of the directory), keeps the last two, detects damage with a checksum over the
//! whole file (XXH3-128), and falls back to the previous checkpoint when the newest one is
//! damaged.
//!
//! # File names
//!
//! The checkpoint of step `s` is `ckpt-<s zero-padded to 12 digits>.bin` (more digits once
//! `s` reaches 10^12). A write in progress lives in `.ckpt-<step>.<pid>.tmp` in the same
//! directory until it is renamed; such leftovers of a crash are ignored by
//! [`CheckpointDir::list`] and [`CheckpointDir::load_latest`] and removed by
//! [`CheckpointDir::clean_temp`].
//!
//! # Layout
//!
//! All integers are little-endian and of fixed width; nothing depends on the platform.
//!
//! ```text
//! offset  size  field
//! 0       8     magic                 "GJCKPT\0\x01"
//! 8       4     format_version        u32 (FORMAT_VERSION)
//! 12      4     physics_version       u32
//! 16      8     step                  u64
//! 24      4     job_id length n       u32
//! 28      n     job_id                UTF-8
//! 28+n    8     payload length m      u64
//! 36+n    m     payload               zstd frame (level −5) of the state's bincode 2
//!                                       encoding (standard config, via serde)
//! 36+n+m  16    XXH3-128 of bytes [0, 36+n+m), as a little-endian u128
//! ```
//!
//! The magic, the four header fields up to and including `job_id`, and the trailing checksum
//! over everything before it are the part every format version keeps, so that a checkpoint
//! of another format version is still recognised as intact and reported as
//! [`CheckpointError::Incompatible`] rather than as damaged. The checksum is a SHA-256
//! (32 bytes) in format versions 1 to 3 and an XXH3-128 from version 4 on. SHA-256 ran at
//! about 70 MB/s on a core without SHA instructions: some 0.9 s for the 65 MB state of a
//! 512 000-grain jet, against about 8.5 s of steps between two checkpoints (20 d/u0) on one
//! thread. The damage to detect is a torn or altered file, not an adversary, and XXH3 reads
//! many GB/s.
//!
//! From version 5 on the payload is compressed (zstd; the level is the writer's choice, the
//! reader takes any): the 65 MB state of a 512 000-grain jet takes 6.6 MB (4.1 MB at level 1), most of its grains cruising with the same velocity and
//! no acceleration, and writing it costs less than the writes of the raw bytes saved.
//! Version 4 (the same layout, the payload as it is) is still read, so that a job resumes
//! across the change.
//!
//! # Reading
//!
//! Decoding never panics on arbitrary bytes: every length is checked against the bytes
//! actually present before slicing, a payload length larger than the file is refused, the
//! checksum is verified before the payload is decoded, and the payload decoder runs under a
//! byte limit ([`DECODE_LIMIT`]) so that no length field can ask for an unbounded
//! allocation.
//!
//! The same header and state give byte-identical files: the format holds no clock value,
//! no host name and no process id.

use std::fs::{self, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};

use sha2::{Digest, Sha256};

/// Header fields every checkpoint carries.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Header {
    /// On-disk format version the file was written with ([`FORMAT_VERSION`] for new files).
    pub format_version: u32,
    /// Version of the numerics that produced the state (see `crate::PHYSICS_VERSION`).
    pub physics_version: u32,
    /// The job the state belongs to.
    pub job_id: String,
    /// The simulation step the state was taken at.
    pub step: u64,
}

/// Current on-disk format version.
pub const FORMAT_VERSION: u32 = 5;

/// The oldest format version still read: 4, whose payload is not compressed.
const OLDEST_READ_VERSION: u32 = 4;

/// The zstd level of the payload, one of the fast (negative) levels. On the 0.7 MB state of
/// the reference job after the impact (dense, every grain moving), level −5 compresses at
/// 1.6 GB/s to 0.41 MB and level 1 at 0.36 GB/s to 0.42 MB; on the 65 MB state of a
/// 512 000-grain jet (most of it cruising), both run at 0.65–0.73 GB/s, to 6.6 and 4.1 MB
/// (`zstd -b`, one core). The checkpoints' CPU time is what counts in the engine's
/// overhead; the size, a few percent of the raw state's, hardly matters.
const ZSTD_LEVEL: i32 = -5;

/// The first format version whose checksum is an XXH3-128 (the versions before it end
/// with a SHA-256).
const FIRST_XXH3_VERSION: u32 = 4;

/// The eight bytes every checkpoint file starts with.
pub const MAGIC: [u8; 8] = *b"GJCKPT\0\x01";

/// Upper bound, in bytes, on what decoding a payload may claim for its containers and
/// values (bincode's decode limit, roughly the in-memory size of the state): 64 GiB on
/// 64-bit targets, `isize::MAX` on smaller ones.
pub const DECODE_LIMIT: usize = if (usize::MAX as u64) >= (1u64 << 36) {
    (1u64 << 36) as usize
} else {
    isize::MAX as usize
};

/// Length of the checksum trailer of a file of format version `version`.
fn checksum_len(version: u32) -> usize {
    if version < FIRST_XXH3_VERSION {
        32
    } else {
        16
    }
}

/// The checksum trailer of a file of format version `version` whose bytes before it are
/// `body`.
fn checksum(version: u32, body: &[u8]) -> Vec<u8> {
    if version < FIRST_XXH3_VERSION {
        Sha256::digest(body).to_vec()
    } else {
        xxhash_rust::xxh3::xxh3_128(body).to_le_bytes().to_vec()
    }
}
/// Prefix and suffix of a checkpoint's file name.
const NAME_PREFIX: &str = "ckpt-";
const NAME_SUFFIX: &str = ".bin";
/// Prefix and suffix of a temp file's name.
const TEMP_PREFIX: &str = ".ckpt-";
const TEMP_SUFFIX: &str = ".tmp";
/// How many checkpoints a write leaves in the directory.
const KEEP: usize = 2;

/// Errors of checkpoint writing and loading; every variant names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// A file or directory could not be read, written, renamed, synced or removed, or the
    /// state could not be encoded for it.
    #[error("checkpoint I/O on {}: {source}", path.display())]
    Io {
        /// The file or directory.
        path: PathBuf,
        /// The cause.
        source: io::Error,
    },
    /// The file is not an intact checkpoint: bad magic, truncated, checksum mismatch, or a
    /// payload that does not decode as the expected state.
    #[error("checkpoint {} is damaged: {reason}", path.display())]
    Corrupt {
        /// The damaged file.
        path: PathBuf,
        /// What is wrong with it.
        reason: String,
    },
    /// The newest intact checkpoint was written by another format or physics version or
    /// belongs to another job; the caller restarts the job from the beginning.
    #[error(
        "checkpoint {} cannot be resumed: it holds step {} of job {:?} written with format \
         version {} and physics version {}, but this run is job {expected_job:?} with format \
         version {expected_format} and physics version {expected_physics}; the job will \
         restart from the beginning",
        path.display(),
        found.step,
        found.job_id,
        found.format_version,
        found.physics_version
    )]
    Incompatible {
        /// The checkpoint file.
        path: PathBuf,
        /// Its header as read.
        found: Header,
        /// The format version this build reads ([`FORMAT_VERSION`]).
        expected_format: u32,
        /// The physics version of this run.
        expected_physics: u32,
        /// The job id of this run.
        expected_job: String,
    },
}

/// What loading found.
#[derive(Clone, Debug)]
pub struct Loaded<T> {
    /// Header of the checkpoint used.
    pub header: Header,
    /// The decoded state.
    pub state: T,
    /// The checkpoint file used.
    pub path: PathBuf,
    /// One line per newer checkpoint that was skipped as damaged, naming the file and the
    /// reason; empty when the newest checkpoint was used.
    pub warnings: Vec<String>,
}

/// A directory of checkpoints for one job.
///
/// A handle keeps the buffer of its last write for the next one (clones share it), so that
/// a job's checkpoints do not fault in a new buffer each time (4.1 MB for a 512 000-grain
/// jet, whose state is 65 MB before compression).
#[derive(Clone, Debug)]
pub struct CheckpointDir {
    dir: PathBuf,
    buffer: Buffer,
}

/// The bytes of the last checkpoint written, shown by their size only.
#[derive(Clone, Default)]
struct Buffer(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);

impl std::fmt::Debug for Buffer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let capacity = self.0.lock().map_or(0, |b| b.capacity());
        write!(f, "Buffer({capacity} bytes)")
    }
}

impl CheckpointDir {
    /// A handle on the checkpoint directory `dir`; nothing is touched until a call.
    pub fn new(dir: impl Into<PathBuf>) -> Self {
        Self {
            dir: dir.into(),
            buffer: Buffer::default(),
        }
    }

    /// The directory this handle writes to.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The final path of the checkpoint of `step`.
    pub fn path_of(&self, step: u64) -> PathBuf {
        self.dir
            .join(format!("{NAME_PREFIX}{step:012}{NAME_SUFFIX}"))
    }

    /// Write `state` as the checkpoint of `step`: encode, write to a temp file in the same
    /// directory, fsync it, rename to its final name `ckpt-<step zero-padded to 12
    /// digits>.bin`, fsync the directory; then delete all but the two newest checkpoints
    /// (not synced: a removal that a crash undoes leaves an older checkpoint, which loading
    /// passes over and the next write removes).
    /// Creates the directory if needed. Returns the final path.
    ///
    /// The checkpoint just written always survives: "the two newest" are it and the newest
    /// one of a lower step. Checkpoints of a higher step than `header.step` belong to a line
    /// of the run that was abandoned (the job went back to an older checkpoint or restarted)
    /// and are deleted, so that a later load cannot pick them up again.
    ///
    /// `header.format_version` must be [`FORMAT_VERSION`]. An unencodable state, a wrong
    /// format version or a job id longer than `u32::MAX` bytes is reported as
    /// [`CheckpointError::Io`] of kind [`io::ErrorKind::InvalidInput`] on the final path,
    /// before anything is written.
    pub fn write<T: serde::Serialize>(
        &self,
        header: &Header,
        state: &T,
    ) -> Result<PathBuf, CheckpointError> {
        let final_path = self.path_of(header.step);
        let invalid = |message: String| CheckpointError::Io {
            path: final_path.clone(),
            source: io::Error::new(io::ErrorKind::InvalidInput, message),
        };
        if header.format_version != FORMAT_VERSION {
            return Err(invalid(format!(
                "header.format_version is {} but this build writes format version {FORMAT_VERSION}",
                header.format_version
            )));
        }
        // A poisoned lock only means a panic during an earlier write: the buffer is
        // cleared before use all the same.
        let mut bytes = self
            .buffer
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        encode_container_into(&mut bytes, header, |out| {
            let fail = |e: &dyn std::fmt::Display| format!("cannot encode the state: {e}");
            let zstd = zstd::Encoder::new(out, ZSTD_LEVEL).map_err(|e| fail(&e))?;
            // bincode writes value by value: buffered, so that zstd takes large blocks.
            let mut w = io::BufWriter::with_capacity(1 << 16, zstd);
            bincode::serde::encode_into_std_write(state, &mut w, bincode::config::standard())
                .map_err(|e| fail(&e))?;
            let zstd = w.into_inner().map_err(|e| fail(e.error()))?;
            zstd.finish().map(|_| ()).map_err(|e| fail(&e))
        })
        .map_err(invalid)?;

        fs::create_dir_all(&self.dir).map_err(|source| io_err(&self.dir, source))?;
        let temp_path = self.dir.join(format!(
            "{TEMP_PREFIX}{:012}.{}{TEMP_SUFFIX}",
            header.step,
            std::process::id()
        ));
        if let Err(e) = write_synced(&temp_path, &bytes) {
            let _ = fs::remove_file(&temp_path);
            return Err(e);
        }
        if let Err(source) = fs::rename(&temp_path, &final_path) {
            let _ = fs::remove_file(&temp_path);
            return Err(io_err(&final_path, source));
        }
        sync_dir(&self.dir)?;

        // Retention: keep the new checkpoint and the newest one older than it (unsynced).
        let mut older_kept = 0;
        for (step, path) in self.list_steps()?.into_iter().rev() {
            let keep = if step == header.step {
                true
            } else if step < header.step && older_kept < KEEP - 1 {
                older_kept += 1;
                true
            } else {
                false
            };
            if !keep {
                match fs::remove_file(&path) {
                    Ok(()) => {}
                    Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                    Err(source) => return Err(io_err(&path, source)),
                }
            }
        }
        Ok(final_path)
    }

    /// Load the newest checkpoint that is intact and compatible with (format
    /// [`FORMAT_VERSION`], `physics_version`, `job_id`).
    ///
    /// A damaged checkpoint (bad magic, truncated, checksum mismatch, a file name that does
    /// not match the step inside, an undecodable payload) is skipped with a warning naming
    /// the file and the reason, pushed to [`Loaded::warnings`], and the previous one is
    /// tried. Returns `Ok(None)` when there is no checkpoint at all or the directory does
    /// not exist; [`CheckpointError::Corrupt`] of the newest checkpoint when every one
    /// present is damaged; [`CheckpointError::Incompatible`] when the newest intact one is
    /// from another format or physics version or another job (the caller restarts the
    /// job). A file that cannot be read is [`CheckpointError::Io`].
    pub fn load_latest<T: serde::de::DeserializeOwned>(
        &self,
        physics_version: u32,
        job_id: &str,
    ) -> Result<Option<Loaded<T>>, CheckpointError> {
        self.load_latest_at_most(physics_version, job_id, u64::MAX)
    }

    /// As [`load_latest`](Self::load_latest), among the checkpoints of a step
    /// of at most `max_step` only (the newer ones are left alone): for going
    /// back to an older checkpoint when what followed it is damaged.
    pub fn load_latest_at_most<T: serde::de::DeserializeOwned>(
        &self,
        physics_version: u32,
        job_id: &str,
        max_step: u64,
    ) -> Result<Option<Loaded<T>>, CheckpointError> {
        let mut entries = self.list_steps()?;
        entries.retain(|(step, _)| *step <= max_step);
        let mut warnings = Vec::new();
        let mut newest_damage: Option<(PathBuf, String)> = None;
        let mut damaged = 0usize;
        for (step, path) in entries.iter().rev() {
            let bytes = match fs::read(path) {
                Ok(bytes) => bytes,
                // Removed between listing and reading (another writer's retention).
                Err(e) if e.kind() == io::ErrorKind::NotFound => continue,
                Err(source) => return Err(io_err(path, source)),
            };
            match decode_checkpoint::<T>(&bytes, *step, physics_version, job_id) {
                Ok(Decoded::Usable(header, state)) => {
                    return Ok(Some(Loaded {
                        header,
                        state,
                        path: path.clone(),
                        warnings,
                    }));
                }
                Ok(Decoded::Incompatible(found)) => {
                    return Err(CheckpointError::Incompatible {
                        path: path.clone(),
                        found,
                        expected_format: FORMAT_VERSION,
                        expected_physics: physics_version,
                        expected_job: job_id.to_owned(),
                    });
                }
                Err(reason) => {
                    warnings.push(format!(
                        "checkpoint {} is damaged ({reason}); skipped it, trying the previous one",
                        path.display()
                    ));
                    damaged += 1;
                    newest_damage.get_or_insert_with(|| (path.clone(), reason));
                }
            }
        }
        match newest_damage {
            None => Ok(None),
            Some((path, reason)) => Err(CheckpointError::Corrupt {
                path,
                reason: if damaged > 1 {
                    format!("{reason} (all {damaged} checkpoints present are damaged)")
                } else {
                    format!("{reason} (it is the only checkpoint present)")
                },
            }),
        }
    }

    /// Paths of the checkpoints present, oldest first (leftover temp files ignored). An
    /// absent directory has none.
    pub fn list(&self) -> Result<Vec<PathBuf>, CheckpointError> {
        Ok(self.list_steps()?.into_iter().map(|(_, p)| p).collect())
    }

    /// Remove leftover temp files (from a crash mid-write). An absent directory has none.
    pub fn clean_temp(&self) -> Result<(), CheckpointError> {
        let entries = match fs::read_dir(&self.dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(()),
            Err(source) => return Err(io_err(&self.dir, source)),
        };
        for entry in entries {
            let entry = entry.map_err(|source| io_err(&self.dir, source))?;
            let name = entry.file_name();
            let Some(name) = name.to_str() else { continue };
            if !is_temp_name(name) {
                continue;
            }
            let path = entry.path();
            let file_type = entry.file_type().map_err(|source| io_err(&path, source))?;
            if file_type.is_dir() {
                continue;
            }
            match fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == io::ErrorKind::NotFound => {}
                Err(source) => return Err(io_err(&path, source)),
            }
        }
        Ok(())
    }

    /// `(step, path)` of every checkpoint present, ascending by step.
    fn list_steps(&self) -> Result<Vec<(u64, PathBuf)>, CheckpointError> {
        let entries = match fs::read_dir(&self.dir) {
            Ok(entries) => entries,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => return Err(io_err(&self.dir, source)),
        };
        let mut found = Vec::new();
        for entry in entries {
            let entry = entry.map_err(|source| io_err(&self.dir, source))?;
            let name = entry.file_name();
            let Some(step) = name.to_str().and_then(parse_checkpoint_name) else {
                continue;
            };
            let path = entry.path();
            let file_type = entry.file_type().map_err(|source| io_err(&path, source))?;
            if file_type.is_dir() {
                continue;
            }
            found.push((step, path));
        }
        found.sort();
        Ok(found)
    }
}

fn io_err(path: &Path, source: io::Error) -> CheckpointError {
    CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Create `path`, write `bytes` to it and fsync it.
fn write_synced(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let mut file = OpenOptions::new()
        .write(true)
        .create(true)
        .truncate(true)
        .open(path)
        .map_err(|source| io_err(path, source))?;
    file.write_all(bytes)
        .map_err(|source| io_err(path, source))?;
    file.sync_all().map_err(|source| io_err(path, source))
}

/// Fsync a directory so that a rename in it is durable. Only Unix lets a
/// directory be opened and synced; elsewhere this does nothing.
fn sync_dir(dir: &Path) -> Result<(), CheckpointError> {
    #[cfg(unix)]
    {
        fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|source| io_err(dir, source))?;
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
    }
    Ok(())
}

/// The step of a checkpoint's file name `ckpt-<digits>.bin`, if `name` is exactly the name
/// [`CheckpointDir::path_of`] gives that step.
fn parse_checkpoint_name(name: &str) -> Option<u64> {
    let digits = name.strip_prefix(NAME_PREFIX)?.strip_suffix(NAME_SUFFIX)?;
    if digits.len() < 12 || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    let step: u64 = digits.parse().ok()?;
    (format!("{step:012}") == digits).then_some(step)
}

fn is_temp_name(name: &str) -> bool {
    name.len() > TEMP_PREFIX.len() + TEMP_SUFFIX.len()
        && name.starts_with(TEMP_PREFIX)
        && name.ends_with(TEMP_SUFFIX)
}

/// The whole file for `header` (its `format_version` written as given) and `payload`.
#[cfg(test)]
fn encode_container(header: &Header, payload: &[u8]) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    encode_container_into(&mut out, header, |o| {
        o.extend_from_slice(payload);
        Ok(())
    })?;
    Ok(out)
}

/// Replaces the contents of `out` with the whole file for `header` (its `format_version`
/// written as given) and the payload `payload` appends to `out`, in place: the payload is
/// encoded where it is stored, and its length written in front of it afterwards.
fn encode_container_into(
    out: &mut Vec<u8>,
    header: &Header,
    payload: impl FnOnce(&mut Vec<u8>) -> Result<(), String>,
) -> Result<(), String> {
    let job = header.job_id.as_bytes();
    let job_len = u32::try_from(job.len()).map_err(|_| {
        format!(
            "the job id is {} bytes long, more than the format's limit of {} bytes",
            job.len(),
            u32::MAX
        )
    })?;
    out.clear();
    out.extend_from_slice(&MAGIC);
    out.extend_from_slice(&header.format_version.to_le_bytes());
    out.extend_from_slice(&header.physics_version.to_le_bytes());
    out.extend_from_slice(&header.step.to_le_bytes());
    out.extend_from_slice(&job_len.to_le_bytes());
    out.extend_from_slice(job);
    let at = out.len();
    out.extend_from_slice(&0u64.to_le_bytes());
    payload(out)?;
    let m = (out.len() - at - 8) as u64;
    out[at..at + 8].copy_from_slice(&m.to_le_bytes());
    let sum = checksum(header.format_version, out);
    out.extend_from_slice(&sum);
    Ok(())
}

/// A bounds-checked reader over a byte slice.
struct Cursor<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.remaining() < n {
            return Err(format!(
                "truncated in the {what}: {n} bytes needed at offset {}, the file is {} bytes",
                self.pos,
                self.buf.len()
            ));
        }
        let slice = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(slice)
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn u64(&mut self, what: &str) -> Result<u64, String> {
        let b = self.take(8, what)?;
        Ok(u64::from_le_bytes([
            b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7],
        ]))
    }
}

/// Check magic, header, lengths and checksum. Returns the header and, when the file is of
/// a format version this build reads, its payload; `Err` is the reason the file is damaged.
fn parse_container(bytes: &[u8]) -> Result<(Header, Option<&[u8]>), String> {
    if bytes.is_empty() {
        return Err("the file is empty (0 bytes)".to_owned());
    }
    if bytes.len() < MAGIC.len() {
        return Err(if MAGIC.starts_with(bytes) {
            format!("truncated in the magic: the file is {} bytes", bytes.len())
        } else {
            format!("bad magic bytes {bytes:02x?}: not a granjet checkpoint")
        });
    }
    let mut cur = Cursor { buf: bytes, pos: 0 };
    let magic = cur.take(MAGIC.len(), "magic")?;
    if magic != MAGIC {
        return Err(format!(
            "bad magic bytes {magic:02x?} (expected {MAGIC:02x?}): not a granjet checkpoint"
        ));
    }
    let format_version = cur.u32("format version")?;
    let physics_version = cur.u32("physics version")?;
    let step = cur.u64("step")?;
    let job_len = cur.u32("job id length")?;
    let job_len = usize::try_from(job_len)
        .map_err(|_| format!("job id length {job_len} does not fit in memory on this platform"))?;
    let job = cur.take(job_len, "job id")?;
    let job_id = std::str::from_utf8(job)
        .map_err(|e| format!("the job id is not valid UTF-8: {e}"))?
        .to_owned();
    let header = Header {
        format_version,
        physics_version,
        job_id,
        step,
    };

    let sum_len = checksum_len(format_version);
    let payload = if (OLDEST_READ_VERSION..=FORMAT_VERSION).contains(&format_version) {
        let payload_len = cur.u64("payload length")?;
        let left = cur.remaining();
        if payload_len > left as u64 {
            return Err(format!(
                "truncated: the payload length says {payload_len} bytes but only {left} bytes \
                 follow the header (the file is {} bytes)",
                bytes.len()
            ));
        }
        // Fits: it is at most `left`, a usize.
        let payload = cur.take(payload_len as usize, "payload")?;
        let trailer = cur.remaining();
        if trailer < sum_len {
            return Err(format!(
                "truncated: {trailer} of the {sum_len} checksum bytes are present after \
                 the payload (the file is {} bytes)",
                bytes.len()
            ));
        }
        if trailer > sum_len {
            return Err(format!(
                "{} unexpected bytes after the checksum (damaged length field?)",
                trailer - sum_len
            ));
        }
        Some(payload)
    } else {
        if cur.remaining() < sum_len {
            return Err(format!(
                "truncated: no room for the {sum_len}-byte checksum (the file is {} bytes)",
                bytes.len()
            ));
        }
        None
    };

    let (body, stored) = bytes.split_at(bytes.len() - sum_len);
    if checksum(format_version, body) != stored {
        let name = if sum_len == 32 { "SHA-256" } else { "XXH3-128" };
        return Err(format!(
            "{name} checksum mismatch over the first {} bytes: the file was altered or \
             partly written",
            body.len()
        ));
    }
    Ok((header, payload))
}

/// What a checkpoint file holds, from the loader's point of view.
enum Decoded<T> {
    /// Intact, compatible and decoded.
    Usable(Header, T),
    /// Intact, but of another format or physics version or another job.
    Incompatible(Header),
}

/// Decode a whole checkpoint file read from the file of `name_step`; `Err` is the reason it
/// is damaged.
fn decode_checkpoint<T: serde::de::DeserializeOwned>(
    bytes: &[u8],
    name_step: u64,
    physics_version: u32,
    job_id: &str,
) -> Result<Decoded<T>, String> {
    let (header, payload) = parse_container(bytes)?;
    if header.step != name_step {
        return Err(format!(
            "the file name says step {name_step} but the header says step {}",
            header.step
        ));
    }
    let payload = match payload {
        Some(payload) if header.physics_version == physics_version && header.job_id == job_id => {
            payload
        }
        _ => return Ok(Decoded::Incompatible(header)),
    };
    let config = bincode::config::standard().with_limit::<DECODE_LIMIT>();
    let fail = |e: &dyn std::fmt::Display| {
        format!("the payload does not decode as the expected state: {e}")
    };
    if header.format_version == OLDEST_READ_VERSION {
        let (state, used): (T, usize) =
            bincode::serde::decode_from_slice(payload, config).map_err(|e| fail(&e))?;
        if used != payload.len() {
            return Err(fail(&format!(
                "{} of its {} bytes are left over",
                payload.len() - used,
                payload.len()
            )));
        }
        return Ok(Decoded::Usable(header, state));
    }
    let mut zstd = zstd::Decoder::with_buffer(payload).map_err(|e| fail(&e))?;
    let state: T = bincode::serde::decode_from_std_read(&mut zstd, config).map_err(|e| fail(&e))?;
    let mut rest = Vec::new();
    let left = io::Read::read_to_end(&mut io::Read::take(&mut zstd, 1 << 20), &mut rest)
        .map_err(|e| fail(&e))?;
    if left > 0 {
        return Err(fail(&format!(
            "{left}{} bytes of the decompressed payload are left over",
            if left == 1 << 20 { " or more" } else { "" }
        )));
    }
    Ok(Decoded::Usable(header, state))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde::{Deserialize, Serialize};

    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    struct Inner {
        count: u32,
        pairs: Vec<(i64, f32)>,
        label: Option<String>,
    }

    #[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
    struct State {
        positions: Vec<f64>,
        inner: Inner,
        maybe: Option<u64>,
        nothing: Option<Inner>,
        name: String,
        rng: [u64; 4],
    }

    fn state(seed: u64) -> State {
        State {
            positions: (0..50)
                .map(|i| (i as f64 + seed as f64) * 0.125 - 3.0)
                .chain([-0.0, f64::INFINITY, f64::MIN_POSITIVE, 1e-300, f64::MAX])
                .collect(),
            inner: Inner {
                count: 7 + seed as u32,
                pairs: vec![(-1, 0.5), (i64::MAX, -2.25), (i64::MIN, f32::EPSILON)],
                label: Some("inner λ ✓".to_owned()),
            },
            maybe: Some(seed.wrapping_mul(0x9e37_79b9_7f4a_7c15)),
            nothing: None,
            name: format!("jet-{seed}"),
            rng: [seed, !seed, 3, u64::MAX],
        }
    }

    const JOB: &str = "job-0123abcd";
    const PHYS: u32 = 3;

    fn header(step: u64) -> Header {
        Header {
            format_version: FORMAT_VERSION,
            physics_version: PHYS,
            job_id: JOB.to_owned(),
            step,
        }
    }

    fn file_name(path: &Path) -> String {
        path.file_name().unwrap().to_str().unwrap().to_owned()
    }

    /// A directory with checkpoints at steps 100 and 200; returns the two paths.
    fn two(dir: &CheckpointDir) -> (PathBuf, PathBuf) {
        let p1 = dir.write(&header(100), &state(1)).unwrap();
        let p2 = dir.write(&header(200), &state(2)).unwrap();
        (p1, p2)
    }

    fn assert_fell_back(dir: &CheckpointDir, newest: &Path, what: &str) {
        let loaded = dir
            .load_latest::<State>(PHYS, JOB)
            .unwrap_or_else(|e| panic!("{what}: {e}"))
            .unwrap_or_else(|| panic!("{what}: nothing loaded"));
        assert_eq!(loaded.header, header(100), "{what}");
        assert_eq!(loaded.state, state(1), "{what}");
        assert_eq!(loaded.path, dir.path_of(100), "{what}");
        assert_eq!(loaded.warnings.len(), 1, "{what}: {:?}", loaded.warnings);
        assert!(
            loaded.warnings[0].contains(&file_name(newest)),
            "{what}: warning does not name the file: {}",
            loaded.warnings[0]
        );
    }

    #[test]
    fn round_trip() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path().join("a/b/ckpt"));
        let path = dir.write(&header(42), &state(5)).unwrap();
        assert_eq!(path, tmp.path().join("a/b/ckpt/ckpt-000000000042.bin"));
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.header, header(42));
        assert_eq!(loaded.state, state(5));
        assert_eq!(loaded.path, path);
        assert!(loaded.warnings.is_empty());
        // -0.0 keeps its sign bit.
        assert!(loaded.state.positions[50].is_sign_negative());
    }

    #[test]
    fn layout_is_as_documented() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let s = state(9);
        let path = dir.write(&header(0x0102_0304_0506), &s).unwrap();
        assert_eq!(file_name(&path), "ckpt-1108152157446.bin");
        let bytes = fs::read(&path).unwrap();
        let n = JOB.len();
        assert_eq!(&bytes[0..8], b"GJCKPT\0\x01");
        assert_eq!(&bytes[8..12], &FORMAT_VERSION.to_le_bytes());
        assert_eq!(&bytes[12..16], &PHYS.to_le_bytes());
        assert_eq!(&bytes[16..24], &0x0102_0304_0506u64.to_le_bytes());
        assert_eq!(&bytes[24..28], &(n as u32).to_le_bytes());
        assert_eq!(&bytes[28..28 + n], JOB.as_bytes());
        let m = u64::from_le_bytes(bytes[28 + n..36 + n].try_into().unwrap()) as usize;
        assert_eq!(bytes.len(), 36 + n + m + 16);
        // The payload is a zstd frame of the state's bincode encoding.
        let raw = bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap();
        assert_eq!(zstd::decode_all(&bytes[36 + n..36 + n + m]).unwrap(), raw);
        assert_eq!(
            &bytes[36 + n + m..],
            xxhash_rust::xxh3::xxh3_128(&bytes[..36 + n + m]).to_le_bytes()
        );
    }

    #[test]
    fn keeps_exactly_the_last_two() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        for (i, step) in [10u64, 20, 30, 40].into_iter().enumerate() {
            dir.write(&header(step), &state(i as u64)).unwrap();
        }
        assert_eq!(dir.list().unwrap(), vec![dir.path_of(30), dir.path_of(40)]);
        let names: Vec<String> = fs::read_dir(tmp.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        assert_eq!(names.len(), 2, "{names:?}");
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.header.step, 40);
        assert_eq!(loaded.state, state(3));
    }

    #[test]
    fn list_orders_numerically_and_ignores_other_names() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        dir.write(&header(999_999_999_999), &state(0)).unwrap();
        dir.write(&header(1_000_000_000_000), &state(1)).unwrap();
        for junk in [
            "ckpt-1.bin",
            "ckpt-0000000000001.bin",
            "ckpt-00000000000a.bin",
            "ckpt-000000000001.bin.bak",
            "notes.txt",
        ] {
            fs::write(tmp.path().join(junk), b"x").unwrap();
        }
        fs::create_dir(tmp.path().join("ckpt-000000000003.bin")).unwrap();
        assert_eq!(
            dir.list().unwrap(),
            vec![dir.path_of(999_999_999_999), dir.path_of(1_000_000_000_000)]
        );
        assert_eq!(
            file_name(&dir.path_of(1_000_000_000_000)),
            "ckpt-1000000000000.bin"
        );
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.header.step, 1_000_000_000_000);
    }

    #[test]
    fn writing_an_older_step_drops_the_newer_ones() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        for step in [100, 200, 300] {
            dir.write(&header(step), &state(step)).unwrap();
        }
        // The run went back to step 200 and writes 250: 300 belongs to the abandoned line.
        dir.write(&header(250), &state(250)).unwrap();
        assert_eq!(
            dir.list().unwrap(),
            vec![dir.path_of(200), dir.path_of(250)]
        );
        // Rewriting the same step replaces it.
        dir.write(&header(250), &state(7)).unwrap();
        assert_eq!(
            dir.list().unwrap(),
            vec![dir.path_of(200), dir.path_of(250)]
        );
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.state, state(7));
    }

    #[test]
    fn nothing_to_load() {
        let tmp = tempfile::tempdir().unwrap();
        let missing = CheckpointDir::new(tmp.path().join("missing"));
        assert!(missing.load_latest::<State>(PHYS, JOB).unwrap().is_none());
        assert!(missing.list().unwrap().is_empty());
        missing.clean_temp().unwrap();
        let empty = CheckpointDir::new(tmp.path());
        assert!(empty.load_latest::<State>(PHYS, JOB).unwrap().is_none());
    }

    #[test]
    fn truncated_newest_falls_back_to_previous() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (_, p2) = two(&dir);
        let full = fs::read(&p2).unwrap();
        let len = full.len();
        let header_end = 36 + JOB.len();
        for cut in [
            0,
            1,
            5,
            8,
            10,
            12,
            20,
            26,
            28,
            28 + JOB.len() / 2,
            header_end - 1,
            header_end,
            header_end + 3,
            len / 2,
            len - 33,
            len - 32,
            len - 31,
            len - 1,
        ] {
            fs::write(&p2, &full[..cut]).unwrap();
            assert_fell_back(&dir, &p2, &format!("truncated to {cut} bytes"));
        }
        // Padding at the end is damage as well.
        let mut longer = full.clone();
        longer.push(0);
        fs::write(&p2, &longer).unwrap();
        assert_fell_back(&dir, &p2, "one byte appended");
    }

    #[test]
    fn every_flipped_byte_is_detected() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (_, p2) = two(&dir);
        let full = fs::read(&p2).unwrap();
        // Every byte, two flips each, straight through the decoder.
        for pos in 0..full.len() {
            for mask in [0x01u8, 0xff] {
                let mut bad = full.clone();
                bad[pos] ^= mask;
                assert!(
                    decode_checkpoint::<State>(&bad, 200, PHYS, JOB).is_err(),
                    "flip {mask:#04x} at byte {pos} of {} not detected",
                    full.len()
                );
            }
        }
        // A sample of positions through load_latest: header, payload and checksum.
        let mut positions: Vec<usize> = (0..40).collect();
        positions.extend((40..full.len()).step_by(17));
        positions.extend(full.len() - 32..full.len());
        for pos in positions {
            let mut bad = full.clone();
            bad[pos] ^= 0x20;
            fs::write(&p2, &bad).unwrap();
            assert_fell_back(&dir, &p2, &format!("byte {pos} flipped"));
        }
    }

    #[test]
    fn all_damaged_is_corrupt_of_the_newest() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (p1, p2) = two(&dir);
        let b1 = fs::read(&p1).unwrap();
        fs::write(&p1, &b1[..b1.len() / 2]).unwrap();
        let mut b2 = fs::read(&p2).unwrap();
        b2[50] ^= 1;
        fs::write(&p2, &b2).unwrap();
        match dir.load_latest::<State>(PHYS, JOB) {
            Err(CheckpointError::Corrupt { path, reason }) => {
                assert_eq!(path, p2);
                assert!(reason.contains("XXH3-128 checksum mismatch"), "{reason}");
            }
            other => panic!("expected Corrupt, got {other:?}"),
        }
        // A lone damaged checkpoint, e.g. garbage with the right name.
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        fs::write(dir.path_of(5), b"definitely not a checkpoint").unwrap();
        let err = dir.load_latest::<State>(PHYS, JOB).unwrap_err();
        assert!(matches!(&err, CheckpointError::Corrupt { path, .. } if *path == dir.path_of(5)));
        let msg = err.to_string();
        assert!(
            msg.contains("ckpt-000000000005.bin") && msg.contains("magic"),
            "{msg}"
        );
    }

    #[test]
    fn physics_version_mismatch_is_incompatible() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (_, p2) = two(&dir);
        let err = dir.load_latest::<State>(PHYS + 1, JOB).unwrap_err();
        match &err {
            CheckpointError::Incompatible {
                path,
                found,
                expected_format,
                expected_physics,
                expected_job,
            } => {
                assert_eq!(*path, p2);
                assert_eq!(*found, header(200));
                assert_eq!(*expected_format, FORMAT_VERSION);
                assert_eq!(*expected_physics, PHYS + 1);
                assert_eq!(expected_job, JOB);
            }
            other => panic!("expected Incompatible, got {other:?}"),
        }
        let msg = err.to_string();
        assert!(msg.contains("will restart from the beginning"), "{msg}");
        assert!(msg.contains("ckpt-000000000200.bin"), "{msg}");
    }

    #[test]
    fn other_job_or_format_is_incompatible() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        two(&dir);
        let err = dir.load_latest::<State>(PHYS, "another-job").unwrap_err();
        assert!(matches!(err, CheckpointError::Incompatible { .. }), "{err}");

        // An intact file of a future format version: recognised, not reported as damage.
        let future = Header {
            format_version: FORMAT_VERSION + 1,
            ..header(300)
        };
        let bytes = encode_container(&future, b"whatever a later format holds").unwrap();
        fs::write(dir.path_of(300), bytes).unwrap();
        match dir.load_latest::<State>(PHYS, JOB) {
            Err(CheckpointError::Incompatible { found, .. }) => assert_eq!(found, future),
            other => panic!("expected Incompatible, got {other:?}"),
        }
        // An intact file of a format before the XXH3 checksum (its trailer a SHA-256):
        // recognised as well; the same file with one byte flipped is damage, found by the
        // SHA-256.
        let old = Header {
            format_version: FIRST_XXH3_VERSION - 1,
            ..header(400)
        };
        let bytes = encode_container(&old, b"an older format's payload").unwrap();
        let n = bytes.len();
        assert_eq!(
            &bytes[n - 32..],
            Sha256::digest(&bytes[..n - 32]).as_slice()
        );
        fs::write(dir.path_of(400), &bytes).unwrap();
        match dir.load_latest::<State>(PHYS, JOB) {
            Err(CheckpointError::Incompatible { found, .. }) => assert_eq!(found, old),
            other => panic!("expected Incompatible, got {other:?}"),
        }
        let mut bad = bytes.clone();
        bad[n - 40] ^= 1;
        let why = decode_checkpoint::<State>(&bad, 400, PHYS, JOB)
            .err()
            .unwrap();
        assert!(why.contains("SHA-256 checksum mismatch"), "{why}");
        // Writing with a foreign format version is refused.
        let err = dir.write(&future, &state(0)).unwrap_err();
        assert!(
            matches!(&err, CheckpointError::Io { source, .. } if source.kind() == io::ErrorKind::InvalidInput),
            "{err}"
        );
    }

    #[test]
    fn format_4_with_its_payload_uncompressed_is_still_read() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let s = state(4);
        let raw = bincode::serde::encode_to_vec(&s, bincode::config::standard()).unwrap();
        let v4 = Header {
            format_version: OLDEST_READ_VERSION,
            ..header(500)
        };
        fs::write(dir.path_of(500), encode_container(&v4, &raw).unwrap()).unwrap();
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!((&loaded.header, &loaded.state), (&v4, &s));
        // Bytes after the state are damage in format 4 as in 5.
        let mut longer = raw.clone();
        longer.push(0);
        let bytes = encode_container(&v4, &longer).unwrap();
        let why = decode_checkpoint::<State>(&bytes, 500, PHYS, JOB)
            .err()
            .unwrap();
        assert!(
            why.contains("1 of its") && why.contains("left over"),
            "{why}"
        );
        // A format-5 file whose payload is not a zstd frame is damage, not a panic.
        let bytes = encode_container(&header(500), &raw).unwrap();
        let why = decode_checkpoint::<State>(&bytes, 500, PHYS, JOB)
            .err()
            .unwrap();
        assert!(why.contains("does not decode"), "{why}");
    }

    #[test]
    fn wrong_state_type_is_corrupt() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        dir.write(&header(1), &"just a string").unwrap();
        let err = dir.load_latest::<State>(PHYS, JOB).unwrap_err();
        assert!(matches!(err, CheckpointError::Corrupt { .. }), "{err}");
        // Leftover bytes after the decoded state are damage too.
        let err = dir.load_latest::<u8>(PHYS, JOB).unwrap_err();
        assert!(err.to_string().contains("left over"), "{err}");
    }

    #[test]
    fn renamed_file_is_corrupt() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (p1, p2) = two(&dir);
        fs::rename(&p1, dir.path_of(300)).unwrap();
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.path, p2);
        assert_eq!(loaded.warnings.len(), 1);
        assert!(loaded.warnings[0].contains("ckpt-000000000300.bin"));
    }

    #[test]
    fn leftover_temp_file_is_ignored_and_cleaned() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = CheckpointDir::new(tmp.path());
        let (p1, p2) = two(&dir);
        let temp = tmp.path().join(".ckpt-000000000300.4242.tmp");
        fs::write(&temp, b"GJCKPT\0\x01 half a checkpoint").unwrap();
        let other = tmp.path().join("notes.txt");
        fs::write(&other, b"keep me").unwrap();
        assert_eq!(dir.list().unwrap(), vec![p1.clone(), p2.clone()]);
        let loaded = dir.load_latest::<State>(PHYS, JOB).unwrap().unwrap();
        assert_eq!(loaded.path, p2);
        assert!(loaded.warnings.is_empty());
        // Retention leaves temp files alone too.
        dir.write(&header(250), &state(3)).unwrap();
        assert!(temp.exists());
        dir.clean_temp().unwrap();
        assert!(!temp.exists());
        assert!(other.exists());
        assert_eq!(dir.list().unwrap(), vec![p2, dir.path_of(250)]);
    }

    #[test]
    fn same_state_gives_identical_bytes() {
        let tmp = tempfile::tempdir().unwrap();
        let a = CheckpointDir::new(tmp.path().join("a"));
        let b = CheckpointDir::new(tmp.path().join("b"));
        let pa = a.write(&header(77), &state(4)).unwrap();
        let first = fs::read(&pa).unwrap();
        let pb = b.write(&header(77), &state(4)).unwrap();
        assert_eq!(first, fs::read(&pb).unwrap());
        // Rewriting in place as well.
        a.write(&header(77), &state(4)).unwrap();
        assert_eq!(first, fs::read(&pa).unwrap());
    }

    #[test]
    fn arbitrary_bytes_never_panic() {
        // Deterministic pseudo-random garbage, with and without a valid magic.
        let mut x: u64 = 0x243f_6a88_85a3_08d3;
        let mut next = || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x
        };
        for round in 0..2000 {
            let len = (next() % 200) as usize;
            let mut bytes: Vec<u8> = (0..len).map(|_| next() as u8).collect();
            if round % 2 == 0 && len >= 8 {
                bytes[..8].copy_from_slice(&MAGIC);
            }
            if round % 4 == 0 && len >= 12 {
                bytes[8..12].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
            }
            assert!(decode_checkpoint::<State>(&bytes, 0, PHYS, JOB).is_err());
        }
        // Intact files whose payload claims absurd lengths: refused, not allocated.
        for raw in [
            vec![0xfd, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
            vec![0xfd, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x80],
        ] {
            let payload = zstd::encode_all(&raw[..], ZSTD_LEVEL).unwrap();
            let bytes = encode_container(&header(0), &payload).unwrap();
            assert!(decode_checkpoint::<String>(&bytes, 0, PHYS, JOB).is_err());
            assert!(decode_checkpoint::<Vec<u64>>(&bytes, 0, PHYS, JOB).is_err());
            assert!(decode_checkpoint::<Vec<Vec<u8>>>(&bytes, 0, PHYS, JOB).is_err());
        }
    }
}
