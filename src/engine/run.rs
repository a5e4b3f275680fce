//! The step loop of a job in its directory: frames, telemetry, the in-job
//! measurement, checkpoints at their steps (and on a signal or the wall
//! clock), health checks and progress. The directory's side of it, resume,
//! segments and products, is [`crate::engine::jobdir`].

use crate::dem::system::{Energy, System};
use crate::engine::frame::{frame, frame_steps};
use crate::engine::health::health;
use crate::engine::jobdir::{after_storage_failure, log, JobDir};
use crate::engine::pool::JobPool;
use crate::error::{Error, Result};
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use crate::store::telemetry::{CheckpointMsg, EnergyMsg, GrainsMsg, TelemetryWriter, TgMsg};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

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
    pub pool: Option<&'a JobPool>,
    /// Also write a checkpoint when this much wall-clock time passed since the
    /// last one (`None`: only at the scheduled steps). Like a checkpoint on a
    /// signal, it leaves no trace in the products.
    pub checkpoint_every: Option<std::time::Duration>,
}

/// Run (or resume from its newest good checkpoint) the job `spec`, built as
/// `scene`, in `ctx.dir` (resume and products: [`crate::engine::jobdir`]).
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

fn run_job_dir(spec: &JobSpec, scene: &Scene, ctx: &RunContext) -> Result<Outcome> {
    let dir = ctx.dir;
    let fsteps = frame_steps(
        scene.system.t0,
        scene.system.dt,
        spec.output.frame_interval,
        scene.steps,
    );
    let Some((job, mut st)) = JobDir::open(dir, ctx.id, spec, scene, &fsteps)? else {
        return Ok(Outcome::Done(None));
    };
    let sys_dt = st.system.dt;
    let steps = scene.steps;
    let check_every = ((spec.health.check_interval / sys_dt).round() as u64).max(1);
    let ck_every = ((spec.output.checkpoint_interval / sys_dt).round() as u64).max(1);
    let dissipative = st.system.material.eta_n > 0.0 || st.system.material.mu_p > 0.0;

    let mut out = Some(job.open_segment(st.checkpointed_at)?);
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
                .map_err(Error::frames_during("write the frames segment"))?;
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
                    .map_err(Error::telemetry_during("write the telemetry segment"))?;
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
                .map_err(Error::telemetry_during("write the telemetry segment"))?;
            }
            let (sink, tel) = out.take().expect("segment open");
            job.close_segment(sink, tel, st.checkpointed_at)?;
            let path = job.checkpoint(&mut st)?;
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
            out = Some(job.open_segment(st.checkpointed_at)?);
        } else if at_end || stopping {
            // Resumed exactly at a checkpoint: nothing new to save.
            let (sink, tel) = out.take().expect("segment open");
            job.close_segment(sink, tel, st.checkpointed_at)?;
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
        let pool = JobPool::for_system(ctx.pool, sys);
        pooled |= pool.is_some_and(|p| p.current_num_threads() > 1);
        let c0 = thread_cpu();
        sys.run_on(n, pool);
        dem_cpu += thread_cpu() - c0;
        // The energy check's pass, kept for the telemetry of the same step.
        known_energy =
            (dissipative && sys.step % check_every == 0).then(|| (sys.step, sys.energy()));
        let total = known_energy.as_ref().map(|(_, e)| e.total());
        if let Err(e) = health(spec, sys, total, st.e_ref) {
            job.fail(out.take().expect("segment open"), &st, scene, spec, &e);
            return Err(e);
        }
        if sys.step >= steps || last_progress.elapsed() >= PROGRESS_EVERY {
            (ctx.progress)(ctx.id, sys.step, steps);
            last_progress = std::time::Instant::now();
        }
    }
    job.finish(&st, scene, spec)?;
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
    .map_err(Error::telemetry_during("write the telemetry segment"))?;
    tel.grains(&GrainsMsg {
        t,
        step,
        grains: sys.grains.len() as u64,
        contacts: sys.monitor.contacts,
        max_overlap: sys.monitor.max_overlap.ratio,
        exits: sys.exits.len() as u64,
    })
    .map_err(Error::telemetry_during("write the telemetry segment"))
}
