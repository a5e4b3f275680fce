//! Job locks: a file `lock` in the job directory naming its holder (host,
//! pid, boot id, start time and, inside a Slurm job, the Slurm job id), so two
//! processes (local runs or array tasks, on one machine or on a shared
//! filesystem) never run the same job. A lock is stale, and taken over, when
//! its holder is gone ([`Holder::alive`]: on this host, exactly; on another
//! host, by Slurm).
//!
//! **Taking a lock.** The lock's text is written to a temp file of its own,
//! fsynced, and hard-linked to `lock`: the link is made only where no `lock`
//! exists (atomically, also over NFS), so a lock file appears whole, and a
//! reader never finds one half-written and takes it for stale. (Where a
//! filesystem has no hard links, the file is created exclusively and written,
//! as before.)
//!
//! **Taking over a stale lock, once.** Removing a stale lock and creating
//! one's own is two steps; two processes that both read the same stale lock
//! must not both remove "it", since the second removal could hit the lock the
//! first had created meanwhile. So a stale lock of text `S` is removed only by
//! the process that holds the *claim* on `S`: the file `lock.takeover-<hash of
//! S>`, made the same create-exclusive way. While it holds the claim, that
//! process re-reads `lock` and removes it only if it still holds `S`; nobody
//! else can have removed `S` in between (its holder is dead, and only the
//! claim's holder removes it), and `S` cannot come back (every lock's text
//! has a nonce), so what it removes is the stale lock and nothing else. It
//! then drops the claim and, like everyone, tries to create `lock`: of any
//! number of processes, exactly one succeeds, because creating is
//! exclusive, and the others find a live holder. A claim whose holder died in
//! the moment it held it is itself taken over the same way, by a claim on the
//! claim.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

mod holder;

pub use holder::{boot_id, holder, host, Holder, ProcStat};

/// The lock file's name in a job directory.
pub const LOCK_FILE: &str = "lock";

/// How long a process waits, in all, for another that is taking over the same
/// stale lock (a claim is held for a few file operations) before it counts
/// the job as running elsewhere.
const CONTENDED_TRIES: usize = 400;
const CONTENDED_PAUSE: std::time::Duration = std::time::Duration::from_millis(5);

/// Claims of claims, at most: each level needs a process killed in the few
/// file operations it held the claim below.
const MAX_CLAIM_DEPTH: usize = 4;

/// A held lock, released on drop.
#[derive(Debug)]
pub struct Lock {
    path: PathBuf,
    text: String,
}

impl Lock {
    /// Take the lock of a job directory; `Ok(None)` when a live process holds it.
    pub fn acquire(dir: &Path) -> Result<Option<Lock>> {
        let path = dir.join(LOCK_FILE);
        let text = Holder::me().to_text(&nonce());
        for _ in 0..CONTENDED_TRIES {
            if create_whole(&path, &text).map_err(Error::io(&path))? {
                clean_leftovers(dir);
                return Ok(Some(Lock { path, text }));
            }
            let seen = match std::fs::read(&path) {
                Ok(b) => b,
                // Released (or taken over) since: try again.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(e) => return Err(Error::io(&path)(e)),
            };
            match std::str::from_utf8(&seen).ok().and_then(Holder::parse) {
                Some(h) if h.alive() => return Ok(None),
                // Where locks are created without a hard link, a live process
                // may still be writing this one.
                None if recent(&path) => {
                    std::thread::sleep(CONTENDED_PAUSE);
                    continue;
                }
                _ => {}
            }
            // Stale (dead holder) or unreadable (damaged by a crash): take it over.
            match take_over(&path, &seen, 0).map_err(Error::io(&path))? {
                Step::Progress => {}
                Step::Contended => std::thread::sleep(CONTENDED_PAUSE),
            }
        }
        Ok(None)
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for Lock {
    fn drop(&mut self) {
        // Only this lock: never one another process took over and holds now.
        if std::fs::read(&self.path).is_ok_and(|b| b == self.text.as_bytes()) {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// What an attempt at taking over a stale file came to.
#[derive(Debug, PartialEq, Eq)]
enum Step {
    /// The stale file is gone (removed now, or before): try to create again.
    Progress,
    /// A live process holds the claim on it: wait a moment.
    Contended,
}

/// Remove the file at `path` if it still holds `stale`, the text of a holder
/// found dead, such that of any number of processes doing this at once at
/// most one removes it and none removes anything else (see the module's
/// docs).
fn take_over(path: &Path, stale: &[u8], depth: usize) -> std::io::Result<Step> {
    let claim = claim_path(path, stale);
    let me = Holder::me().to_text(&nonce());
    if create_whole(&claim, &me)? {
        // Holding the claim on `stale`: nobody else removes it now, and its
        // text never comes back once removed.
        let removed = match std::fs::read(path) {
            Ok(now) if now == stale => match std::fs::remove_file(path) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => Err(e),
                _ => Ok(()),
            },
            _ => Ok(()),
        };
        if std::fs::read(&claim).is_ok_and(|b| b == me.as_bytes()) {
            let _ = std::fs::remove_file(&claim);
        }
        removed?;
        return Ok(Step::Progress);
    }
    let held = match std::fs::read(&claim) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Step::Progress),
        Err(e) => return Err(e),
    };
    let live = std::str::from_utf8(&held)
        .ok()
        .and_then(Holder::parse)
        .is_some_and(|h| h.alive());
    if live || depth >= MAX_CLAIM_DEPTH {
        return Ok(Step::Contended);
    }
    // The claim's holder died holding it: the claim is stale in turn.
    take_over(&claim, &held, depth + 1)?;
    Ok(Step::Progress)
}

/// The claim on the stale text `stale` of the file `path`.
fn claim_path(path: &Path, stale: &[u8]) -> PathBuf {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    path.with_file_name(format!(
        "{name}.takeover-{:016x}",
        xxhash_rust::xxh3::xxh3_64(stale)
    ))
}

/// Create the file `path` holding `text`, whole, unless it exists: `true`
/// when this call created it.
fn create_whole(path: &Path, text: &str) -> std::io::Result<bool> {
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let tmp = path.with_file_name(format!("{name}.new-{}", nonce()));
    let written = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()
    })();
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(e);
    }
    let linked = match std::fs::hard_link(&tmp, path) {
        Ok(()) => Ok(true),
        // Over NFS a link whose reply was lost is sent again and answers
        // "exists" although it was made: the temp file's link count tells.
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
            use std::os::unix::fs::MetadataExt;
            Ok(std::fs::metadata(&tmp).is_ok_and(|m| m.nlink() == 2))
        }
        Err(e) => Err(e),
    };
    let _ = std::fs::remove_file(&tmp);
    match linked {
        Err(e) if no_hard_links(&e) => create_exclusive(path, text),
        r => r,
    }
}

