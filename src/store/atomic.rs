//! Crash-consistent file writes: a file appears whole or not at all.

use crate::store::fault::IoFailure;
use std::io::Write;
use std::path::Path;

/// Write `bytes` to `path` atomically: temp file, fsync, rename, fsync of the
/// directory. On failure the temp file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), IoFailure> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(IoFailure::of("create", &tmp))?;
        f.write_all(bytes).map_err(IoFailure::of("write", &tmp))?;
        f.sync_all().map_err(IoFailure::of("sync", &tmp))?;
        std::fs::rename(&tmp, path).map_err(IoFailure::of("rename a file to", path))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    sync_dir(dir)
}

/// Fsync the directory `dir`, so that the names created or removed in it last.
pub fn sync_dir(dir: &Path) -> Result<(), IoFailure> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(IoFailure::of("sync the directory", dir))
}

/// Fsync the file at `path`.
pub fn fsync_file(path: &Path) -> Result<(), IoFailure> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(IoFailure::of("sync", path))
}

/// A fresh, empty directory beside `dir` to write its next contents into
/// before [`replace_dir`] puts them in place: `.<name>.<pid>.tmp`. What
/// processes that no longer exist left of such directories is removed.
pub fn staging_dir(dir: &Path) -> Result<std::path::PathBuf, IoFailure> {
    let parent = dir.parent().unwrap_or(Path::new("."));
    let name = dir.file_name().unwrap_or_default().to_string_lossy();
    let prefix = format!(".{name}.");
    if let Ok(entries) = std::fs::read_dir(parent) {
        for e in entries.flatten() {
            let n = e.file_name().to_string_lossy().into_owned();
            let pid = n
                .strip_prefix(&prefix)
                .and_then(|r| r.strip_suffix(".tmp").or_else(|| r.strip_suffix(".old")))
                .and_then(|p| p.parse::<u32>().ok());
            let gone = pid.is_some_and(|p| {
                p == std::process::id() || !Path::new(&format!("/proc/{p}")).exists()
            });
            if gone {
                let _ = std::fs::remove_dir_all(e.path());
            }
        }
    }
    let staging = parent.join(format!("{prefix}{}.tmp", std::process::id()));
    std::fs::create_dir_all(&staging).map_err(IoFailure::of("create the directory", &staging))?;
    Ok(staging)
}

/// Put the directory `new` (a sibling of `dir`, its files written and
/// synced) in place of `dir` at once: a reader, or a crash, finds the old
/// contents or the new ones, never a mix. Where the filesystem swaps two
/// names in one step (`renameat2` with `RENAME_EXCHANGE`), the two are
/// swapped and the old contents removed after; the first time (no `dir`
/// yet) `new` is renamed into place. Elsewhere the old directory is renamed
/// aside first, so that a crash between the two renames leaves no `dir`
/// (and the old contents beside it), still never a mix.
pub fn replace_dir(new: &Path, dir: &Path) -> Result<(), IoFailure> {
    use std::os::unix::ffi::OsStrExt;
    let parent = dir.parent().unwrap_or(Path::new("."));
    sync_dir(new)?;
    let rename = IoFailure::of("rename a directory to", dir);
    match std::fs::rename(new, dir) {
        Ok(()) => return sync_dir(parent),
        // `dir` exists and is not empty.
        Err(e) if matches!(e.raw_os_error(), Some(libc::ENOTEMPTY) | Some(libc::EEXIST)) => {}
        Err(e) => return Err(rename(e)),
    }
    let c = |p: &Path| std::ffi::CString::new(p.as_os_str().as_bytes()).expect("no NUL in a path");
    let (a, b) = (c(new), c(dir));
    // SAFETY: two valid NUL-terminated paths; AT_FDCWD resolves relative ones
    // as rename(2) does.
    let swapped = unsafe {
        libc::renameat2(
            libc::AT_FDCWD,
            a.as_ptr(),
            libc::AT_FDCWD,
            b.as_ptr(),
            libc::RENAME_EXCHANGE,
        )
    } == 0;
    if swapped {
        sync_dir(parent)?;
        // `new` holds the old contents now.
        let _ = std::fs::remove_dir_all(new);
        return Ok(());
    }
    let e = std::io::Error::last_os_error();
    if !matches!(
        e.raw_os_error(),
        Some(libc::EINVAL) | Some(libc::ENOSYS) | Some(libc::EOPNOTSUPP)
    ) {
        return Err(rename(e));
    }
    let old = new.with_extension("old");
    let _ = std::fs::remove_dir_all(&old);
    std::fs::rename(dir, &old).map_err(IoFailure::of("rename a directory to", &old))?;
    std::fs::rename(new, dir).map_err(rename)?;
    sync_dir(parent)?;
    let _ = std::fs::remove_dir_all(&old);
    Ok(())
}
