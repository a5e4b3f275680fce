//! Storage faults: what went wrong when a file could not be written (a full
//! or read-only filesystem, a directory removed under a running job, missing
//! permissions, an I/O error of the device) and how to recover.
//!
//! A [`StorageFailure`] names the operation, the path, the cause reported by
//! the system or the HDF5 library, the filesystem (its mount point) and, once
//! the job runner has filled them in, the step the job resumes from and the
//! command to run again. Its `Display` is the whole message a user sees.

use crate::store::checkpoint::CheckpointError;
use crate::store::frames::H5mdError;
use crate::store::telemetry::TelemetryError;
use std::io;
use std::path::{Path, PathBuf};

/// What kind of storage fault a failed operation was.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum FaultKind {
    /// No space left (`ENOSPC`) or the disk quota is used up (`EDQUOT`).
    Full,
    /// The filesystem is read-only (`EROFS`), or turned read-only after an error.
    ReadOnly,
    /// A file or directory on the way is gone (`ENOENT`, `ENOTDIR`).
    Missing,
    /// Permission denied (`EACCES`, `EPERM`).
    Denied,
    /// The device reported an I/O error (`EIO`) and the filesystem still takes writes.
    Device,
}

impl FaultKind {
    /// The fault an `errno` value stands for, if it is a storage fault.
    pub fn of_errno(errno: i32) -> Option<Self> {
        Some(match errno {
            28 | 122 => Self::Full,
            30 => Self::ReadOnly,
            2 | 20 => Self::Missing,
            1 | 13 => Self::Denied,
            5 => Self::Device,
            _ => return None,
        })
    }

    /// The fault of an I/O error, if it is a storage fault.
    pub fn of_io(e: &io::Error) -> Option<Self> {
        e.raw_os_error().and_then(Self::of_errno)
    }
}

/// The `errno` and its text in an HDF5 error message
/// (`…, errno = 28, error message = 'No space left on device', …`).
pub fn hdf5_errno(message: &str) -> Option<(i32, String)> {
    let rest = &message[message.find("errno = ")? + "errno = ".len()..];
    let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
    let errno = digits.parse().ok()?;
    let text = rest
        .find("error message = '")
        .map(|k| &rest[k + "error message = '".len()..])
        .and_then(|s| s.split('\'').next())
        .map(str::to_owned)
        .unwrap_or_else(|| io::Error::from_raw_os_error(errno).to_string());
    Some((errno, text))
}

/// Where a job resumes after a storage failure.
#[derive(Clone, Debug, PartialEq)]
pub enum Resume {
    /// Not known here (the caller did not say).
    Unknown,
    /// From the beginning: there is no checkpoint yet.
    Start,
    /// From the checkpoint of `step` (simulated time `t`).
    Checkpoint {
        /// Step of the checkpoint.
        step: u64,
        /// Its simulated time.
        t: f64,
    },
    /// From its final checkpoint: only the products are left to write.
    Products,
}

/// A file operation of a job that failed for a reason of the storage.
#[derive(Clone, Debug)]
pub struct StorageFailure {
    /// What granjet was doing, e.g. "write the frames segment".
    pub op: String,
    /// The file or directory.
    pub path: PathBuf,
    /// The cause as the system (or the HDF5 library) reported it.
    pub cause: String,
    /// The kind of fault.
    pub kind: FaultKind,
    /// Mount point of the filesystem holding `path`, when it can be found.
    pub mount: Option<PathBuf>,
    /// Where the job resumes.
    pub resume: Resume,
    /// The command that resumes the job.
    pub rerun: Option<String>,
    /// Set when the job's `FAILED` file could not be written either: why.
    pub no_marker: Option<String>,
}

/// An I/O error of the storage operation `op` on `path`, before it is sorted:
/// [`crate::error::Error`] takes it as a storage failure when it is one
/// ([`StorageFailure::of_io`]), as a plain I/O error of that path otherwise.
#[derive(Debug)]
pub struct IoFailure {
    /// What was being done ("write", "sync the directory", …).
    pub op: String,
    /// The file or directory.
    pub path: PathBuf,
    /// The cause.
    pub source: io::Error,
}

impl IoFailure {
    /// The I/O errors of `op` on `path`, as [`IoFailure`]s.
    pub fn of<'a>(op: &'a str, path: &'a Path) -> impl FnOnce(io::Error) -> Self + 'a {
        move |source| Self {
            op: op.to_owned(),
            path: path.to_path_buf(),
            source,
        }
    }
}

