//! The engine's overhead around the DEM: a whole job (`run_job`: frames to
//! HDF5 through the writer thread, MCAP telemetry, checkpoints, progress,
//! all at the job's defaults), measured two ways.
//!
//! - In the job's own run: the job's report gives the CPU time its thread
//!   spent in the DEM core's steps and in the in-job measurement (thread CPU
//!   clocks); the rest of the process's CPU time (every thread) is the
//!   engine's overhead. Both sides come from one run, so the host's drift
//!   cancels.
//! - Against the same steps of the bare DEM core (`System::run` on the scene
//!   the job builds), run one after the other in one process, alternating
//!   which goes first. These runs are apart in time, and on a host whose
//!   speed drifts their pairs spread over more than the effect.
//!
//! ```sh
//! taskset -c 1 cargo bench --bench overhead                          # reference job, 3 repeats
//! taskset -c 1 cargo bench --bench overhead -- --repeats 5 JOB.toml ...
//! ```
//!
//! Run it pinned to one core (`taskset`), so that the writer thread's work
//! is counted in the wall time as well. It prints, per job, min/median/max of
//! the wall and CPU seconds of both runs, the overhead against the bare run
//! (`job / bare − 1` per repeat pair) and the split of the job's own run; it
//! writes `results/bench/overhead.md`. Both runs must end with the same
//! grains, which the bench checks.

#[path = "../tests/common/mod.rs"]
mod common;

use common::spread;
use granjet::engine::job::{run_job, RunOptions};
use granjet::engine::run::{process_cpu, thread_cpu, Outcome, Report};
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// (wall s, cpu s of every thread, cpu s of this thread, what `f` returns) of `f`.
fn measure<T>(f: impl FnOnce() -> T) -> (f64, f64, f64, T) {
    let (c0, m0, t0) = (process_cpu(), thread_cpu(), Instant::now());
    let out = f();
    let wall = t0.elapsed().as_secs_f64();
    (wall, process_cpu() - c0, thread_cpu() - m0, out)
}

