//! A job's directory through its life: the segments, the checkpoints, the
//! resume, the join into the products and the completion marker.
//!
//! Layout of a job directory:
//! `job.toml` (the resolved job), `lock` (while running: host and pid),
//! `checkpoints/ckpt-<step>.bin`, `segments/frames-<s>.chunks` (the frames'
//! encoded chunks, [`crate::store::frames::segment`]) and `segments/telemetry-<s>.mcap`
//! (the segment starting at step `s` holds what was produced after the
//! checkpoint at step `s`), `log.txt` (wall-clock facts, not a product), and at
//! the end `frames.h5`, `telemetry.mcap` and the completion marker `DONE`
//! ([`crate::store::done`]), written last, with the size and SHA-256 of both
//! products. A failed job has `FAILED` with the reason instead.
//!
//! Segments are closed and fsynced before the checkpoint that follows them is
//! renamed into place; on resume the segments from the checkpoint's segment
//! step on are discarded, so products never hold a frame twice or miss one.

use crate::engine::frame::{exit_table, file_meta, layouts};
use crate::engine::state::JobState;
use crate::error::{Error, Result};
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use crate::store::atomic::{fsync_file, sync_dir, write_atomic};
use crate::store::checkpoint::{CheckpointDir, CheckpointError, Header, FORMAT_VERSION};
use crate::store::done::{finished, write_done, Finished, RunFacts, PRODUCTS};
use crate::store::fault::Resume;
use crate::store::frames::h5md::H5mdWriter;
use crate::store::frames::segment;
use crate::store::frames::sink::FrameSink;
use crate::store::frames::{FileMeta, GroupLayout, H5mdError};
use crate::store::telemetry::{self, TelemetryWriter};
use std::io::Write;
use std::path::{Path, PathBuf};

/// A job's directory while the job runs in it: its checkpoints, and the frame
/// store's layout and metadata its segments are written with.
pub struct JobDir<'a> {
    dir: &'a Path,
    id: &'a str,
    ck: CheckpointDir,
    /// A segment holds the frames' chunks as `frames.h5` stores them (the precision and
    /// the deflate level of this metadata); closing it finishes and fsyncs it.
    meta: FileMeta,
    layouts: Vec<GroupLayout>,
}

