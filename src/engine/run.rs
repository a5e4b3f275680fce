//! Running a job in its directory with checkpoints, crash-consistent
//! segment files and resume.
//!
//! Layout of a job directory:
//! `job.toml` (the resolved job), `lock` (while running: host and pid),
//! `checkpoints/ckpt-<step>.bin`, `segments/frames-<s>.chunks` (the frames'
//! encoded chunks, [`crate::store::segment`]) and `segments/telemetry-<s>.mcap`
//! (the segment starting at step `s` holds what was produced after the
//! checkpoint at step `s`), `log.txt` (wall-clock facts, not a product), and at
//! the end `frames.h5`, `telemetry.mcap` and the completion marker `DONE`,
//! written last, with the size and SHA-256 of both products. A failed job has
//! `FAILED` with the reason instead.
//!
//! Segments are closed and fsynced before the checkpoint that follows them is
//! renamed into place; on resume the segments from the checkpoint's segment
//! step on are discarded, so products never hold a frame twice or miss one.

use crate::dem::system::{Energy, System};
use crate::engine::job::{exit_table, file_meta, frame, frame_steps, health, layouts};
use crate::error::{Error, Result};
use crate::measure::Measurement;
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use crate::store::checkpoint::{CheckpointDir, CheckpointError, Header, FORMAT_VERSION};
use crate::store::fault::{Resume, StorageFailure};
use crate::store::h5md::{FileMeta, FrameSink, H5mdError, H5mdWriter};
use crate::store::segment;
use crate::store::telemetry::{self, CheckpointMsg, EnergyMsg, GrainsMsg, TelemetryWriter, TgMsg};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

/// The whole state of a running job: what a checkpoint holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobState {
    /// The simulated system.
    pub system: System,
    /// Index of the next frame to write.
    pub next_frame: u64,
    /// Mechanical energy at the start (for the energy-growth check).
    pub e_ref: f64,
    /// Grain-steps done so far.
    pub grain_steps: u64,
    /// Next step at which telemetry is due.
    pub next_telemetry: u64,
    /// Step of the checkpoint this state was saved in (0 before the first);
    /// it also names the segment being written, which starts there.
    pub checkpointed_at: u64,
    /// The mesh measurement (jet scenes).
    pub measure: Option<Measurement>,
}

/// How a run ended without error.
#[derive(Clone, Debug, PartialEq)]
pub enum Outcome {
    /// Finished now (with what it did) or found finished (`None`).
    Done(Option<Report>),
    /// Stopped by a signal after writing a checkpoint at this step.
    Interrupted {
        /// Step of the checkpoint.
        step: u64,
    },
}

/// What a finished run reports.
#[derive(Clone, Debug, PartialEq)]
pub struct Report {
    /// Steps of the job.
    pub steps: u64,
    /// Frames written.
    pub frames: u64,
    /// Grain-steps of the whole job.
    pub grain_steps: u64,
    /// Largest overlap (ratio to the smaller diameter) and its grains.
    pub max_overlap: crate::dem::system::OverlapRecord,
    /// Grains deleted at the exits.
    pub exits: usize,
    /// Grains left.
    pub grains_left: usize,
    /// CPU seconds this run spent in the DEM core's steps, when they ran on the job's own
    /// thread (no thread pool): with [`Report::measure_cpu`], what the engine's overhead is
    /// measured against (`benches/overhead.rs`). Like a wall-clock time, it goes to the log
    /// only, never into a product.
    pub dem_cpu: Option<f64>,
    /// CPU seconds this run spent in the in-job measurement (the meshes' samples).
    pub measure_cpu: f64,
}

/// CPU seconds the calling thread has used: with [`process_cpu`], what splits a job's
/// overhead between its own thread and the frame writer's (`benches/overhead.rs`).
pub fn thread_cpu() -> f64 {
    cpu_clock(libc::CLOCK_THREAD_CPUTIME_ID)
}

/// CPU seconds (user + system) this process has used, every thread: what the engine's
/// overhead is measured against, beside [`Report::dem_cpu`] (`benches/overhead.rs`).
pub fn process_cpu() -> f64 {
    cpu_clock(libc::CLOCK_PROCESS_CPUTIME_ID)
}

