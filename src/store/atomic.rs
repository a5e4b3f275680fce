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