impl StorageFailure {
    /// A failure of `op` on `path` with `cause`; `kind` is refined by a probe
    /// of the filesystem when the device reported an I/O error (a filesystem
    /// that remounted itself read-only after an error reports `EIO` on files
    /// open before and `EROFS` on new ones).
    pub fn new(op: &str, path: &Path, cause: String, kind: FaultKind) -> Self {
        let kind = match kind {
            FaultKind::Device => probe(path).unwrap_or(FaultKind::Device),
            k => k,
        };
        Self {
            op: op.to_owned(),
            path: path.to_path_buf(),
            cause,
            kind,
            mount: mount_point(path),
            resume: Resume::Unknown,
            rerun: None,
            no_marker: None,
        }
    }

    /// The failure of `op` on `path` with the I/O error `e`, if it is a storage fault.
    pub fn of_io(op: &str, path: &Path, e: &io::Error) -> Option<Self> {
        FaultKind::of_io(e).map(|k| Self::new(op, path, e.to_string(), k))
    }

    /// The failure of `op` on `path` with the HDF5 error text `message`, if it
    /// carries an `errno` of a storage fault, or if a probe of the directory
    /// finds the filesystem full, read-only or gone.
    pub fn of_hdf5(op: &str, path: &Path, message: &str) -> Option<Self> {
        match hdf5_errno(message) {
            Some((errno, text)) => FaultKind::of_errno(errno)
                .map(|k| Self::new(op, path, format!("{text} (os error {errno})"), k)),
            None => probe(path).map(|k| Self::new(op, path, first_line(message), k)),
        }
    }

    /// The failure of `op` with the checkpoint error `e`, if it is a storage fault.
    pub fn of_checkpoint(op: &str, e: &CheckpointError) -> Option<Self> {
        match e {
            CheckpointError::Io { path, source } => Self::of_io(op, path, source),
            _ => None,
        }
    }

    /// The failure of `op` with the telemetry error `e`, if it is a storage fault.
    pub fn of_telemetry(op: &str, e: &TelemetryError) -> Option<Self> {
        match e {
            TelemetryError::Io { path, source } => Self::of_io(op, path, source),
            _ => None,
        }
    }

    /// The failure of `op` with the frame store's error `e`, if it is a storage fault.
    pub fn of_frames(op: &str, e: &H5mdError) -> Option<Self> {
        match e {
            H5mdError::Hdf5 { path, source } => Self::of_hdf5(op, path, &source.to_string()),
            H5mdError::Io { path, source } => Self::of_io(op, path, source),
            _ => None,
        }
    }

    fn what(&self) -> &'static str {
        match self.kind {
            FaultKind::Full => "the filesystem is full",
            FaultKind::ReadOnly => "the filesystem is read-only",
            FaultKind::Missing => "it, or a directory above it, is gone",
            FaultKind::Denied => "permission denied",
            FaultKind::Device => "the storage device reported an I/O error",
        }
    }

    fn fix(&self) -> String {
        let fs = self
            .mount
            .as_ref()
            .map(|m| format!("the filesystem mounted at {}", m.display()))
            .unwrap_or_else(|| "the filesystem".to_owned());
        let dir = self.path.parent().unwrap_or(Path::new("."));
        match self.kind {
            FaultKind::Full => format!(
                "Free space on {fs} (`df -h {}` shows how much is left; a job needs about twice \
                 its frames.h5 while it joins its products)",
                self.mount.as_deref().unwrap_or(dir).display()
            ),
            FaultKind::ReadOnly => format!(
                "Make {fs} writable again (after a storage error: unmount it, check it with \
                 fsck, mount it read-write)"
            ),
            FaultKind::Missing => format!(
                "Something removed {} or a directory above it while the job ran; make sure \
                 nothing deletes files under the job directory while it runs",
                self.path.display()
            ),
            FaultKind::Denied => format!("Make {} writable for this user", dir.display()),
            FaultKind::Device => {
                format!("Check the device under {fs} (the kernel log, `dmesg`, says more)")
            }
        }
    }
}

impl std::fmt::Display for StorageFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "cannot {} {}: {} ({}). {}, then run ",
            self.op,
            self.path.display(),
            self.what(),
            self.cause,
            self.fix()
        )?;
        match &self.rerun {
            Some(c) => write!(f, "`{c}` again")?,
            None => write!(f, "the same command again")?,
        }
        match &self.resume {
            Resume::Unknown => {}
            Resume::Start => write!(
                f,
                ": the job starts from the beginning (it had no checkpoint yet)"
            )?,
            Resume::Checkpoint { step, t } => write!(
                f,
                ": the job resumes from its checkpoint at step {step} (t = {t:.3})"
            )?,
            Resume::Products => write!(
                f,
                ": the job resumes from its final checkpoint and only writes its products"
            )?,
        }
        write!(f, ".")?;
        if let Some(why) = &self.no_marker {
            write!(
                f,
                " Its FAILED file could not be written either ({why}), so `granjet status` \
                 shows the job as partial or pending until it runs again."
            )?;
        }
        Ok(())
    }
}

