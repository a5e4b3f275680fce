//! Running a job in its directory with checkpoints, crash-consistent
//! segment files and resume.
//!
//! Layout of a job directory:
//! `job.toml` (the resolved job), `lock` (while running: host and pid),
//! `checkpoints/ckpt-<step>.bin`, `segments/frames-<s>.h5` and
//! `segments/telemetry-<s>.mcap` (the segment starting at step `s` holds what
//! was produced after the checkpoint at step `s`), `log.txt` (wall-clock facts, not a product), and at
//! the end `frames.h5`, `telemetry.mcap` and the completion marker `DONE`,
//! written last. A failed job has `FAILED` with the reason instead.
//!
//! Segments are closed and fsynced before the checkpoint that follows them is
//! renamed into place; on resume the segments from the checkpoint's segment
//! step on are discarded, so products never hold a frame twice or miss one.

use crate::dem::system::System;
use crate::engine::job::{exit_table, file_meta, frame, frame_steps, health, layouts};
use crate::error::{Error, Result};
use crate::measure::Measurement;
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use crate::store::checkpoint::{CheckpointDir, CheckpointError, Header, FORMAT_VERSION};
use crate::store::h5md::{read_frames, FrameSink, H5mdWriter};
use crate::store::telemetry::{self, CheckpointMsg, EnergyMsg, GrainsMsg, TelemetryWriter, TgMsg};
use serde::{Deserialize, Serialize};
use std::io::Write;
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
}

/// Everything the runner needs besides the job itself.
pub struct RunContext<'a> {
    /// The job directory.
    pub dir: &'a Path,
    /// Job id (names the job in checkpoints).
    pub id: &'a str,
    /// Set by a signal handler: write a checkpoint and stop.
    pub stop: &'a AtomicBool,
    /// Report progress lines.
    pub progress: &'a (dyn Fn(&str, u64, u64) + Sync),
    /// Threads the job's steps run on (`None`: serially). The products are
    /// bit-identical whatever the pool; it is not part of any product.
    pub pool: Option<&'a rayon::ThreadPool>,
    /// Also write a checkpoint when this much wall-clock time passed since the
    /// last one (`None`: only at the scheduled steps). Like a checkpoint on a
    /// signal, it leaves no trace in the products.
    pub checkpoint_every: Option<std::time::Duration>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |e| Error::Io {
        path: path.to_path_buf(),
        source: e,
    }
}

fn ck_err(e: CheckpointError) -> Error {
    Error::Checkpoint(e.to_string())
}

fn tel_err(e: telemetry::TelemetryError) -> Error {
    Error::Telemetry(e.to_string())
}

/// Write `bytes` to `path` atomically: temp file, fsync, rename, fsync of the directory.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let dir = path.parent().unwrap_or(Path::new("."));
    let tmp = dir.join(format!(
        ".{}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy()
    ));
    {
        let mut f = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    std::fs::rename(&tmp, path).map_err(io(path))?;
    sync_dir(dir)
}

fn sync_dir(dir: &Path) -> Result<()> {
    std::fs::File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir))
}