impl<'a> JobDir<'a> {
    /// Open the directory `dir` of job `id` (`spec`, built as `scene`, with its frames at
    /// `fsteps`) for a run: `None` when the job is finished and its products are intact;
    /// else the state to go on from, the newest checkpoint whose segments are all there
    /// (or the start), with what was produced after it discarded.
    ///
    /// A finished job whose products no longer match the sizes and SHA-256 its `DONE`
    /// recorded is run again from the beginning (its segments were removed when they were
    /// joined, so no checkpoint can rebuild the frames before it).
    pub(crate) fn open(
        dir: &'a Path,
        id: &'a str,
        spec: &JobSpec,
        scene: &Scene,
        fsteps: &[u64],
    ) -> Result<Option<(Self, JobState)>> {
        match finished(dir, id, true) {
            Finished::No => {}
            Finished::Intact => return Ok(None),
            Finished::Damaged(why) => {
                warn(
                    dir,
                    &format!(
                        "finished job {} is damaged: {why}; it runs again from the beginning (a \
                         finished job keeps no segments, so its final checkpoint cannot rebuild \
                         the frames before it) and gives the same products",
                        id
                    ),
                );
                unfinish(dir)?;
            }
            Finished::OtherJob(other) => {
                return Err(Error::input(
                    dir.join("DONE"),
                    None,
                    format!(
                        "{} holds a finished run of another job ({}); choose another output directory or remove this one",
                        dir.display(),
                        other.unwrap_or_else(|| "unknown".into())
                    ),
                ));
            }
        }
        let seg_dir = dir.join("segments");
        std::fs::create_dir_all(&seg_dir)
            .map_err(Error::io_during("create the directory", &seg_dir))?;
        let ck = CheckpointDir::new(dir.join("checkpoints"));
        ck.clean_temp()
            .map_err(Error::checkpoint_during("remove a leftover temp file in"))?;
        let mut st = match ck.load_latest::<JobState>(crate::PHYSICS_VERSION, id) {
            Ok(Some(l)) => {
                for w in &l.warnings {
                    warn(dir, w);
                }
                log(
                    dir,
                    &format!("resumed from {} (step {})", l.path.display(), l.header.step),
                );
                l.state
            }
            Ok(None) => JobState::fresh(spec, scene),
            Err(e @ (CheckpointError::Incompatible { .. } | CheckpointError::Corrupt { .. })) => {
                eprintln!("warning: {e}; the job restarts from the beginning");
                log(dir, &format!("warning: {e}; restarting"));
                for p in ck
                    .list()
                    .map_err(Error::checkpoint_during("list the checkpoints in"))?
                {
                    std::fs::remove_file(&p).map_err(Error::io_during("remove", &p))?;
                }
                JobState::fresh(spec, scene)
            }
            Err(e) => return Err(Error::checkpoint_during("read a checkpoint")(e)),
        };
        let job = JobDir {
            dir,
            id,
            ck,
            meta: file_meta(spec, scene),
            layouts: layouts(scene),
        };
        // The segments before the checkpoint must hold every frame up to it and
        // read back; if one does not, go back to a checkpoint before it.
        while st.checkpointed_at > 0 {
            let Err((bad, why)) = check_segments(dir, &st, fsteps, &job.meta, &job.layouts) else {
                break;
            };
            let older = job
                .ck
                .load_latest_at_most::<JobState>(crate::PHYSICS_VERSION, id, bad)
                .ok()
                .flatten()
                .map(|l| l.state)
                .filter(|o| o.checkpointed_at <= bad);
            let back = match &older {
                Some(o) => format!("resumes from its checkpoint at step {}", o.checkpointed_at),
                None => "starts again from the beginning".to_string(),
            };
            warn(
                dir,
                &format!(
                    "{why}; the checkpoint at step {} needs it, so the job {back}",
                    st.checkpointed_at
                ),
            );
            st = older.unwrap_or_else(|| JobState::fresh(spec, scene));
        }
        // Discard what was produced after the checkpoint.
        for kind in ["frames", "telemetry"] {
            for (k, p) in segments(dir, kind) {
                if k >= st.checkpointed_at {
                    std::fs::remove_file(&p)
                        .map_err(Error::io_during("remove the stale segment", &p))?;
                }
            }
        }
        Ok(Some((job, st)))
    }

    /// Open the segment that starts at step `k`: its frames and its telemetry.
    pub(crate) fn open_segment(&self, k: u64) -> Result<(FrameSink, TelemetryWriter)> {
        let f = segment::sink(
            segment_path(self.dir, "frames", k),
            self.meta.clone(),
            self.layouts.clone(),
        )
        .map_err(Error::frames_during("create the frames segment"))?;
        let t = TelemetryWriter::create_segment(&segment_path(self.dir, "telemetry", k))
            .map_err(Error::telemetry_during("create the telemetry segment"))?;
        Ok((f, t))
    }

    /// Finish, close and fsync the segment that starts at step `k`.
    pub(crate) fn close_segment(&self, f: FrameSink, t: TelemetryWriter, k: u64) -> Result<()> {
        let frames = f
            .finish()
            .map_err(Error::frames_during("write the frames segment"));
        // Finish the telemetry even when the frames failed: its file is closed either way.
        let tel = t
            .finish()
            .map_err(Error::telemetry_during("write the telemetry segment"));
        frames?;
        tel?;
        fsync_file(&segment_path(self.dir, "frames", k))?;
        Ok(sync_dir(&self.dir.join("segments"))?)
    }

