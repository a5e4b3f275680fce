//! Job locks: a create-exclusive file holding host, pid and, inside a Slurm
//! job, the Slurm job id, so two processes (local runs or array tasks, on
//! one machine or on a shared filesystem) never run the same job. A lock is
//! stale, and taken over, when its process is gone: on this host, no such
//! pid; on another host, Slurm no longer runs its job (or it is this very
//! task's earlier, requeued run). A lock from another host without a Slurm
//! job id cannot be checked and is respected.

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
    /// `SLURM_JOB_ID` of the holder, when it ran inside a Slurm job.
    pub slurm_job: Option<String>,
}

impl Holder {
    /// The holder of a lock taken by this process now.
    pub fn me() -> Holder {
        Holder {
            host: host(),
            pid: std::process::id(),
            slurm_job: std::env::var("SLURM_JOB_ID").ok().filter(|s| !s.is_empty()),
        }
    }

    /// True unless the holder is known to be gone.
    pub fn alive(&self) -> bool {
        if self.host == host() {
            return Path::new(&format!("/proc/{}", self.pid)).exists();
        }
        if let Some(job) = &self.slurm_job {
            if Holder::me().slurm_job.as_ref() == Some(job) {
                // This task, requeued: its earlier run is over.
                return false;
            }
            if let Some(running) = crate::engine::slurm::job_running(job) {
                return running;
            }
        }
        true
    }

    /// `host:pid`, with the Slurm job when there is one.
    pub fn describe(&self) -> String {
        match &self.slurm_job {
            Some(j) => format!("{}:{}, Slurm job {j}", self.host, self.pid),
            None => format!("{}:{}", self.host, self.pid),
        }
    }
}

/// Read a lock file's holder.
pub fn holder(path: &Path) -> Option<Holder> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut host = None;
    let mut pid = None;
    let mut slurm_job = None;
    for l in text.lines() {
        if let Some(h) = l.strip_prefix("host=") {
            host = Some(h.to_string());
        } else if let Some(p) = l.strip_prefix("pid=") {
            pid = p.parse().ok();
        } else if let Some(j) = l.strip_prefix("slurm_job=") {
            slurm_job = Some(j.to_string());
        }
    }
    Some(Holder {
        host: host?,
        pid: pid?,
        slurm_job,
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
                    let me = Holder::me();
                    let mut text = format!("host={}\npid={}\n", me.host, me.pid);
                    if let Some(j) = &me.slurm_job {
                        text.push_str(&format!("slurm_job={j}\n"));
                    }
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

    #[test]
    fn slurm_job_id_is_recorded_and_read_back() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("lock");
        std::fs::write(&p, "host=node7\npid=12\nslurm_job=4711\n").unwrap();
        let h = holder(&p).unwrap();
        assert_eq!(h.slurm_job.as_deref(), Some("4711"));
        assert_eq!(h.describe(), "node7:12, Slurm job 4711");
        // Another host and no Slurm job id: nothing can tell it is gone.
        std::fs::write(&p, "host=node7\npid=12\n").unwrap();
        assert!(holder(&p).unwrap().alive());
    }
}