fn fsync_file(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(io(path))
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
    let ext = if kind == "frames" { "h5" } else { "mcap" };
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
pub fn run_in_dir(spec: &JobSpec, scene: &Scene, ctx: &RunContext) -> Result<Outcome> {
    let dir = ctx.dir;
    let done = dir.join("DONE");
    if done.exists() {
        let text = std::fs::read_to_string(&done).map_err(io(&done))?;
        let id = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v["job_id"].as_str().map(String::from));
        if id.as_deref() == Some(ctx.id) {
            return Ok(Outcome::Done(None));
        }
        return Err(Error::input(
            &done,
            None,
            format!(
                "{} holds a finished run of another job ({}); choose another output directory or remove this one",
                dir.display(),
                id.unwrap_or_else(|| "unknown".into())
            ),
        ));
    }
    std::fs::create_dir_all(dir.join("segments")).map_err(io(dir))?;
    let ck = CheckpointDir::new(dir.join("checkpoints"));
    ck.clean_temp().map_err(ck_err)?;
    let mut st = match ck.load_latest::<JobState>(crate::PHYSICS_VERSION, ctx.id) {
        Ok(Some(l)) => {
            for w in &l.warnings {
                log(dir, &format!("warning: {w}"));
                eprintln!("warning: {w}");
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
            for p in ck.list().map_err(ck_err)? {
                std::fs::remove_file(&p).map_err(io(&p))?;
            }
            fresh_state(spec, scene)
        }
        Err(e) => return Err(ck_err(e)),
    };
    // Discard what was produced after the checkpoint.
    for kind in ["frames", "telemetry"] {
        for (k, p) in segments(dir, kind) {
            if k >= st.checkpointed_at {
                std::fs::remove_file(&p).map_err(io(&p))?;
            }
        }
    }
    let layouts = layouts(scene);
    let meta = file_meta(spec, scene);
    let sys_dt = st.system.dt;
    let steps = scene.steps;
    let fsteps = frame_steps(st.system.t0, sys_dt, spec.output.frame_interval, steps);
    let check_every = ((spec.health.check_interval / sys_dt).round() as u64).max(1);
    let ck_every = ((spec.output.checkpoint_interval / sys_dt).round() as u64).max(1);
    let dissipative = st.system.material.eta_n > 0.0 || st.system.material.mu_p > 0.0;

    let open = |k: u64| -> Result<(FrameSink, TelemetryWriter)> {
        let f = FrameSink::spawn(segment(dir, "frames", k), meta.clone(), layouts.clone())?;
        let t = TelemetryWriter::create(&segment(dir, "telemetry", k)).map_err(tel_err)?;
        Ok((f, t))
    };
    let close = |f: FrameSink, t: TelemetryWriter, k: u64| -> Result<()> {
        f.finish()?;
        fsync_file(&segment(dir, "frames", k))?;
        t.finish().map_err(tel_err)?;
        sync_dir(&dir.join("segments"))
    };
    let checkpoint = |st: &JobState| -> Result<PathBuf> {
        let h = Header {
            format_version: FORMAT_VERSION,
            physics_version: crate::PHYSICS_VERSION,
            job_id: ctx.id.to_string(),
            step: st.system.step,
        };
        ck.write(&h, st).map_err(ck_err)
    };
    let mut out = Some(open(st.checkpointed_at)?);
    let mut last_checkpoint = std::time::Instant::now();
    loop {
        let (sink, tel) = out.as_mut().expect("segment open");
        let sys = &mut st.system;
        let f = st.next_frame as usize;
        if f < fsteps.len() && fsteps[f] == sys.step {
            sink.send(frame(sys, &scene.groups, &scene.labels))?;
            st.next_frame += 1;
        }
        if let Some(m) = st.measure.as_mut() {
            if m.next_time() <= spec.run.t_end && m.next_step(sys.t0, sys_dt) == sys.step {
                let contacts = sys.contact_forces();
                let p = m.sample(&sys.grains, &contacts);
                if p.n > 0 {
                    tel.tg_center(&TgMsg {
                        t: p.t,
                        step: sys.step,
                        tg: p.tg,
                        samples: p.n,
                    })
                    .map_err(tel_err)?;
                }
            }
        }
        if sys.step >= st.next_telemetry {
            telemetry_at(sys, st.e_ref, tel)?;
            st.next_telemetry = (sys.step / check_every + 1) * check_every;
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
                .map_err(tel_err)?;
            }
            let (sink, tel) = out.take().expect("segment open");
            close(sink, tel, st.checkpointed_at)?;
            st.checkpointed_at = step;
            let path = checkpoint(&st)?;
            last_checkpoint = std::time::Instant::now();
            log(
                dir,
                &format!(
                    "checkpoint {} at step {step}{}",
                    path.display(),
                    if scheduled {
                        ""
                    } else {
                        " (wall clock or signal)"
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
        sys.run_on(n, ctx.pool);
        if let Err(e) = health(
            spec,
            sys,
            dissipative && sys.step % check_every == 0,
            st.e_ref,
        ) {
            let _ = write_atomic(&dir.join("FAILED"), format!("{e}\n").as_bytes());
            return Err(e);
        }
        (ctx.progress)(ctx.id, sys.step, steps);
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
    })))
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

/// Energy budget and grain counts; `dissipated` is what the initial energy
/// lost beyond what left at the exits.
fn telemetry_at(sys: &mut System, e_ref: f64, tel: &mut TelemetryWriter) -> Result<()> {
    let e = sys.energy();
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
    .map_err(tel_err)?;
    tel.grains(&GrainsMsg {
        t,
        step,
        grains: sys.grains.len() as u64,
        contacts: sys.monitor.contacts,
        max_overlap: sys.monitor.max_overlap.ratio,
        exits: sys.exits.len() as u64,
    })
    .map_err(tel_err)
}

/// Join the segments into `frames.h5` and `telemetry.mcap`, then write `DONE`.
fn finish_products(
    dir: &Path,
    id: &str,
    st: &JobState,
    scene: &Scene,
    spec: &JobSpec,
    layouts: &[crate::store::h5md::GroupLayout],
) -> Result<()> {
    let tmp = dir.join(".frames.h5.tmp");
    let mut w = H5mdWriter::create(&tmp, &file_meta(spec, scene), layouts.to_vec())?;
    for (_, p) in segments(dir, "frames") {
        for f in read_frames(&p, layouts)? {
            w.write_frame(&f)?;
        }
    }
    w.write_table(&exit_table(&st.system, &scene.labels))?;
    if let Some(m) = &st.measure {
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
    w.finish()?;
    fsync_file(&tmp)?;
    std::fs::rename(&tmp, dir.join("frames.h5")).map_err(io(dir))?;
    let tel: Vec<PathBuf> = segments(dir, "telemetry")
        .into_iter()
        .map(|s| s.1)
        .collect();
    telemetry::join(&tel, &dir.join("telemetry.mcap")).map_err(tel_err)?;
    fsync_file(&dir.join("telemetry.mcap"))?;
    sync_dir(dir)?;
    let done = serde_json::json!({
        "job_id": id,
        "steps": st.system.step,
        "frames": st.next_frame,
        "exits": st.system.exits.len(),
        "grains_left": st.system.grains.len(),
        "max_overlap": st.system.monitor.max_overlap.ratio,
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