    /// Write the checkpoint of `st` at its step, which the segment being written from
    /// now on starts at. A checkpoint directory removed while the job ran is made again,
    /// with a warning.
    pub(crate) fn checkpoint(&self, st: &mut JobState) -> Result<PathBuf> {
        let removed = || {
            warn(
                self.dir,
                &format!(
                    "the checkpoint directory {} was removed while the job ran; it is made \
                     again and the job carries on (the checkpoints in it are lost; the next \
                     one is written now)",
                    self.ck.dir().display()
                ),
            )
        };
        if st.checkpointed_at > 0 && !self.ck.dir().is_dir() {
            removed();
        }
        st.checkpointed_at = st.system.step;
        let write = |st: &JobState| -> Result<PathBuf> {
            let h = Header {
                format_version: FORMAT_VERSION,
                physics_version: crate::PHYSICS_VERSION,
                job_id: self.id.to_string(),
                step: st.system.step,
            };
            self.ck
                .write(&h, st)
                .map_err(Error::checkpoint_during("write the checkpoint"))
        };
        match write(st) {
            // Removed while this checkpoint was being written (the job's
            // directory still there): once more.
            Err(_) if self.dir.is_dir() && !self.ck.dir().is_dir() => {
                removed();
                write(st)
            }
            written => written,
        }
    }

    /// A job that failed its health check with `e`: what it wrote up to here is joined
    /// into the products for a look at what went wrong, without `DONE` (its segments and
    /// checkpoints stay), and `FAILED` says why.
    pub(crate) fn fail(
        &self,
        (sink, tel): (FrameSink, TelemetryWriter),
        st: &JobState,
        scene: &Scene,
        spec: &JobSpec,
        e: &Error,
    ) {
        let joined = self
            .close_segment(sink, tel, st.checkpointed_at)
            .and_then(|()| join_products(self, st, scene, spec, false));
        if let Err(j) = joined {
            warn(
                self.dir,
                &format!("the frames before the failure were not joined: {j}"),
            );
        }
        let _ = write_atomic(&self.dir.join("FAILED"), format!("{e}\n").as_bytes());
    }

    /// Join the segments into `frames.h5` and `telemetry.mcap` (see [`join_products`]),
    /// then write `DONE` with the size and SHA-256 of each, and remove the segments.
    pub(crate) fn finish(&self, st: &JobState, scene: &Scene, spec: &JobSpec) -> Result<()> {
        join_products(self, st, scene, spec, true)?;
        crate::store::kill_point::reached("done");
        let facts = RunFacts {
            steps: st.system.step,
            frames: st.next_frame,
            exits: st.system.exits.len(),
            grains_left: st.system.grains.len(),
            max_overlap: st.system.monitor.max_overlap.ratio,
        };
        write_done(self.dir, self.id, &facts)?;
        for (_, p) in segments(self.dir, "frames")
            .into_iter()
            .chain(segments(self.dir, "telemetry"))
        {
            let _ = std::fs::remove_file(p);
        }
        Ok(())
    }
}

/// Append a line to the job's wall-clock log.
pub fn log(dir: &Path, line: &str) {
    if let Ok(mut f) = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(dir.join("log.txt"))
    {
        let _ = writeln!(f, "{line}");
    }
}

/// The segment of `kind` that starts at step `start`.
fn segment_path(dir: &Path, kind: &str, start: u64) -> PathBuf {
    let ext = if kind == "frames" {
        segment::EXTENSION
    } else {
        "mcap"
    };
    dir.join("segments")
        .join(format!("{kind}-{start:012}.{ext}"))
}

/// Segment files present of `kind`, by start step.
fn segments(dir: &Path, kind: &str) -> Vec<(u64, PathBuf)> {
    let mut v: Vec<(u64, PathBuf)> = std::fs::read_dir(dir.join("segments"))
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            let k = name
                .strip_prefix(&format!("{kind}-"))?
                .split('.')
                .next()?
                .parse()
                .ok()?;
            Some((k, e.path()))
        })
        .collect();
    v.sort();
    v
}

