//! `granjet clean CAMPAIGN [--dry-run]`: remove the heavy files of the jobs
//! the archive holds (their frames, segments and checkpoints), never the
//! state of an unfinished job. The telemetry (72 KB beside 2.5 MB of frames for
//! the reference job) stays, for a look at the run in an MCAP reader.

use clap::Args;
use granjet::campaign::Campaign;
use granjet::engine::campaign::jobs_dir;
use granjet::engine::lock::{holder, Lock};
use granjet::error::{Error, Result};
use granjet::store::archive::{Archive, Lookup};
use std::path::{Path, PathBuf};

/// Arguments of `granjet clean`.
#[derive(Debug, Args)]
pub struct CleanArgs {
    /// The campaign file (TOML).
    campaign: PathBuf,
    /// Results directory.
    #[arg(long, default_value = "results")]
    results: PathBuf,
    /// List what would be removed, and how many bytes, and remove nothing.
    #[arg(long)]
    dry_run: bool,
}

/// What a job directory holds that its archive entry makes unneeded:
/// everything `granjet reduce` needs of it is in the entry.
const HEAVY: [&str; 3] = ["frames.h5", "segments", "checkpoints"];

/// Bytes under `p` (a file or a directory).
fn bytes(p: &Path) -> u64 {
    match std::fs::symlink_metadata(p) {
        Ok(m) if m.is_dir() => std::fs::read_dir(p)
            .map(|d| d.flatten().map(|e| bytes(&e.path())).sum())
            .unwrap_or(0),
        Ok(m) => m.len(),
        Err(_) => 0,
    }
}

/// Run it.
pub fn run(a: CleanArgs) -> Result<()> {
    let c = Campaign::load(&a.campaign)?;
    let root = jobs_dir(&a.results, &c);
    let archive = Archive::of_results(&a.results);
    let (mut total, mut files, mut kept, mut busy) = (0u64, 0usize, 0usize, 0usize);
    for j in &c.jobs {
        let dir = root.join(&j.id);
        if !dir.is_dir() {
            continue;
        }
        match archive.lookup(&j.id) {
            Lookup::Valid(_) => {}
            Lookup::Damaged { path, why } => {
                eprintln!(
                    "warning: archive entry {} is damaged ({why}); job {} is kept",
                    path.display(),
                    j.id
                );
                kept += 1;
                continue;
            }
            Lookup::Absent => {
                kept += 1;
                continue;
            }
        }
        // A running job keeps everything; the lock is held while removing,
        // so no run starts in the directory meanwhile.
        let lock = if a.dry_run {
            None
        } else {
            match Lock::acquire(&dir)? {
                Some(l) => Some(l),
                None => {
                    busy += 1;
                    continue;
                }
            }
        };
        if a.dry_run && holder(&dir.join("lock")).is_some_and(|h| h.alive()) {
            busy += 1;
            continue;
        }
        for name in HEAVY {
            let p = dir.join(name);
            if std::fs::symlink_metadata(&p).is_err() {
                continue;
            }
            let n = bytes(&p);
            println!(
                "{} {} ({n} bytes)",
                if a.dry_run { "would remove" } else { "removed" },
                p.display()
            );
            if !a.dry_run {
                if p.is_dir() {
                    std::fs::remove_dir_all(&p)
                } else {
                    std::fs::remove_file(&p)
                }
                .map_err(Error::io(&p))?;
            }
            total += n;
            files += 1;
        }
        drop(lock);
    }
    println!(
        "{} {files} files and directories, {total} bytes, of archived jobs; kept {kept} jobs without a valid archive entry{}",
        if a.dry_run { "would remove" } else { "removed" },
        if busy > 0 {
            format!(" and {busy} running")
        } else {
            String::new()
        }
    );
    Ok(())
}