/// Filesystems without hard links answer `EPERM` (vfat, some FUSE) or
/// `EOPNOTSUPP`.
fn no_hard_links(e: &std::io::Error) -> bool {
    matches!(
        e.raw_os_error(),
        Some(libc::EPERM) | Some(libc::EOPNOTSUPP) | Some(libc::ENOSYS)
    )
}

/// Create-exclusive and write: a reader may see the file before its text.
fn create_exclusive(path: &Path, text: &str) -> std::io::Result<bool> {
    match std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(path)
    {
        Ok(mut f) => {
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            Ok(true)
        }
        Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => Ok(false),
        Err(e) => Err(e),
    }
}

/// Remove what dead processes left beside the lock: temp files (killed
/// between writing and linking one) and claims (killed while holding one,
/// after removing the stale lock). Claims go through [`take_over`], since a
/// claim read here may be replaced by a live one before it is removed.
fn clean_leftovers(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    let prefix = format!("{LOCK_FILE}.");
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !name.starts_with(&prefix) {
            continue;
        }
        let Ok(text) = std::fs::read(e.path()) else {
            continue;
        };
        // A temp file being written may not parse yet: left alone.
        let Some(h) = std::str::from_utf8(&text).ok().and_then(Holder::parse) else {
            continue;
        };
        if h.alive() {
            continue;
        }
        if name.contains(".new-") {
            // A temp file of a dead process: nobody links it any more. (Only
            // a whole one, and not a recent one: a temp file being written
            // may parse, cut short, as a holder that does not exist.)
            if text.ends_with(b"\n") && !recent(&e.path()) {
                let _ = std::fs::remove_file(e.path());
            }
        } else if name.contains(".takeover-") {
            let _ = take_over(&e.path(), &text, 1);
        }
    }
}

/// True when the file at `path` was modified in the last 10 s (or in the
/// future, by a clock of another host).
fn recent(path: &Path) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .is_ok_and(|t| t.elapsed().map_or(true, |d| d.as_secs() < 10))
}

/// A text no other lock of this or any process has: the holder's identity
/// (pid, start time, boot id) is in the lock beside it, so the wall clock in
/// nanoseconds and a counter are enough.
fn nonce() -> String {
    use std::sync::atomic::{AtomicU64, Ordering};
    static COUNT: AtomicU64 = AtomicU64::new(0);
    let ns = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    format!(
        "{}-{ns}-{}",
        std::process::id(),
        COUNT.fetch_add(1, Ordering::Relaxed)
    )
}

#[cfg(test)]
mod tests;