/// Clean up after a storage failure; where the job resumes.
pub(crate) fn after_storage_failure(dir: &Path, scene: &Scene) -> Resume {
    let ck = CheckpointDir::new(dir.join("checkpoints"));
    let newest = ck
        .list()
        .ok()
        .and_then(|v| v.last().cloned())
        .and_then(|p| {
            p.file_stem()?
                .to_str()?
                .strip_prefix("ckpt-")?
                .parse::<u64>()
                .ok()
        });
    let from = newest.unwrap_or(0);
    for kind in ["frames", "telemetry"] {
        for (k, p) in segments(dir, kind) {
            if k >= from {
                let _ = std::fs::remove_file(p);
            }
        }
    }
    for tmp in [".frames.h5.tmp", ".telemetry.mcap.tmp", ".DONE.tmp"] {
        let _ = std::fs::remove_file(dir.join(tmp));
    }
    let _ = ck.clean_temp();
    match newest {
        None => Resume::Start,
        Some(s) if s >= scene.steps => Resume::Products,
        Some(s) => Resume::Checkpoint {
            step: s,
            t: scene.system.t0 + s as f64 * scene.system.dt,
        },
    }
}

/// Say a warning on stderr and in the job's log.
pub(crate) fn warn(dir: &Path, w: &str) {
    log(dir, &format!("warning: {w}"));
    eprintln!("warning: {w}");
}

/// A finished job whose products are damaged goes back to its start: its
/// checkpoints go first, then the products, `DONE` last, so that a crash in
/// between leaves a `DONE` that is found damaged again.
fn unfinish(dir: &Path) -> Result<()> {
    let ck = CheckpointDir::new(dir.join("checkpoints"));
    for p in ck
        .list()
        .map_err(Error::checkpoint_during("list the checkpoints in"))?
    {
        std::fs::remove_file(&p).map_err(Error::io_during("remove", &p))?;
    }
    if ck.dir().is_dir() {
        sync_dir(ck.dir())?;
    }
    for name in PRODUCTS {
        let p = dir.join(name);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(Error::io_during("remove", &p)(e));
            }
            _ => {}
        }
    }
    let done = dir.join("DONE");
    std::fs::remove_file(&done).map_err(Error::io_during("remove", &done))?;
    Ok(sync_dir(dir)?)
}

/// Check the segments a resume from `st` builds on (those starting before
/// its checkpoint): both kinds present for every start, the first at step 0,
/// every file readable and whole, and the frames exactly those due before the
/// checkpoint. On failure, the start of the first bad segment and what is wrong.
fn check_segments(
    dir: &Path,
    st: &JobState,
    fsteps: &[u64],
    meta: &FileMeta,
    layouts: &[GroupLayout],
) -> std::result::Result<(), (u64, String)> {
    let before = |kind| -> Vec<(u64, PathBuf)> {
        segments(dir, kind)
            .into_iter()
            .filter(|(k, _)| *k < st.checkpointed_at)
            .collect()
    };
    let (frames, tel) = (before("frames"), before("telemetry"));
    let fk: Vec<u64> = frames.iter().map(|s| s.0).collect();
    let tk: Vec<u64> = tel.iter().map(|s| s.0).collect();
    if fk.first() != Some(&0) || tk.first() != Some(&0) {
        return Err((
            0,
            format!(
                "the first segment (step 0) of {} is missing",
                dir.join("segments").display()
            ),
        ));
    }
    let (fs, ts): (
        std::collections::BTreeSet<u64>,
        std::collections::BTreeSet<u64>,
    ) = (fk.iter().copied().collect(), tk.iter().copied().collect());
    if let Some(&k) = fs.symmetric_difference(&ts).next() {
        return Err((
            k,
            format!(
                "of the two segments of step {k} in {}, one is missing",
                dir.join("segments").display()
            ),
        ));
    }
    let want = &fsteps[..(st.next_frame as usize).min(fsteps.len())];
    let mut i = 0;
    for ((k, f), (_, t)) in frames.iter().zip(&tel) {
        if f.extension().and_then(|e| e.to_str()) != Some(segment::EXTENSION) {
            return Err((
                *k,
                format!(
                    "segment {} is of an older granjet (frame segments were HDF5 files \
                     before .{} files), which this one does not join",
                    f.display(),
                    segment::EXTENSION
                ),
            ));
        }
        let got = segment::read_steps(f, meta, layouts)
            .map_err(|e| (*k, format!("segment {} is damaged ({e})", f.display())))?;
        for step in got {
            if want.get(i).map(|&s| s as i64) != Some(step) {
                return Err((
                    *k,
                    format!(
                        "segment {} holds a frame of step {} where step {} was due",
                        f.display(),
                        step,
                        want.get(i).map_or("none".into(), |s| s.to_string())
                    ),
                ));
            }
            i += 1;
        }
        telemetry::read_all(t)
            .map_err(|e| (*k, format!("segment {} is damaged ({e})", t.display())))?;
    }
    if i != want.len() {
        let k = fk.last().copied().unwrap_or(0);
        return Err((
            k,
            format!(
                "the segments in {} hold {i} of the {} frames due before step {}",
                dir.join("segments").display(),
                want.len(),
                st.checkpointed_at
            ),
        ));
    }
    Ok(())
}