fn main() {
    let mut args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let mut repeats = 3usize;
    if let Some(i) = args.iter().position(|a| a == "--repeats") {
        let v = args.get(i + 1).cloned().unwrap_or_default();
        repeats = v
            .parse()
            .ok()
            .filter(|&r| r > 0)
            .unwrap_or_else(|| panic!("--repeats {v}: give a whole number >= 1"));
        args.drain(i..=i + 1);
    }
    if let Some(a) = args.iter().find(|a| a.starts_with('-')) {
        let usage =
            "usage: taskset -c 1 cargo bench --bench overhead -- [--repeats N] [JOB.toml ...] \
                     (default campaigns/jobs/reference.toml; writes results/bench/overhead.md)";
        if a == "--help" || a == "-h" {
            println!("{usage}");
            return;
        }
        eprintln!("overhead: unknown argument `{a}`\n{usage}");
        std::process::exit(2);
    }
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let jobs: Vec<PathBuf> = if args.is_empty() {
        vec![root.join("campaigns/jobs/reference.toml")]
    } else {
        args.iter().map(PathBuf::from).collect()
    };
    let work = root.join("target/overhead");
    let mut md = format!(
        "# Engine overhead around the DEM\n\n\
         `cargo bench --bench overhead` ({}, `PHYSICS_VERSION` {}), pinned to one core with `taskset`. \
         Per repeat, the whole job (`run_job`: frames, telemetry, checkpoints, progress and the in-job \
         measurement at the job's defaults) and the bare DEM core (`System::run` over the same steps of \
         the same scene), in one process, alternating which goes first. Against the bare core: job / bare − 1 per repeat pair, \
         in wall and in CPU time (every thread); these two runs are apart in time and so take the host's drift. In the job's own run: \
         its CPU time outside the DEM core's steps and outside the in-job measurement (frames, telemetry, checkpoints, \
         the join, progress, set-up), and the measurement's, each against the DEM core's CPU time in the same run \
         (thread CPU clocks around the steps and the samples), split into the job's own thread (what a job's \
         wall time pays when the frame writer has a core of its own) and the other threads (the frame writer: \
         deflate and HDF5). Min / median / max over {repeats} repeats.\n\n\
         | job | job wall (s) | bare wall (s) | against bare, wall | against bare, CPU | **engine overhead, in the run** | on the job's thread | on the writer's | in-job measurement, in the run |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        granjet::build_info::ENGINE_VERSION,
        granjet::PHYSICS_VERSION
    );
    for job in &jobs {
        let name = job.file_stem().unwrap().to_string_lossy().to_string();
        let (mut jw, mut bw, mut ow, mut oc) = (vec![], vec![], vec![], vec![]);
        let (mut split, mut meas, mut own, mut writer) = (vec![], vec![], vec![], vec![]);
        for r in 1..=repeats {
            let dir = work.join(&name);
            let job_run = || {
                std::fs::remove_dir_all(&dir).ok();
                eprintln!("[overhead {name} {r}/{repeats}] job");
                let m = measure(|| whole_job(job, &dir));
                std::fs::remove_dir_all(&dir).ok();
                m
            };
            let bare_run = || {
                eprintln!("[overhead {name} {r}/{repeats}] bare DEM");
                measure(|| bare(job))
            };
            // Alternate which goes first, so that an order effect cancels.
            let ((w1, c1, m1, job), (w2, c2, _, left2)) = if r % 2 == 1 {
                let a = job_run();
                (a, bare_run())
            } else {
                let b = bare_run();
                (job_run(), b)
            };
            assert_eq!(
                job.grains_left, left2,
                "{name}: the job and the bare run end with different grains"
            );
            eprintln!(
                "[overhead {name} {r}/{repeats}] job {w1:.2} s ({c1:.2} s CPU), bare {w2:.2} s ({c2:.2} s CPU)"
            );
            // The split inside the job's own run: its CPU outside the DEM core's steps and
            // outside the measurement, against the DEM core's, both from one run.
            let dem = job
                .dem_cpu
                .expect("one thread: the steps run on the job's thread");
            split.push((c1 - dem - job.measure_cpu) / dem);
            own.push((m1 - dem - job.measure_cpu) / dem);
            writer.push((c1 - m1) / dem);
            meas.push(job.measure_cpu / dem);
            eprintln!(
                "[overhead {name} {r}/{repeats}] in the job: DEM core {dem:.2} s CPU, measurement {:.2} s, the rest {:.3} s ({:.3} s on the job's thread, {:.3} s on the others)",
                job.measure_cpu,
                c1 - dem - job.measure_cpu,
                m1 - dem - job.measure_cpu,
                c1 - m1
            );
            jw.push(w1);
            bw.push(w2);
            ow.push(w1 / w2 - 1.0);
            oc.push(c1 / c2 - 1.0);
        }
        let pct = |v: &[f64]| {
            let (a, m, b) = spread(v);
            format!(
                "**{:.1} %** ({:.1} … {:.1})",
                100.0 * m,
                100.0 * a,
                100.0 * b
            )
        };
        let secs = |v: &[f64]| {
            let (a, m, b) = spread(v);
            format!("{m:.2} ({a:.2} … {b:.2})")
        };
        writeln!(
            md,
            "| `{name}` | {} | {} | {} | {} | {} | {} | {} | {} |",
            secs(&jw),
            secs(&bw),
            pct(&ow),
            pct(&oc),
            pct(&split),
            pct(&own),
            pct(&writer),
            pct(&meas)
        )
        .unwrap();
    }
    print!("{md}");
    let out = root.join("results/bench/overhead.md");
    std::fs::write(&out, &md).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    eprintln!("wrote {}", out.display());
}

/// The whole job, as `granjet job` runs it; returns its report.
fn whole_job(job: &Path, dir: &Path) -> Report {
    let opts = RunOptions {
        quiet: false,
        threads: 1,
        checkpoint_every: None,
    };
    match run_job(job, dir, opts).unwrap_or_else(|e| panic!("{}: {e}", job.display())) {
        Outcome::Done(Some(r)) => r,
        other => panic!("{}: unexpected outcome {other:?}", job.display()),
    }
}

/// The same steps of the bare DEM core; returns the grains left.
fn bare(job: &Path) -> usize {
    let spec = JobSpec::load(job).unwrap_or_else(|e| panic!("{}: {e}", job.display()));
    let scene = Scene::build(&spec, job).unwrap_or_else(|e| panic!("{}: {e}", job.display()));
    let mut sys = scene.system;
    sys.run(scene.steps);
    sys.grains.len()
}