/// The CPU-time clock `clock` in seconds (NaN if the kernel refuses it).
fn cpu_clock(clock: libc::clockid_t) -> f64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid timespec to write into; both callers pass a clock id the
    // kernel knows.
    let ok = unsafe { libc::clock_gettime(clock, &mut ts) } == 0;
    if ok {
        ts.tv_sec as f64 + 1e-9 * ts.tv_nsec as f64
    } else {
        f64::NAN
    }
}

/// Wall-clock time between two progress reports of a running job (and one at its end).
const PROGRESS_EVERY: std::time::Duration = std::time::Duration::from_millis(100);

/// Everything the runner needs besides the job itself.
pub struct RunContext<'a> {
    /// The job directory.
    pub dir: &'a Path,
    /// Job id (names the job in checkpoints).
    pub id: &'a str,
    /// Set by a signal handler: write a checkpoint and stop.
    pub stop: &'a AtomicBool,
    /// Report progress: the job, its step and its steps (at most every
    /// 100 ms of wall-clock time, and at the end).
    pub progress: &'a (dyn Fn(&str, u64, u64) + Sync),
    /// Threads the job's steps run on (`None`: serially), while enough grains
    /// are active. The products are bit-identical whatever the pool; it is
    /// not part of any product.
    pub pool: Option<&'a crate::engine::job::JobPool>,
    /// Also write a checkpoint when this much wall-clock time passed since the
    /// last one (`None`: only at the scheduled steps). Like a checkpoint on a
    /// signal, it leaves no trace in the products.
    pub checkpoint_every: Option<std::time::Duration>,
}

fn storage(f: StorageFailure) -> Error {
    Error::Storage(Box::new(f))
}

/// An I/O error of `op` on `path`: a storage failure when it is one.
fn io<'a>(op: &'a str, path: &'a Path) -> impl FnOnce(std::io::Error) -> Error + 'a {
    move |e| match StorageFailure::of_io(op, path, &e) {
        Some(f) => storage(f),
        None => Error::Io {
            path: path.to_path_buf(),
            source: e,
        },
    }
}

fn ck_err(e: CheckpointError) -> Error {
    Error::Checkpoint(e)
}

/// A checkpoint error of `op`: a storage failure when it is one.
fn ck_at(op: &str) -> impl FnOnce(CheckpointError) -> Error + '_ {
    move |e| {
        if let CheckpointError::Io { path, source } = &e {
            if let Some(f) = StorageFailure::of_io(op, path, source) {
                return storage(f);
            }
        }
        ck_err(e)
    }
}

/// A telemetry error of `op`: a storage failure when it is one.
fn tel_at(op: &str) -> impl FnOnce(telemetry::TelemetryError) -> Error + '_ {
    move |e| {
        if let telemetry::TelemetryError::Io { path, source } = &e {
            if let Some(f) = StorageFailure::of_io(op, path, source) {
                return storage(f);
            }
        }
        Error::Telemetry(e)
    }
}

/// A frame writer's error of `op`: a storage failure when it is one.
fn h5_at(op: &str) -> impl FnOnce(H5mdError) -> Error + '_ {
    move |e| {
        let failure = match &e {
            H5mdError::Hdf5 { path, source } => {
                StorageFailure::of_hdf5(op, path, &source.to_string())
            }
            H5mdError::Io { path, source } => StorageFailure::of_io(op, path, source),
            _ => None,
        };
        failure.map_or(Error::Frames(e), storage)
    }
}

/// Write `bytes` to `path` atomically: temp file, fsync, rename, fsync of the
/// directory. On failure the temp file is removed.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy()
    ));
    let written = (|| {
        let mut f = std::fs::File::create(&tmp).map_err(io("create", &tmp))?;
        f.write_all(bytes).map_err(io("write", &tmp))?;
        f.sync_all().map_err(io("sync", &tmp))?;
        std::fs::rename(&tmp, path).map_err(io("rename a file to", path))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    written?;
    sync_dir(dir)
}

fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io("sync the directory", dir))
}

fn fsync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(io("sync", path))
}

/// Size and SHA-256 (hex) of a file.
fn digest(path: &Path) -> std::io::Result<(u64, String)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 16];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    let hex = h.finalize().iter().map(|b| format!("{b:02x}")).collect();
    Ok((n, hex))
}

