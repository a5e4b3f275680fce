//! Job locks: a create-exclusive file holding host and pid, so two
//! `granjet run` processes never run the same job. A lock whose process is
//! gone (same host, no such pid) is stale and taken over.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

/// This machine's host name.
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// Who holds a lock.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Holder {
    /// Host name.
    pub host: String,
    /// Process id.
    pub pid: u32,
}

impl Holder {
    /// True when the holder is a live process on this host, or on another host
    /// (which cannot be checked from here).
    pub fn alive(&self) -> bool {
        self.host != host() || Path::new(&format!("/proc/{}", self.pid)).exists()
    }
}

/// Read a lock file's holder.
pub fn holder(path: &Path) -> Option<Holder> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut host = None;
    let mut pid = None;
    for l in text.lines() {
        if let Some(h) = l.strip_prefix("host=") {
            host = Some(h.to_string());
        } else if let Some(p) = l.strip_prefix("pid=") {
            pid = p.parse().ok();
        }
    }
    Some(Holder {
        host: host?,
        pid: pid?,
    })
}

/// A held lock, released on drop.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
}

impl Lock {
    /// Take the lock of a job directory; `Ok(None)` when a live process holds it.
    pub fn acquire(dir: &Path) -> Result<Option<Lock>> {
        let path = dir.join("lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    let text = format!("host={}\npid={}\n", host(), std::process::id());
                    f.write_all(text.as_bytes())
                        .and_then(|_| f.sync_all())
                        .map_err(Error::io(&path))?;
                    return Ok(Some(Lock { path }));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => match holder(&path) {
                    Some(h) if h.alive() => return Ok(None),
                    // Stale (dead process) or unreadable (a crash mid-write): take it over.
                    _ => {
                        let _ = std::fs::remove_file(&path);
                    }
                },
                Err(e) => return Err(Error::io(&path)(e)),
            }
        }
        Ok(None)
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exclusive_and_stale_takeover() {
        let d = tempfile::tempdir().unwrap();
        let a = Lock::acquire(d.path()).unwrap().expect("free");
        assert!(
            Lock::acquire(d.path()).unwrap().is_none(),
            "held by this live process"
        );
        drop(a);
        // A lock of a dead process on this host is stale (pids stay below the largest pid_max, 2^22).
        std::fs::write(
            d.path().join("lock"),
            format!("host={}\npid=4194304\n", host()),
        )
        .unwrap();
        assert!(
            Lock::acquire(d.path()).unwrap().is_some(),
            "stale lock taken over"
        );
    }
}