/// Join the segments into `frames.h5` (with the exit table, and the measurement's tables
/// when `measured`: not for a job that failed before its end) and `telemetry.mcap`, each
/// written to a temp file, fsynced and renamed.
fn join_products(
    job: &JobDir<'_>,
    st: &JobState,
    scene: &Scene,
    spec: &JobSpec,
    measured: bool,
) -> Result<()> {
    let (dir, layouts) = (job.dir, job.layouts.as_slice());
    let tmp = dir.join(".frames.h5.tmp");
    let write = Error::frames_during("write the joined frames");
    let joined = (|| -> std::result::Result<(), H5mdError> {
        // A temp file until it is finished, fsynced and renamed: no flush per frame.
        let meta = FileMeta {
            flush_each_frame: false,
            ..file_meta(spec, scene)
        };
        let mut w = H5mdWriter::create(&tmp, &meta, layouts.to_vec())?;
        for (_, p) in segments(dir, "frames") {
            w.append_segment(&p)?;
        }
        w.write_table(&exit_table(&st.system, &scene.labels))?;
        if let Some(m) = st.measure.as_ref().filter(|_| measured) {
            let mut sys = st.system.clone();
            let contacts = sys.contact_forces();
            let labels: Vec<u32> = sys
                .grains
                .id
                .iter()
                .map(|&id| scene.labels[id as usize] as u32)
                .collect();
            for t in m.tables(&contacts, &labels) {
                w.write_table(&t)?;
            }
        }
        w.finish()
    })();
    joined.map_err(write)?;
    fsync_file(&tmp)?;
    let frames = dir.join("frames.h5");
    std::fs::rename(&tmp, &frames).map_err(Error::io_during("rename a file to", &frames))?;
    crate::store::kill_point::reached("join");
    let tel: Vec<PathBuf> = segments(dir, "telemetry")
        .into_iter()
        .map(|s| s.1)
        .collect();
    let tel_tmp = dir.join(".telemetry.mcap.tmp");
    let provenance = telemetry::Provenance {
        job_id: job.id.to_string(),
        engine_version: crate::build_info::ENGINE_VERSION.to_string(),
        physics_version: crate::PHYSICS_VERSION.to_string(),
        cargo_lock_sha256: crate::build_info::CARGO_LOCK_HASH.to_string(),
        // The resolved job, as serde writes it: the same job, the same bytes.
        job: serde_json::to_string(spec).expect("a job serialises"),
    };
    telemetry::join(&tel, &tel_tmp, Some(&provenance))
        .map_err(Error::telemetry_during("write the joined telemetry"))?;
    let telemetry = dir.join("telemetry.mcap");
    std::fs::rename(&tel_tmp, &telemetry)
        .map_err(Error::io_during("rename a file to", &telemetry))?;
    Ok(sync_dir(dir)?)
}