/// The products a finished job lists in `DONE` with their size and SHA-256.
pub const PRODUCTS: [&str; 2] = ["frames.h5", "telemetry.mcap"];

/// What a job directory's `DONE` says, checked against the products.
#[derive(Clone, Debug, PartialEq)]
pub enum Finished {
    /// No `DONE`.
    No,
    /// Finished, and every product matches its size and SHA-256 in `DONE`
    /// (a `DONE` of an older granjet, without them, is taken as it is).
    Intact,
    /// Finished, but a product is missing or damaged, or `DONE` itself is
    /// unreadable: what is wrong.
    Damaged(String),
    /// `DONE` of another job (its id, if readable).
    OtherJob(Option<String>),
}

impl Finished {
    /// Why a finished job cannot be used as it is (damaged products, or a
    /// `DONE` of another job); `None` when it is not finished or intact.
    pub fn problem(self) -> Option<String> {
        match self {
            Finished::Damaged(p) => Some(p),
            Finished::OtherJob(id) => Some(format!(
                "DONE belongs to job {}",
                id.as_deref().unwrap_or("(unreadable id)")
            )),
            Finished::No | Finished::Intact => None,
        }
    }
}

/// Check the `DONE` of the job directory `dir` (of job `id`) against its
/// products: their sizes always, their SHA-256 too when `hash` is set (what
/// `granjet run` does before it skips a job; `granjet status` only with
/// `--verify`, since hashing reads every product).
pub fn finished(dir: &Path, id: &str, hash: bool) -> Finished {
    let done = dir.join("DONE");
    let text = match std::fs::read_to_string(&done) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Finished::No,
        Err(e) => return Finished::Damaged(format!("{} cannot be read: {e}", done.display())),
    };
    let Ok(v) = serde_json::from_str::<serde_json::Value>(&text) else {
        return Finished::Damaged(format!("{} is not the JSON granjet writes", done.display()));
    };
    match v["job_id"].as_str() {
        Some(j) if j == id => {}
        other => return Finished::OtherJob(other.map(String::from)),
    }
    let Some(products) = v.get("products") else {
        return Finished::Intact;
    };
    for name in PRODUCTS {
        let path = dir.join(name);
        let want = (
            products[name]["bytes"].as_u64(),
            products[name]["sha256"].as_str(),
        );
        let (Some(bytes), Some(sha)) = want else {
            return Finished::Damaged(format!(
                "{} lists no size and SHA-256 of {name}",
                done.display()
            ));
        };
        let got = if hash {
            digest(&path)
        } else {
            std::fs::metadata(&path).map(|m| (m.len(), sha.to_string()))
        };
        match got {
            Err(e) => return Finished::Damaged(format!("{} cannot be read: {e}", path.display())),
            Ok((n, _)) if n != bytes => {
                return Finished::Damaged(format!(
                    "{} has {n} bytes, DONE recorded {bytes}",
                    path.display()
                ))
            }
            Ok((_, h)) if h != sha => {
                return Finished::Damaged(format!(
                    "{} does not match the SHA-256 DONE recorded",
                    path.display()
                ))
            }
            Ok(_) => {}
        }
    }
    Finished::Intact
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
fn segment(dir: &Path, kind: &str, start: u64) -> PathBuf {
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

/// Run (or resume from its newest good checkpoint) the job `spec`, built as
/// `scene`, in `ctx.dir`.
///
/// A finished job whose products no longer match the sizes and SHA-256 its
/// `DONE` recorded is run again from the beginning (its segments were removed
/// when they were joined, so no checkpoint can rebuild the frames before it).
///
/// When the storage fails ([`Error::Storage`]: full, read-only, removed, …)
/// the job stops, keeps its checkpoints, removes what a resume would discard
/// anyway (the segments after its newest checkpoint, temp files: room for the
/// `FAILED` file on a full filesystem), and the error says where it resumes.
pub fn run_in_dir(spec: &JobSpec, scene: &Scene, ctx: &RunContext) -> Result<Outcome> {
    let r = run_job_dir(spec, scene, ctx);
    match r {
        Err(Error::Storage(mut f)) => {
            f.resume = after_storage_failure(ctx.dir, scene);
            log(ctx.dir, &format!("failed: {f}"));
            Err(Error::Storage(f))
        }
        r => r,
    }
}

/// Clean up after a storage failure; where the job resumes.
fn after_storage_failure(dir: &Path, scene: &Scene) -> Resume {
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
fn warn(dir: &Path, w: &str) {
    log(dir, &format!("warning: {w}"));
    eprintln!("warning: {w}");
}

/// A finished job whose products are damaged goes back to its start: its
/// checkpoints go first, then the products, `DONE` last, so that a crash in
/// between leaves a `DONE` that is found damaged again.
fn unfinish(dir: &Path) -> Result<()> {
    let ck = CheckpointDir::new(dir.join("checkpoints"));
    for p in ck.list().map_err(ck_at("list the checkpoints in"))? {
        std::fs::remove_file(&p).map_err(io("remove", &p))?;
    }
    if ck.dir().is_dir() {
        sync_dir(ck.dir())?;
    }
    for name in PRODUCTS {
        let p = dir.join(name);
        match std::fs::remove_file(&p) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                return Err(io("remove", &p)(e));
            }
            _ => {}
        }
    }
    let done = dir.join("DONE");
    std::fs::remove_file(&done).map_err(io("remove", &done))?;
    sync_dir(dir)
}

