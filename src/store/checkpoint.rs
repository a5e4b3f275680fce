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

/// The cause an error keeps: another library's error, or a message.
type Cause = Box<dyn std::error::Error + Send + Sync>;

/// The state could not be encoded: the encoder's error, kept as the cause of the
/// [`io::ErrorKind::InvalidInput`] error that [`CheckpointDir::write`] reports.
#[derive(Debug, thiserror::Error)]
#[error("cannot encode the state: {0}")]
struct Unencodable(#[source] Cause);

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
        /// The decoder's error (bincode's, or zstd's within it), when the payload did not
        /// decode.
        #[source]
        source: Option<Box<dyn std::error::Error + Send + Sync>>,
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
        let invalid = |cause: Cause| CheckpointError::Io {
            path: final_path.clone(),
            source: io::Error::new(io::ErrorKind::InvalidInput, cause),
        };
        if header.format_version != FORMAT_VERSION {
            return Err(invalid(
                format!(
                    "header.format_version is {} but this build writes format version {FORMAT_VERSION}",
                    header.format_version
                )
                .into(),
            ));
        }
        // A poisoned lock only means a panic during an earlier write: the buffer is
        // cleared before use all the same.
        let mut bytes = self
            .buffer
            .0
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        encode_container_into(&mut bytes, header, |out| {
            let fail = |e: Cause| -> Cause { Box::new(Unencodable(e)) };
            let zstd = zstd::Encoder::new(out, ZSTD_LEVEL).map_err(|e| fail(e.into()))?;
            // bincode writes value by value: buffered, so that zstd takes large blocks.
            let mut w = io::BufWriter::with_capacity(1 << 16, zstd);
            bincode::serde::encode_into_std_write(state, &mut w, bincode::config::standard())
                .map_err(|e| fail(e.into()))?;
            let zstd = w.into_inner().map_err(|e| fail(e.into_error().into()))?;
            zstd.finish().map(|_| ()).map_err(|e| fail(e.into()))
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
        crate::store::kill_point::reached("checkpoint");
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
        let mut newest_damage: Option<(PathBuf, Damage)> = None;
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
                Err(damage) => {
                    let reason = &damage.reason;
                    warnings.push(format!(
                        "checkpoint {} is damaged ({reason}); skipped it, trying the previous one",
                        path.display()
                    ));
                    damaged += 1;
                    newest_damage.get_or_insert_with(|| (path.clone(), damage));
                }
            }
        }
        match newest_damage {
            None => Ok(None),
            Some((path, Damage { reason, source })) => Err(CheckpointError::Corrupt {
                path,
                reason: if damaged > 1 {
                    format!("{reason} (all {damaged} checkpoints present are damaged)")
                } else {
                    format!("{reason} (it is the only checkpoint present)")
                },
                source,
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
fn encode_container(header: &Header, payload: &[u8]) -> Result<Vec<u8>, Cause> {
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
    payload: impl FnOnce(&mut Vec<u8>) -> Result<(), Cause>,
) -> Result<(), Cause> {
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

/// Why a checkpoint file is damaged: the reason, and the decoder's error when the payload
/// did not decode.
struct Damage {
    reason: String,
    source: Option<Cause>,
}

impl From<String> for Damage {
    fn from(reason: String) -> Self {
        Damage {
            reason,
            source: None,
        }
    }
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
) -> Result<Decoded<T>, Damage> {
    let (header, payload) = parse_container(bytes)?;
    if header.step != name_step {
        return Err(format!(
            "the file name says step {name_step} but the header says step {}",
            header.step
        )
        .into());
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
    // The decoder's error, kept as the cause.
    let undecodable = |e: Cause| Damage {
        reason: fail(&e),
        source: Some(e),
    };
    if header.format_version == OLDEST_READ_VERSION {
        let (state, used): (T, usize) = bincode::serde::decode_from_slice(payload, config)
            .map_err(|e| undecodable(e.into()))?;
        if used != payload.len() {
            return Err(fail(&format!(
                "{} of its {} bytes are left over",
                payload.len() - used,
                payload.len()
            ))
            .into());
        }
        return Ok(Decoded::Usable(header, state));
    }
    let mut zstd = zstd::Decoder::with_buffer(payload).map_err(|e| undecodable(e.into()))?;
    let state: T = bincode::serde::decode_from_std_read(&mut zstd, config)
        .map_err(|e| undecodable(e.into()))?;
    let mut rest = Vec::new();
    let left = io::Read::read_to_end(&mut io::Read::take(&mut zstd, 1 << 20), &mut rest)
        .map_err(|e| undecodable(e.into()))?;
    if left > 0 {
        return Err(fail(&format!(
            "{left}{} bytes of the decompressed payload are left over",
            if left == 1 << 20 { " or more" } else { "" }
        ))
        .into());
    }
    Ok(Decoded::Usable(header, state))
}

#[cfg(test)]
mod tests;
