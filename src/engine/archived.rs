//! The campaign's side of the observables archive ([`crate::store::archive`]):
//! a finished job's entry, made from its directory, and the warning for an
//! entry that cannot be used.

use crate::campaign::file::CampaignJob;
use crate::error::{Error, Result};
use crate::store::archive::{Archive, Entry};
use std::path::{Path, PathBuf};

/// The resolved job as the archive keeps it: the text of its `job.toml`.
pub fn job_text(j: &CampaignJob) -> Result<String> {
    toml::to_string(&j.spec).map_err(|e| {
        Error::input(
            Path::new("job.toml"),
            None,
            format!("job {} does not serialise: {e}", j.id),
        )
    })
}

/// The entry of job `j` read from its finished directory `dir` (whose
/// `DONE` the caller has checked against the products).
pub fn entry_of(j: &CampaignJob, dir: &Path) -> Result<Entry> {
    Ok(Entry::from_job_dir(dir, &j.id, &job_text(j)?)?)
}

/// Write the entry of the finished job `j` from its directory `dir`; the
/// entry's file.
pub fn archive_job(archive: &Archive, j: &CampaignJob, dir: &Path) -> Result<PathBuf> {
    Ok(archive.write(&entry_of(j, dir)?)?)
}

/// The warning for a damaged entry: it names the file, what is wrong, and
/// what happens instead (`then`).
pub fn damaged_warning(path: &Path, why: &str, then: &str) -> String {
    format!(
        "warning: archive entry {} is damaged ({why}) and not used; {then}",
        path.display()
    )
}