fn run_job_dir(spec: &JobSpec, scene: &Scene, ctx: &RunContext) -> Result<Outcome> {
    let dir = ctx.dir;
    match finished(dir, ctx.id, true) {
        Finished::No => {}
        Finished::Intact => return Ok(Outcome::Done(None)),
        Finished::Damaged(why) => {
            warn(
                dir,
                &format!(
                    "finished job {} is damaged: {why}; it runs again from the beginning (a \
                     finished job keeps no segments, so its final checkpoint cannot rebuild \
                     the frames before it) and gives the same products",
                    ctx.id
                ),
            );
            unfinish(dir)?;
        }
        Finished::OtherJob(id) => {
            return Err(Error::input(
                dir.join("DONE"),
                None,
                format!(
                    "{} holds a finished run of another job ({}); choose another output directory or remove this one",
                    dir.display(),
                    id.unwrap_or_else(|| "unknown".into())
                ),
            ));
        }
    }
    let seg_dir = dir.join("segments");
    std::fs::create_dir_all(&seg_dir).map_err(io("create the directory", &seg_dir))?;
    let ck = CheckpointDir::new(dir.join("checkpoints"));
    ck.clean_temp()
        .map_err(ck_at("remove a leftover temp file in"))?;
    let mut st = match ck.load_latest::<JobState>(crate::PHYSICS_VERSION, ctx.id) {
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
        Ok(None) => fresh_state(spec, scene),
        Err(e @ (CheckpointError::Incompatible { .. } | CheckpointError::Corrupt { .. })) => {
            eprintln!("warning: {e}; the job restarts from the beginning");
            log(dir, &format!("warning: {e}; restarting"));
            for p in ck.list().map_err(ck_at("list the checkpoints in"))? {
                std::fs::remove_file(&p).map_err(io("remove", &p))?;
            }
            fresh_state(spec, scene)
        }
        Err(e) => return Err(ck_at("read a checkpoint")(e)),
    };
    // The segments before the checkpoint must hold every frame up to it and
    // read back; if one does not, go back to a checkpoint before it.
    let layouts = layouts(scene);
    // A segment holds the frames' chunks as `frames.h5` stores them (the precision and
    // the deflate level of this metadata); `close` finishes and fsyncs it.
    let seg_meta = file_meta(spec, scene);
    let fsteps = frame_steps(
        scene.system.t0,
        scene.system.dt,
        spec.output.frame_interval,
        scene.steps,
    );
    while st.checkpointed_at > 0 {
        let Err((bad, why)) = check_segments(dir, &st, &fsteps, &seg_meta, &layouts) else {
            break;
        };
        let older = ck
            .load_latest_at_most::<JobState>(crate::PHYSICS_VERSION, ctx.id, bad)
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
        st = older.unwrap_or_else(|| fresh_state(spec, scene));
    }
    // Discard what was produced after the checkpoint.
    for kind in ["frames", "telemetry"] {
        for (k, p) in segments(dir, kind) {
            if k >= st.checkpointed_at {
                std::fs::remove_file(&p).map_err(io("remove the stale segment", &p))?;
            }
        }
    }
    let sys_dt = st.system.dt;
    let steps = scene.steps;
    let check_every = ((spec.health.check_interval / sys_dt).round() as u64).max(1);
    let ck_every = ((spec.output.checkpoint_interval / sys_dt).round() as u64).max(1);
    let dissipative = st.system.material.eta_n > 0.0 || st.system.material.mu_p > 0.0;

    let open = |k: u64| -> Result<(FrameSink, TelemetryWriter)> {
        let f = segment::sink(segment(dir, "frames", k), seg_meta.clone(), layouts.clone())
            .map_err(h5_at("create the frames segment"))?;
        let t = TelemetryWriter::create_segment(&segment(dir, "telemetry", k))
            .map_err(tel_at("create the telemetry segment"))?;
        Ok((f, t))
    };
    let close = |f: FrameSink, t: TelemetryWriter, k: u64| -> Result<()> {
        let frames = f.finish().map_err(h5_at("write the frames segment"));
        // Finish the telemetry even when the frames failed: its file is closed either way.
        let tel = t.finish().map_err(tel_at("write the telemetry segment"));
        frames?;
        tel?;
        fsync_file(&segment(dir, "frames", k))?;
        sync_dir(&dir.join("segments"))
    };
    let checkpoint = |st: &JobState| -> Result<PathBuf> {
        let h = Header {
            format_version: FORMAT_VERSION,
            physics_version: crate::PHYSICS_VERSION,
            job_id: ctx.id.to_string(),
            step: st.system.step,
        };
        ck.write(&h, st).map_err(ck_at("write the checkpoint"))
    };
    let mut out = Some(open(st.checkpointed_at)?);
    let mut last_checkpoint = std::time::Instant::now();
    let mut last_progress = last_checkpoint
        .checked_sub(PROGRESS_EVERY)
        .unwrap_or(last_checkpoint);
    let mut known_energy: Option<(u64, Energy)> = None;
    let (mut dem_cpu, mut measure_cpu, mut pooled) = (0.0, 0.0, false);
    loop {
        let (sink, tel) = out.as_mut().expect("segment open");
        let sys = &mut st.system;
        let f = st.next_frame as usize;
        if f < fsteps.len() && fsteps[f] == sys.step {
            sink.send(frame(sys, &scene.groups, &scene.labels))
                .map_err(h5_at("write the frames segment"))?;
            st.next_frame += 1;
        }
        // The telemetry before the measurement: the measurement's pass brings the pair
        // list up to date, which can hand grains to the exits, and the energy of this step
        // is the one the health check took right after the steps.
        if sys.step >= st.next_telemetry {
            let e = match known_energy.take() {
                Some((step, e)) if step == sys.step => e,
                _ => sys.energy(),
            };
            telemetry_at(sys, &e, st.e_ref, tel)?;
            st.next_telemetry = (sys.step / check_every + 1) * check_every;
        }
        if let Some(m) = st.measure.as_mut() {
            if m.next_time() <= spec.run.t_end && m.next_step(sys.t0, sys_dt) == sys.step {
                let c0 = thread_cpu();
                let contacts = sys.contact_forces();
                let p = m.sample(&sys.grains, &contacts, sys.nlist.cruising());
                measure_cpu += thread_cpu() - c0;
                if p.n > 0 {
                    tel.tg_center(&TgMsg {
                        t: p.t,
                        step: sys.step,
                        tg: p.tg,
                        samples: p.n,
                    })
                    .map_err(tel_at("write the telemetry segment"))?;
                }
            }
        }
        let step = sys.step;
        let at_end = step >= steps;
        let stopping = ctx.stop.load(Ordering::SeqCst);
        let scheduled = step % ck_every == 0;
        let fresh = step == st.checkpointed_at;
        let wall_due = ctx
            .checkpoint_every
            .is_some_and(|d| last_checkpoint.elapsed() >= d);
        if !fresh && (scheduled || stopping || at_end || wall_due) {
            if scheduled {
                // Recorded in the segment it closes, so a resume never repeats it.
                let file = format!("ckpt-{step:012}.bin");
                tel.checkpoint(&CheckpointMsg {
                    t: sys.time(),
                    step,
                    file,
                })
                .map_err(tel_at("write the telemetry segment"))?;
            }
            let (sink, tel) = out.take().expect("segment open");
            close(sink, tel, st.checkpointed_at)?;
            let removed = || {
                warn(
                    dir,
                    &format!(
                        "the checkpoint directory {} was removed while the job ran; it is made \
                         again and the job carries on (the checkpoints in it are lost; the next \
                         one is written now)",
                        ck.dir().display()
                    ),
                )
            };
            if st.checkpointed_at > 0 && !ck.dir().is_dir() {
                removed();
            }
            st.checkpointed_at = step;
            let path = match checkpoint(&st) {
                // Removed while this checkpoint was being written (the job's
                // directory still there): once more.
                Err(_) if dir.is_dir() && !ck.dir().is_dir() => {
                    removed();
                    checkpoint(&st)?
                }
                written => written?,
            };
            last_checkpoint = std::time::Instant::now();
            log(
                dir,
                &format!(
                    "checkpoint {} at step {step}{}",
                    path.display(),
                    if scheduled {
                        ""
                    } else if stopping {
                        " (signal)"
                    } else if wall_due {
                        " (wall clock)"
                    } else {
                        " (the end: a failed join resumes from it)"
                    }
                ),
            );
            if stopping {
                return Ok(Outcome::Interrupted { step });
            }
            if at_end {
                break;
            }
            out = Some(open(st.checkpointed_at)?);
        } else if at_end || stopping {
            // Resumed exactly at a checkpoint: nothing new to save.
            let (sink, tel) = out.take().expect("segment open");
            close(sink, tel, st.checkpointed_at)?;
            if stopping {
                return Ok(Outcome::Interrupted { step });
            }
            break;
        }
        let sys = &mut st.system;
        let fnext = st.next_frame as usize;
        let mut target = st.next_telemetry;
        target = target.min((sys.step / ck_every + 1) * ck_every).min(steps);
        if fnext < fsteps.len() {
            target = target.min(fsteps[fnext]);
        }
        if let Some(m) = &st.measure {
            if m.next_time() <= spec.run.t_end {
                target = target.min(m.next_step(sys.t0, sys_dt).max(sys.step + 1));
            }
        }
        let n = target - sys.step;
        st.grain_steps += n * sys.grains.len() as u64;
        let pool = crate::engine::job::JobPool::for_system(ctx.pool, sys);
        pooled |= pool.is_some_and(|p| p.current_num_threads() > 1);
        let c0 = thread_cpu();
        sys.run_on(n, pool);
        dem_cpu += thread_cpu() - c0;
        // The energy check's pass, kept for the telemetry of the same step.
        known_energy =
            (dissipative && sys.step % check_every == 0).then(|| (sys.step, sys.energy()));
        let total = known_energy.as_ref().map(|(_, e)| e.total());
        if let Err(e) = health(spec, sys, total, st.e_ref) {
            // What the job wrote up to here, joined into the products for a look at what
            // went wrong; without `DONE`, and its segments and checkpoints stay.
            let (sink, tel) = out.take().expect("segment open");
            let joined = close(sink, tel, st.checkpointed_at)
                .and_then(|()| join_products(dir, &st, scene, spec, &layouts, false));
            if let Err(j) = joined {
                warn(
                    dir,
                    &format!("the frames before the failure were not joined: {j}"),
                );
            }
            let _ = write_atomic(&dir.join("FAILED"), format!("{e}\n").as_bytes());
            return Err(e);
        }
        if sys.step >= steps || last_progress.elapsed() >= PROGRESS_EVERY {
            (ctx.progress)(ctx.id, sys.step, steps);
            last_progress = std::time::Instant::now();
        }
    }
    finish_products(dir, ctx.id, &st, scene, spec, &layouts)?;
    let sys = &st.system;
    Ok(Outcome::Done(Some(Report {
        steps: sys.step,
        frames: st.next_frame,
        grain_steps: st.grain_steps,
        max_overlap: sys.monitor.max_overlap,
        exits: sys.exits.len(),
        grains_left: sys.grains.len(),
        dem_cpu: (!pooled).then_some(dem_cpu),
        measure_cpu,
    })))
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
    layouts: &[crate::store::h5md::GroupLayout],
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

fn fresh_state(spec: &JobSpec, scene: &Scene) -> JobState {
    let mut system = scene.system.clone();
    let e_ref = system.energy().total() + system.energy_exited;
    JobState {
        system,
        next_frame: 0,
        e_ref,
        grain_steps: 0,
        next_telemetry: 0,
        checkpointed_at: 0,
        measure: spec.measurement(),
    }
}

/// Writes the energy budget `e` (of `sys` now) and the grain counts to the
/// telemetry; `dissipated` is what the initial energy lost beyond what left at
/// the exits.
fn telemetry_at(sys: &System, e: &Energy, e_ref: f64, tel: &mut TelemetryWriter) -> Result<()> {
    let (t, step) = (sys.time(), sys.step);
    tel.energy(&EnergyMsg {
        t,
        step,
        kinetic: e.kinetic,
        rotational: e.rotational,
        contacts: e.contacts,
        tethers: e.tethers,
        bonds: e.bonds,
        body: e.body,
        exited: sys.energy_exited,
        dissipated: e_ref - e.total() - sys.energy_exited,
        total: e.total(),
    })
    .map_err(tel_at("write the telemetry segment"))?;
    tel.grains(&GrainsMsg {
        t,
        step,
        grains: sys.grains.len() as u64,
        contacts: sys.monitor.contacts,
        max_overlap: sys.monitor.max_overlap.ratio,
        exits: sys.exits.len() as u64,
    })
    .map_err(tel_at("write the telemetry segment"))
}

/// Join the segments into `frames.h5` and `telemetry.mcap` (see [`join_products`]), then
/// write `DONE` with the size and SHA-256 of each, and remove the segments.
fn finish_products(
    dir: &Path,
    id: &str,
    st: &JobState,
    scene: &Scene,
    spec: &JobSpec,
    layouts: &[crate::store::h5md::GroupLayout],
) -> Result<()> {
    join_products(dir, st, scene, spec, layouts, true)?;
    let mut products = serde_json::Map::new();
    for name in PRODUCTS {
        let p = dir.join(name);
        let (bytes, sha256) = digest(&p).map_err(io("read back", &p))?;
        products.insert(
            name.to_string(),
            serde_json::json!({ "bytes": bytes, "sha256": sha256 }),
        );
    }
    let done = serde_json::json!({
        "job_id": id,
        "steps": st.system.step,
        "frames": st.next_frame,
        "exits": st.system.exits.len(),
        "grains_left": st.system.grains.len(),
        "max_overlap": st.system.monitor.max_overlap.ratio,
        "products": products,
    });
    write_atomic(&dir.join("DONE"), format!("{done}\n").as_bytes())?;
    for (_, p) in segments(dir, "frames")
        .into_iter()
        .chain(segments(dir, "telemetry"))
    {
        let _ = std::fs::remove_file(p);
    }
    Ok(())
}

/// Join the segments into `frames.h5` (with the exit table, and the measurement's tables
/// when `measured`: not for a job that failed before its end) and `telemetry.mcap`, each
/// written to a temp file, fsynced and renamed.
fn join_products(
    dir: &Path,
    st: &JobState,
    scene: &Scene,
    spec: &JobSpec,
    layouts: &[crate::store::h5md::GroupLayout],
    measured: bool,
) -> Result<()> {
    let tmp = dir.join(".frames.h5.tmp");
    let write = h5_at("write the joined frames");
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
    std::fs::rename(&tmp, &frames).map_err(io("rename a file to", &frames))?;
    let tel: Vec<PathBuf> = segments(dir, "telemetry")
        .into_iter()
        .map(|s| s.1)
        .collect();
    let tel_tmp = dir.join(".telemetry.mcap.tmp");
    telemetry::join(&tel, &tel_tmp).map_err(tel_at("write the joined telemetry"))?;
    let telemetry = dir.join("telemetry.mcap");
    std::fs::rename(&tel_tmp, &telemetry).map_err(io("rename a file to", &telemetry))?;
    sync_dir(dir)
}