fn first_line(s: &str) -> String {
    s.lines().next().unwrap_or_default().trim().to_owned()
}

/// Find out whether the filesystem of `path` takes a new file: create, write,
/// sync and remove a small probe file in the nearest existing directory at or
/// above `path`'s parent. `None` when it does (or the fault is not one of space,
/// read-only or permission), else the fault found; `Missing` when `path`'s
/// parent directory is gone.
fn probe(path: &Path) -> Option<FaultKind> {
    let parent = path.parent().filter(|p| !p.as_os_str().is_empty());
    let parent = parent.unwrap_or(Path::new("."));
    if !parent.is_dir() {
        return Some(FaultKind::Missing);
    }
    let probe = parent.join(format!(".granjet-probe-{}", std::process::id()));
    let r = (|| {
        use std::io::Write;
        let mut f = std::fs::File::create(&probe)?;
        f.write_all(&[0u8; 4096])?;
        f.sync_all()
    })();
    let _ = std::fs::remove_file(&probe);
    match r {
        Ok(()) => None,
        Err(e) => FaultKind::of_io(&e).filter(|k| *k != FaultKind::Missing),
    }
}

/// The mount point of the filesystem holding `path` (Linux: from
/// `/proc/self/mountinfo`; the longest mount point above the nearest existing
/// ancestor of `path`).
pub fn mount_point(path: &Path) -> Option<PathBuf> {
    let abs = if path.is_absolute() {
        path.to_path_buf()
    } else {
        std::env::current_dir().ok()?.join(path)
    };
    let existing = abs.ancestors().find(|a| a.exists())?;
    let real = std::fs::canonicalize(existing).ok()?;
    let info = std::fs::read_to_string("/proc/self/mountinfo").ok()?;
    info.lines()
        .filter_map(|l| l.split(' ').nth(4).map(unescape))
        .map(PathBuf::from)
        .filter(|m| real.starts_with(m))
        .max_by_key(|m| m.as_os_str().len())
}

/// Undo mountinfo's octal escapes (`\040` for a space, …).
fn unescape(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'\\' && i + 4 <= b.len() && b[i + 1..i + 4].iter().all(u8::is_ascii_digit) {
            let v = u32::from(b[i + 1] - b'0') * 64
                + u32::from(b[i + 2] - b'0') * 8
                + u32::from(b[i + 3] - b'0');
            out.push(v as u8);
            i += 4;
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn errno_from_an_hdf5_message() {
        let m = "H5Fflush(): unable to flush file's cached information: file write failed: \
                 time = Sun Dec 13 08:53:51 2026\n, filename = 'x.h5', file descriptor = 4, \
                 errno = 28, error message = 'No space left on device', buf = 0x7f, total";
        assert_eq!(hdf5_errno(m), Some((28, "No space left on device".into())));
        assert_eq!(hdf5_errno("H5Dwrite(): can't write data"), None);
        let f = StorageFailure::of_hdf5("write the frames segment", Path::new("a/b.h5"), m)
            .expect("ENOSPC is a storage fault");
        assert_eq!(f.kind, FaultKind::Full);
        let text = f.to_string();
        assert!(text.starts_with("cannot write the frames segment a/b.h5: the filesystem is full (No space left on device (os error 28)). Free space on"), "{text}");
        assert!(!text.contains("0x7f"), "no HDF5 noise: {text}");
    }

    #[test]
    fn kinds_and_the_message() {
        assert_eq!(FaultKind::of_errno(30), Some(FaultKind::ReadOnly));
        assert_eq!(FaultKind::of_errno(122), Some(FaultKind::Full));
        assert_eq!(FaultKind::of_errno(22), None);
        let e = io::Error::from_raw_os_error(30);
        let mut f = StorageFailure::of_io("write the checkpoint", Path::new("/nonexistent/x"), &e)
            .expect("EROFS");
        f.resume = Resume::Checkpoint { step: 2500, t: 4.5 };
        f.rerun = Some("granjet run c.toml".into());
        let text = f.to_string();
        assert!(text.contains("the filesystem is read-only"), "{text}");
        assert!(text.contains("then run `granjet run c.toml` again: the job resumes from its checkpoint at step 2500 (t = 4.500)."), "{text}");
        assert_eq!(f.mount.as_deref(), Some(Path::new("/")));
    }

    #[test]
    fn mountinfo_escapes() {
        assert_eq!(unescape("/mnt/a\\040b"), "/mnt/a b");
        assert_eq!(unescape("/plain"), "/plain");
    }
}
