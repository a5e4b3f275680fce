//! Who holds a lock, and whether that process still lives.
//!
//! A holder is named by host, pid and, inside a Slurm job, the Slurm job id,
//! and on Linux also by the boot id (`/proc/sys/kernel/random/boot_id`) and
//! the process's start time (field 22 of `/proc/<pid>/stat`, in clock ticks
//! since boot). A pid alone does not name a process: a killed process whose
//! parent died can stay a zombie for good where PID 1 reaps nothing (a
//! container started without an init), and a pid is reused by unrelated
//! processes, after a reboot or once the pids wrap. The boot id and start
//! time together name one process of one boot.

use std::path::Path;
use std::sync::OnceLock;

/// This machine's host name.
pub fn host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_string())
        .unwrap_or_else(|_| "unknown".into())
}

/// This boot's id (`/proc/sys/kernel/random/boot_id`), when the kernel tells it.
pub fn boot_id() -> Option<String> {
    std::fs::read_to_string("/proc/sys/kernel/random/boot_id")
        .ok()
        .map(|s| s.trim().to_string())
        .filter(|s| !s.is_empty())
}

/// What `/proc/<pid>/stat` says of a process: its state letter (field 3) and
/// its start time (field 22, clock ticks after boot).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ProcStat {
    /// `R`, `S`, `D`, `Z` (zombie), `X` (dead), …
    pub state: char,
    /// Start time in clock ticks after boot.
    pub start_time: u64,
}

impl ProcStat {
    /// Read `/proc/<pid>/stat`; `None` when there is no such process.
    pub fn of(pid: u32) -> Option<ProcStat> {
        let text = std::fs::read_to_string(format!("/proc/{pid}/stat")).ok()?;
        ProcStat::parse(&text)
    }

    /// Parse the text of a `/proc/<pid>/stat`. The command name (field 2)
    /// stands in parentheses and may itself hold spaces and parentheses, so
    /// the fields are counted from after its last `)`.
    pub fn parse(text: &str) -> Option<ProcStat> {
        let rest = &text[text.rfind(')')? + 1..];
        let mut fields = rest.split_ascii_whitespace();
        // Fields 3 (state) to 22 (starttime): the 1st and the 20th after the name.
        let state = fields.next()?.chars().next()?;
        let start_time = fields.nth(18)?.parse().ok()?;
        Some(ProcStat { state, start_time })
    }

    /// A zombie (exited, not reaped) or dead process holds nothing.
    pub fn exited(&self) -> bool {
        matches!(self.state, 'Z' | 'X' | 'x')
    }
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
    /// The boot id of the holder's host at the time (absent in the locks of
    /// an older granjet, which recorded host and pid only, and where `/proc`
    /// does not tell it).
    pub boot_id: Option<String>,
    /// The holder's start time, clock ticks after that boot (absent as the
    /// boot id is).
    pub start_time: Option<u64>,
}

impl Holder {
    /// The holder of a lock taken by this process now.
    pub fn me() -> Holder {
        static ME: OnceLock<Holder> = OnceLock::new();
        ME.get_or_init(|| {
            let pid = std::process::id();
            Holder {
                host: host(),
                pid,
                slurm_job: std::env::var("SLURM_JOB_ID").ok().filter(|s| !s.is_empty()),
                boot_id: boot_id(),
                start_time: ProcStat::of(pid).map(|s| s.start_time),
            }
        })
        .clone()
    }

    /// True unless the holder is known to be gone.
    ///
    /// On this host: alive only when the boot id is this boot's, the pid
    /// exists, is not a zombie, and started at the recorded time (a lock
    /// without boot id and start time, of an older granjet, is checked by
    /// its pid and state alone). On another host: gone when it ran in a
    /// Slurm job that Slurm no longer runs, or in this very Slurm job (this
    /// task, requeued: its earlier run is over); a holder on another host
    /// outside Slurm cannot be checked and counts as alive.
    pub fn alive(&self) -> bool {
        if self.host == host() {
            return self.alive_here();
        }
        if let Some(job) = &self.slurm_job {
            if Holder::me().slurm_job.as_ref() == Some(job) {
                return false;
            }
            if let Some(running) = crate::engine::slurm::job_running(job) {
                return running;
            }
        }
        true
    }

    fn alive_here(&self) -> bool {
        if let (Some(recorded), Some(now)) = (&self.boot_id, boot_id()) {
            if *recorded != now {
                // Every process of an earlier boot is gone.
                return false;
            }
        }
        match ProcStat::of(self.pid) {
            None => false,
            Some(s) if s.exited() => false,
            // Another process under a reused pid.
            Some(s) => self.start_time.is_none_or(|t| t == s.start_time),
        }
    }

    /// `host:pid`, with the Slurm job when there is one.
    pub fn describe(&self) -> String {
        match &self.slurm_job {
            Some(j) => format!("{}:{}, Slurm job {j}", self.host, self.pid),
            None => format!("{}:{}", self.host, self.pid),
        }
    }

    /// The lines of a lock file naming this holder; `nonce` tells apart the
    /// locks one process takes one after the other.
    pub fn to_text(&self, nonce: &str) -> String {
        let mut text = format!("host={}\npid={}\n", self.host, self.pid);
        if let Some(b) = &self.boot_id {
            text.push_str(&format!("boot_id={b}\n"));
        }
        if let Some(t) = self.start_time {
            text.push_str(&format!("start_time={t}\n"));
        }
        if let Some(j) = &self.slurm_job {
            text.push_str(&format!("slurm_job={j}\n"));
        }
        text.push_str(&format!("nonce={nonce}\n"));
        text
    }

    /// Parse the lines of a lock file (unknown lines are passed over, so that
    /// an older granjet reads a newer lock by its host and pid).
    pub fn parse(text: &str) -> Option<Holder> {
        let (mut host, mut pid) = (None, None);
        let mut h = Holder {
            host: String::new(),
            pid: 0,
            slurm_job: None,
            boot_id: None,
            start_time: None,
        };
        for l in text.lines() {
            if let Some(v) = l.strip_prefix("host=") {
                host = Some(v.to_string());
            } else if let Some(v) = l.strip_prefix("pid=") {
                pid = v.parse().ok();
            } else if let Some(v) = l.strip_prefix("slurm_job=") {
                h.slurm_job = Some(v.to_string());
            } else if let Some(v) = l.strip_prefix("boot_id=") {
                h.boot_id = Some(v.to_string());
            } else if let Some(v) = l.strip_prefix("start_time=") {
                h.start_time = v.parse().ok();
            }
        }
        h.host = host?;
        h.pid = pid?;
        Some(h)
    }
}

/// Read a lock file's holder.
pub fn holder(path: &Path) -> Option<Holder> {
    Holder::parse(&std::fs::read_to_string(path).ok()?)
}
