//! Speed against error: the reference scene at five `Δt/tc` with both
//! integrators, each job's wall time against the error of its binary
//! collisions and of its mesh observables.
//!
//! ```sh
//! nice -n 10 cargo bench --bench accuracy             # all runs (≈ 10 min of one core)
//! nice -n 10 cargo bench --bench accuracy -- --reuse  # reuse finished runs of an earlier call
//! nice -n 10 cargo bench --bench accuracy -- --t-end 150  # a shorter variant (window 90 ≤ t < 150)
//! ```
//!
//! Writes `results/bench/accuracy.md`, `.csv`, `.png` and `.svg`; work files
//! go to `target/accuracy/`. Runs are made one at a time, each on one thread.
//!
//! - Jobs: `campaigns/jobs/reference.toml` (8000 grains, to t = 300, window
//!   180 ≤ t < 300; `--t-end` shortens it) at every `Δt/tc` of [`RATIOS`] with AB2 and velocity
//!   Verlet, and at the default `Δt/tc = 0.02` (AB2) with the seeds of
//!   [`SEEDS`] (seed 1 is the sweep's own run).
//! - Collisions: the phase-scanned worst relative errors of restitution and
//!   contact duration of a head-on collision of two free jet grains
//!   (`tests/common/collision.rs`, as `tests/physics.rs`), worst over the
//!   three species pairs.
//! - Observables: φ, P, Tg, μ* of every fitted mesh (layers a and b, the
//!   rules of `granjet reduce`) from `/observables/meshes`, against the AB2
//!   `Δt/tc = 0.005` run (one common reference), in units of the seed-to-seed
//!   standard deviation at AB2 0.02.

#[path = "../tests/common/mod.rs"]
mod common;

use common::collision::worst_errors;
use common::median;
use granjet::dem::system::Scheme;
use granjet::engine::job::{run_job, RunOptions};
use granjet::engine::run::Outcome;
use granjet::figures::plot::{
    render_png, render_svg, Color, Content, Corner, Figure, Panel, Series, Shape, Style, PALETTE,
};
use granjet::reduce::MIN_GRAIN_SAMPLES;
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use granjet::store::h5md::read_table;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `Δt/tc` swept.
const RATIOS: [f64; 5] = [0.005, 0.01, 0.02, 0.05, 0.1];
/// The reference run: AB2 at this `Δt/tc`, seed 1.
const REF_RATIO: f64 = 0.005;
/// The default `Δt/tc`, at which the seed spread is measured (AB2).
const SEED_RATIO: f64 = 0.02;
/// Seeds of the spread (seed 1 is also the sweep's seed).
const SEEDS: [u64; 5] = [1, 2, 3, 4, 5];
/// The observables compared: column of `/observables/meshes`, label.
const QS: [(&str, &str); 4] = [("phi", "φ"), ("p", "P"), ("tg", "Tg"), ("mu_star", "μ*")];
/// Species pairs of the collision scan (diameters).
const PAIRS: [(f64, f64); 3] = [(1.0, 1.0), (1.0, 0.8), (0.8, 0.8)];

/// The outcome of a job `--report-only` found unfinished.
const NOT_RUN: &str = "not run";

const SCHEMES: [Scheme; 2] = [Scheme::Ab2, Scheme::VelocityVerlet];

fn scheme_name(s: Scheme) -> &'static str {
    match s {
        Scheme::Ab2 => "ab2",
        Scheme::VelocityVerlet => "velocity-verlet",
    }
}

fn scheme_label(s: Scheme) -> &'static str {
    match s {
        Scheme::Ab2 => "AB2",
        Scheme::VelocityVerlet => "velocity Verlet",
    }
}

/// One mesh of a job's `/observables/meshes`.
struct Mesh {
    layer: usize,
    bin: usize,
    grain_samples: f64,
    dxy: f64,
    /// In [`QS`] order.
    q: [f64; 4],
}

/// One job: how long it took and what it measured (or why it stopped).
struct Run {
    scheme: Scheme,
    ratio: f64,
    seed: u64,
    steps: u64,
    wall: f64,
    /// CPU time of the process (user + system) during the job.
    cpu: f64,
    meshes: Result<Vec<Mesh>, String>,
}

/// CPU time (user + system) of this process so far, in seconds.
fn cpu_time() -> f64 {
    // SAFETY: getrusage writes into the zeroed struct it is given.
    let mut u: libc::rusage = unsafe { std::mem::zeroed() };
    unsafe { libc::getrusage(libc::RUSAGE_SELF, &mut u) };
    let t = |v: libc::timeval| v.tv_sec as f64 + 1e-6 * v.tv_usec as f64;
    t(u.ru_utime) + t(u.ru_stime)
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    // `--report-only`: reuse finished runs, run nothing, report the rest as
    // not run (a partial table).
    let report_only = args.iter().any(|a| a == "--report-only");
    let reuse = report_only || args.iter().any(|a| a == "--reuse");
    // `--t-end T`: a shorter variant of the reference scene (window by the
    // same rule, `(0.6 T, T)`); default the reference's own t_end.
    let t_end: Option<f64> = args
        .iter()
        .position(|a| a == "--t-end")
        .map(|k| args[k + 1].parse().expect("--t-end takes a number"));
    let root = PathBuf::from("target/accuracy");
    std::fs::create_dir_all(&root).unwrap();
    std::fs::create_dir_all("results/bench").unwrap();
    let mut base = JobSpec::load(Path::new("campaigns/jobs/reference.toml")).unwrap();
    let reference_t_end = base.run.t_end;
    if let Some(t) = t_end {
        base.run.t_end = t;
    }

    // The jobs, one at a time: the reference and the seeds first, then the
    // rest of the sweep.
    let mut plan = vec![(Scheme::Ab2, REF_RATIO, 1)];
    plan.extend(SEEDS.map(|s| (Scheme::Ab2, SEED_RATIO, s)));
    for scheme in SCHEMES {
        for r in RATIOS {
            if !plan.contains(&(scheme, r, 1)) {
                plan.push((scheme, r, 1));
            }
        }
    }
    let mut runs: Vec<Run> = plan
        .into_iter()
        .map(|(scheme, r, seed)| job(&root, &base, scheme, r, seed, reuse, report_only))
        .collect();
    // Report order: the sweep by integrator and Δt/tc, then the other seeds.
    runs.sort_by(|a, b| {
        (a.seed, scheme_name(a.scheme))
            .cmp(&(b.seed, scheme_name(b.scheme)))
            .then(a.ratio.total_cmp(&b.ratio))
    });

    // Binary collisions.
    let mut coll = Vec::new();
    for scheme in SCHEMES {
        for r in RATIOS {
            let (mut we, mut wt) = (0.0f64, 0.0f64);
            for (da, db) in PAIRS {
                let (e, t, _) = worst_errors(da, db, 1.0, "jet", r, true, scheme_name(scheme));
                we = we.max(e);
                wt = wt.max(t);
            }
            eprintln!(
                "collision {} {r}: |de/e| {we:.3e}, |dtc/tc| {wt:.3e}",
                scheme_name(scheme)
            );
            coll.push((scheme, r, we, wt));
        }
    }

    report(&runs, &coll, base.run.t_end, reference_t_end);
}

/// Run (or, with `reuse`, read back) the reference job with `scheme`, `Δt/tc = r`, `seed`.
fn job(
    root: &Path,
    base: &JobSpec,
    scheme: Scheme,
    r: f64,
    seed: u64,
    reuse: bool,
    report_only: bool,
) -> Run {
    let sname = scheme_name(scheme);
    let dir = root.join(format!("{sname}-{r}-seed{seed}"));
    let out = dir.join("out");
    let done = dir.join("result.txt");
    let mut spec = base.clone();
    spec.name = Some(format!("accuracy {sname} {r} seed {seed}"));
    spec.seed = seed;
    spec.integrator.scheme = scheme;
    spec.integrator.dt_over_tc = r;
    let path = dir.join("job.toml");
    let spec_text = toml::to_string(&spec).unwrap();
    let reusable = reuse
        && done.exists()
        && std::fs::read_to_string(&path).ok().as_deref() == Some(spec_text.as_str());
    if !reusable && report_only {
        return Run {
            scheme,
            ratio: r,
            seed,
            steps: 0,
            wall: f64::NAN,
            cpu: f64::NAN,
            meshes: Err(NOT_RUN.into()),
        };
    }
    if !reusable {
        if dir.exists() {
            std::fs::remove_dir_all(&dir).unwrap();
        }
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(&path, &spec_text).unwrap();
        let start = Instant::now();
        let cpu0 = cpu_time();
        let res = run_job(
            &path,
            &out,
            RunOptions {
                quiet: true,
                threads: 1,
                checkpoint_every: None,
            },
        );
        let wall = start.elapsed().as_secs_f64();
        let cpu = cpu_time() - cpu0;
        let status = match res {
            Ok(Outcome::Done(_)) => "done".to_string(),
            Ok(Outcome::Interrupted { step }) => panic!("interrupted at step {step}"),
            Err(e) => {
                let text = e.to_string();
                assert!(
                    text.contains("numerical health"),
                    "{}: not a health stop: {text}",
                    path.display()
                );
                text.replace('\n', " ")
            }
        };
        std::fs::write(&done, format!("{wall} {cpu}\n{status}\n")).unwrap();
    }
    let text = std::fs::read_to_string(&done).unwrap();
    let mut lines = text.lines();
    let times: Vec<f64> = lines
        .next()
        .unwrap()
        .split(' ')
        .map(|v| v.parse().unwrap())
        .collect();
    let (wall, cpu) = (times[0], times[1]);
    let status = lines.next().unwrap_or("").to_string();
    let steps = Scene::build(&spec, &path).unwrap().steps;
    let meshes = if status == "done" {
        Ok(read_meshes(&out.join("frames.h5")))
    } else {
        Err(status)
    };
    eprintln!(
        "{sname} dt/tc = {r} seed {seed}: {} in {wall:.1} s (cpu {cpu:.1} s){}",
        if meshes.is_ok() { "done" } else { "stopped" },
        if reusable { " (reused)" } else { "" }
    );
    Run {
        scheme,
        ratio: r,
        seed,
        steps,
        wall,
        cpu,
        meshes,
    }
}

fn read_meshes(frames: &Path) -> Vec<Mesh> {
    let t = read_table(frames, "meshes").unwrap();
    let c = |n: &str| t.columns.iter().position(|c| c == n).unwrap();
    let (layer, bin, gs, dxy) = (c("layer"), c("bin"), c("grain_samples"), c("dxy"));
    let qi = QS.map(|(n, _)| c(n));
    t.rows
        .iter()
        .map(|row| Mesh {
            layer: row[layer] as usize,
            bin: row[bin] as usize,
            grain_samples: row[gs],
            dxy: row[dxy],
            q: qi.map(|k| row[k]),
        })
        .collect()
}

/// Per quantity: median and max over the fitted meshes of `|x − x_ref|/σ`,
/// and the mean of the signed `(x − x_ref)/σ`.
#[derive(Clone, Copy, Debug)]
struct QErr {
    median: f64,
    max: f64,
    bias: f64,
}

/// The error of `m` against `reference` over the meshes `fit` (indices into
/// the table), in units of `sigma[mesh][q]`.
fn errors(m: &[Mesh], reference: &[Mesh], fit: &[usize], sigma: &[[f64; 4]]) -> [QErr; 4] {
    std::array::from_fn(|q| {
        let d: Vec<f64> = fit
            .iter()
            .map(|&k| {
                assert_eq!(
                    (m[k].layer, m[k].bin),
                    (reference[k].layer, reference[k].bin)
                );
                (m[k].q[q] - reference[k].q[q]) / sigma[k][q]
            })
            .collect();
        let a: Vec<f64> = d.iter().map(|x| x.abs()).collect();
        QErr {
            median: median(&a),
            max: a.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            bias: d.iter().sum::<f64>() / d.len() as f64,
        }
    })
}

/// The largest of the four medians: the run's observable error.
fn worst_median(e: &[QErr; 4]) -> f64 {
    e.iter().map(|x| x.median).fold(f64::NEG_INFINITY, f64::max)
}

/// Indices of the points (x, y) on the Pareto front (both minimised), by x.
fn pareto(points: &[(f64, f64)]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len())
        .filter(|&k| points[k].0.is_finite() && points[k].1.is_finite() && points[k].1 > 0.0)
        .collect();
    idx.sort_by(|&a, &b| points[a].0.total_cmp(&points[b].0));
    let mut best = f64::INFINITY;
    let mut front = Vec::new();
    for k in idx {
        if points[k].1 < best {
            best = points[k].1;
            front.push(k);
        }
    }
    front
}

fn machine_note() -> String {
    format!(
        "Engine `{}`, `PHYSICS_VERSION` {}; one job at a time on one thread (`nice -n 10`, on a 2-core machine shared with other work: wall times are indicative only).",
        granjet::build_info::ENGINE_VERSION,
        granjet::PHYSICS_VERSION
    )
}

fn write(path: &str, bytes: &[u8]) {
    std::fs::write(path, bytes).unwrap();
    eprintln!("wrote {path}");
}

fn fmt_e(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.2}")
    } else {
        "—".into()
    }
}

fn report(runs: &[Run], coll: &[(Scheme, f64, f64, f64)], t_end: f64, reference_t_end: f64) {
    let window = [0.6 * t_end, t_end];
    let find = |s: Scheme, r: f64, seed: u64| {
        runs.iter()
            .find(|x| x.scheme == s && x.ratio == r && x.seed == seed)
            .unwrap()
    };
    let reference = find(Scheme::Ab2, REF_RATIO, 1)
        .meshes
        .as_ref()
        .expect("the reference run (AB2, Δt/tc = 0.005) completed");
    let seeds: Vec<&Vec<Mesh>> = SEEDS
        .iter()
        .map(|&s| {
            find(Scheme::Ab2, SEED_RATIO, s)
                .meshes
                .as_ref()
                .expect("the seed runs (AB2, Δt/tc = 0.02) completed")
        })
        .collect();

    // The fitted meshes, as `granjet reduce` selects them, over the seed runs
    // and the reference: layers a and b, ≥ MIN_GRAIN_SAMPLES grain samples,
    // P > 0, Dxy ≠ 0 and every compared quantity finite.
    let all: Vec<&Vec<Mesh>> = seeds.iter().copied().chain([reference]).collect();
    let fit: Vec<usize> = (0..reference.len())
        .filter(|&k| {
            all.iter().all(|m| {
                let x = &m[k];
                x.layer < 2
                    && x.grain_samples >= MIN_GRAIN_SAMPLES
                    && x.q[1] > 0.0
                    && x.dxy != 0.0
                    && x.q.iter().all(|v| v.is_finite())
            })
        })
        .collect();
    let n_seed = seeds.len() as f64;
    let sigma: Vec<[f64; 4]> = (0..reference.len())
        .map(|k| {
            std::array::from_fn(|q| {
                let v: Vec<f64> = seeds.iter().map(|m| m[k].q[q]).collect();
                let mean = v.iter().sum::<f64>() / n_seed;
                (v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n_seed - 1.0)).sqrt()
            })
        })
        .collect();
    let layers = |l: usize| fit.iter().filter(|&&k| reference[k].layer == l).count();

    // Rows: the sweep, then the other seeds.
    struct Row<'a> {
        run: &'a Run,
        role: &'static str,
        coll: Option<(f64, f64)>,
        err: Option<[QErr; 4]>,
    }
    let mut rows: Vec<Row> = Vec::new();
    for run in runs {
        let role = if run.seed != 1 {
            "seed"
        } else if run.scheme == Scheme::Ab2 && run.ratio == REF_RATIO {
            "reference"
        } else {
            "sweep"
        };
        let c = coll
            .iter()
            .find(|c| c.0 == run.scheme && c.1 == run.ratio && run.seed == 1)
            .map(|c| (c.2, c.3));
        let err = run
            .meshes
            .as_ref()
            .ok()
            .map(|m| errors(m, reference, &fit, &sigma));
        rows.push(Row {
            run,
            role,
            coll: c,
            err,
        });
    }
    let passes = |r: &Row| {
        r.err
            .as_ref()
            .is_some_and(|e| e.iter().all(|q| q.median < 1.0))
    };
    // Per integrator: the largest Δt/tc at which it and every smaller one pass.
    let headline = |s: Scheme| -> (Option<f64>, Option<f64>) {
        let sweep: Vec<&Row> = rows
            .iter()
            .filter(|r| {
                r.run.scheme == s
                    && r.run.seed == 1
                    && r.run.meshes.as_ref().err().is_none_or(|m| m != NOT_RUN)
            })
            .collect();
        let mut monotone = None;
        for r in &sweep {
            if passes(r) {
                monotone = Some(r.run.ratio);
            } else {
                break;
            }
        }
        let largest = sweep
            .iter()
            .filter(|r| passes(r))
            .map(|r| r.run.ratio)
            .next_back();
        (monotone, largest)
    };
    let seed_rows: Vec<&Row> = rows.iter().filter(|r| r.role == "seed").collect();
    let seed_floor: Vec<f64> = (0..4)
        .map(|q| {
            median(
                &seed_rows
                    .iter()
                    .map(|r| r.err.unwrap()[q].median)
                    .collect::<Vec<_>>(),
            )
        })
        .collect();

    // CSV.
    let mut csv = String::from(
        "scheme,dt_over_tc,seed,role,outcome,steps,wall_s,cpu_s,restitution_rel_err_worst,duration_rel_err_worst",
    );
    for (q, _) in QS {
        let _ = write!(csv, ",{q}_median,{q}_max,{q}_bias");
    }
    csv.push_str(",fitted_meshes,all_medians_below_1,message\n");
    for r in &rows {
        let _ = write!(
            csv,
            "{},{},{},{},{},{},{:.2},{:.2}",
            scheme_name(r.run.scheme),
            r.run.ratio,
            r.run.seed,
            r.role,
            match &r.run.meshes {
                Ok(_) => "completed",
                Err(m) if m == NOT_RUN => NOT_RUN,
                Err(_) => "numerical-health error",
            },
            r.run.steps,
            r.run.wall,
            r.run.cpu
        );
        match r.coll {
            Some((e, t)) => {
                let _ = write!(csv, ",{e:e},{t:e}");
            }
            None => csv.push_str(",,"),
        }
        for q in 0..4 {
            match &r.err {
                Some(e) => {
                    let _ = write!(csv, ",{},{},{}", e[q].median, e[q].max, e[q].bias);
                }
                None => csv.push_str(",,,"),
            }
        }
        let msg = r.run.meshes.as_ref().err().cloned().unwrap_or_default();
        let _ = writeln!(
            csv,
            ",{},{},\"{}\"",
            fit.len(),
            passes(r),
            msg.replace('"', "'")
        );
    }
    write("results/bench/accuracy.csv", csv.as_bytes());

    // Markdown.
    let mut md = String::from("# Speed against error: Δt/tc and the integrator\n\n");
    let missing = runs
        .iter()
        .filter(|r| r.meshes.as_ref().err().is_some_and(|m| m == NOT_RUN))
        .count();
    if missing > 0 {
        let _ = writeln!(
            md,
            "**Partial table: {missing} of the {} jobs were not run** (marked below); the headline covers the runs made.\n",
            runs.len()
        );
    }
    let (ab2_mono, ab2_any) = headline(Scheme::Ab2);
    let (vv_mono, vv_any) = headline(Scheme::VelocityVerlet);
    let show = |v: Option<f64>| {
        v.map(|x| x.to_string())
            .unwrap_or_else(|| "none of the sweep".into())
    };
    let _ = writeln!(
        md,
        "**The largest Δt/tc at which every observable's error stays below the seed spread is {} with AB2 and {} with velocity Verlet** \
         (criterion: for each of φ, P, Tg and μ*, the median over the {} fitted meshes of |x − x_ref|/σ_seed is below 1, \
         at that Δt/tc and at every smaller one of the sweep; the sweep's largest Δt/tc is {}).{}\n",
        show(ab2_mono),
        show(vv_mono),
        fit.len(),
        RATIOS[RATIOS.len() - 1],
        if ab2_any != ab2_mono || vv_any != vv_mono {
            format!(
                " Without the condition on the smaller Δt/tc: {} (AB2), {} (velocity Verlet).",
                show(ab2_any),
                show(vv_any)
            )
        } else {
            String::new()
        }
    );
    let _ = writeln!(
        md,
        "For scale, the same measure for a change of seed alone (seeds {} at AB2, Δt/tc = {SEED_RATIO}, against the same reference) has medians {}: \
         two independent realizations differ by √2 σ, so a change of Δt that only decorrelates the chaotic flow, \
         without a systematic shift, is expected there (√2 × 0.674 ≈ 0.95 for Gaussian scatter).\n",
        SEEDS[1..].iter().map(|s| s.to_string()).collect::<Vec<_>>().join(", "),
        QS.iter()
            .zip(&seed_floor)
            .map(|((_, l), v)| format!("{l} {v:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    md.push_str("## Method\n\n");
    let _ = writeln!(
        md,
        "- **Scene**: `campaigns/jobs/reference.toml` unchanged but for the integrator, Δt/tc and seed{}: bi-disperse, frictionless, \
         φ̃0 = 0.9, 8000 jet grains, tc = 0.1, e = 0.75, to t = {t_end}, measurement window {} ≤ t < {} sampled every 0.5 d/u0 \
         (the job defaults). Δt/tc ∈ {{{}}} with AB2 (`ab2`) and velocity Verlet (`velocity-verlet`), seed 1; \
         and seeds {} at AB2, Δt/tc = {SEED_RATIO} (seed 1 is the sweep's run).",
        if t_end == reference_t_end {
            String::new()
        } else {
            format!(
                " and **a shorter run, t_end = {t_end} instead of {reference_t_end}** (the window by the same rule, (0.6 T, T))"
            )
        },
        window[0],
        window[1],
        RATIOS.map(|r| r.to_string()).join(", "),
        SEEDS.map(|s| s.to_string()).join(", ")
    );
    let _ = writeln!(
        md,
        "- **Wall time**: the whole job (`run_job`: scene build, stepping, measurement, frames every 10 d/u0, checkpoints every 20 d/u0, \
         telemetry, joining the products), one job at a time, one thread; in brackets the CPU time (user + system) of the \
         process over the job, less sensitive to other load. {}",
        machine_note()
    );
    md.push_str(
        "- **Binary collisions**: `tests/common/collision.rs`, the code of the physics tests: two free jet grains of mass 1 \
         (kn = 498, ηn = 2.88: tc = 0.1, e = 0.75) meet head-on; contact start and end are interpolated `δ = 0` crossings. \
         The scan puts the contact start at 16 phases between two steps, and repeats it for 8 values of tc/Δt lowered by j/8 \
         of a step (so the exit phase varies too; Δt is then up to 1/(1 − 0.875 Δt/tc) of nominal). Reported: the worst |Δe/e| \
         and |Δtc/tc| against the analytic values of model.md, worst over the three species pairs (d = 1, 1; 1, 0.8; 0.8, 0.8).\n",
    );
    let _ = writeln!(
        md,
        "- **Mesh observables**: φ, P, Tg and μ* of each mesh over the whole window, as the in-job measurement writes them to \
         `frames.h5` `/observables/meshes` (what `granjet reduce` reads). Reference: **the AB2 Δt/tc = {REF_RATIO} run (seed 1), one \
         reference for both integrators**. σ_seed: per mesh and quantity, the standard deviation (n − 1) over the {} seeds at AB2, \
         Δt/tc = {SEED_RATIO}. Meshes compared: those `granjet reduce` fits, over the seed runs and the reference: layers a and b, \
         at least {MIN_GRAIN_SAMPLES} grain samples, P > 0, Dxy ≠ 0, all four quantities finite: {} meshes ({} in a, {} in b). \
         Per quantity: the **median** over these meshes of |x − x_ref|/σ_seed (the criterion), the **max**, and the mean of the \
         signed (x − x_ref)/σ_seed (**bias**, a systematic shift shows here).",
        SEEDS.len(),
        fit.len(),
        layers(0),
        layers(1)
    );
    md.push_str(
        "- Runs stopped by the numerical-health checks would be listed as such, without numbers.\n\n",
    );
    md.push_str("## Table\n\n");
    md.push_str("Each observable cell: median / max (bias) of (x − x_ref)/σ_seed over the fitted meshes.\n\n");
    md.push_str("| integrator | Δt/tc | seed | outcome | steps | wall (CPU) | worst ‖Δe/e‖ | worst ‖Δtc/tc‖ |");
    for (_, l) in QS {
        let _ = write!(md, " {l} |");
    }
    md.push_str(" all medians < 1 |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        let outcome = match &r.run.meshes {
            Ok(_) if r.role == "reference" => "completed (reference)".to_string(),
            Ok(_) => "completed".to_string(),
            Err(m) if m == NOT_RUN => "**not run** (partial table)".to_string(),
            Err(m) => format!("numerical-health error: `{}`", m.replace('|', "/")),
        };
        let _ = write!(
            md,
            "| {} | {} | {} | {outcome} | {} | {:.1} s ({:.1} s) | {} | {} |",
            scheme_label(r.run.scheme),
            r.run.ratio,
            r.run.seed,
            r.run.steps,
            r.run.wall,
            r.run.cpu,
            r.coll
                .map(|c| format!("{:.3} %", 100.0 * c.0))
                .unwrap_or_else(|| "(as seed 1)".into()),
            r.coll
                .map(|c| format!("{:.4} %", 100.0 * c.1))
                .unwrap_or_else(|| "(as seed 1)".into()),
        );
        for q in 0..4 {
            match (&r.err, r.role) {
                (Some(_), "reference") => md.push_str(" 0 (reference) |"),
                (Some(e), _) => {
                    let _ = write!(
                        md,
                        " {} / {} ({:+.2}) |",
                        fmt_e(e[q].median),
                        fmt_e(e[q].max),
                        e[q].bias
                    );
                }
                (None, _) => md.push_str(" — |"),
            }
        }
        let _ = writeln!(
            md,
            " {} |",
            match (&r.err, r.role) {
                (_, "reference") => "—",
                (Some(_), _) if passes(r) => "yes",
                (Some(_), _) => "**no**",
                (None, _) => "—",
            }
        );
    }
    let _ = write!(
        md,
        "\nFigure: `accuracy.png` (and `.svg`): wall time against the observable error (the largest of the four medians) and \
         against the worst restitution error, both integrators, with the Pareto front over all runs. Data: `accuracy.csv`.\n\n\
         Rerun: `nice -n 10 cargo bench --bench accuracy` (the jobs above took {:.1} min of wall time in total here; \
         `-- --reuse` reuses the finished runs in `target/accuracy/`).\n",
        runs.iter()
            .map(|r| r.wall)
            .filter(|w| w.is_finite())
            .sum::<f64>()
            / 60.0
    );
    write("results/bench/accuracy.md", md.as_bytes());

    // Figure.
    let sweep: Vec<&Row> = rows.iter().filter(|r| r.role != "seed").collect();
    let obs: Vec<(f64, f64)> = sweep
        .iter()
        .map(|r| match (&r.err, r.role) {
            (Some(e), "sweep") => (r.run.wall, worst_median(e)),
            _ => (r.run.wall, f64::NAN),
        })
        .collect();
    let rest: Vec<(f64, f64)> = sweep
        .iter()
        .map(|r| {
            let c = r.coll.map(|c| 100.0 * c.0).unwrap_or(f64::NAN);
            if r.run.meshes.is_ok() {
                (r.run.wall, c)
            } else {
                (f64::NAN, c)
            }
        })
        .collect();
    let walls: Vec<f64> = rows
        .iter()
        .map(|r| r.run.wall)
        .filter(|w| *w > 0.0)
        .collect();
    let (wmin, wmax) = (
        walls.iter().cloned().fold(f64::INFINITY, f64::min) / 1.3,
        walls.iter().cloned().fold(0.0, f64::max) * 1.3,
    );
    let by_scheme = |pts: &[(f64, f64)], s: Scheme| -> Vec<(f64, f64)> {
        sweep
            .iter()
            .zip(pts)
            .filter(|(r, _)| r.run.scheme == s)
            .map(|(_, p)| *p)
            .collect()
    };
    let front = |pts: &[(f64, f64)]| -> Series {
        Series::new(
            "Pareto front",
            Style::Line {
                color: Color(0, 0, 0),
                dashed: true,
            },
            pareto(pts).into_iter().map(|k| pts[k]).collect(),
        )
    };
    let styles = [
        (Scheme::Ab2, PALETTE[0], Shape::Circle),
        (Scheme::VelocityVerlet, PALETTE[1], Shape::Square),
    ];
    let mut s1: Vec<Series> = styles
        .iter()
        .map(|&(s, color, shape)| {
            Series::new(
                format!("{} (Δt/tc 0.1 … 0.005, left to right)", scheme_label(s)),
                Style::MarkersAndLine { color, shape },
                by_scheme(&obs, s),
            )
        })
        .collect();
    s1.push(Series::new(
        format!(
            "AB2 {SEED_RATIO}, seeds {} (a new seed only)",
            SEEDS[1..]
                .iter()
                .map(|s| s.to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ),
        Style::Markers {
            color: PALETTE[2],
            shape: Shape::Triangle,
        },
        seed_rows
            .iter()
            .map(|r| (r.run.wall, worst_median(r.err.as_ref().unwrap())))
            .collect(),
    ));
    s1.push(Series::new(
        "error = seed spread σ_seed",
        Style::Line {
            color: Color(120, 120, 120),
            dashed: true,
        },
        vec![(wmin, 1.0), (wmax, 1.0)],
    ));
    s1.push(front(&obs));
    let mut p1 = Panel::new(
        "Mesh observables (reference: AB2, Δt/tc = 0.005)",
        "wall time of the job (s)",
        "largest over φ, P, Tg, μ* of median |x − x_ref|/σ_seed",
        Content::Series(s1),
    );
    p1.x_log = true;
    p1.y_log = true;
    p1.x_range = Some((wmin, wmax));
    p1.legend = Some(Corner::LowerLeft);

    let mut s2: Vec<Series> = styles
        .iter()
        .map(|&(s, color, shape)| {
            Series::new(
                format!("{} (Δt/tc 0.1 … 0.005, left to right)", scheme_label(s)),
                Style::MarkersAndLine { color, shape },
                by_scheme(&rest, s),
            )
        })
        .collect();
    s2.push(front(&rest));
    let mut p2 = Panel::new(
        "Binary collision (phase-scanned worst case)",
        "wall time of the job (s)",
        "worst |Δe/e| (%)",
        Content::Series(s2),
    );
    p2.x_log = true;
    p2.y_log = true;
    p2.x_range = Some((wmin, wmax));
    p2.legend = Some(Corner::LowerLeft);

    let fig = Figure {
        width: 1600,
        height: 700,
        title: Some(format!(
            "Speed against error: reference scene (8000 grains, to t = {t_end}), one thread"
        )),
        rows: 1,
        cols: 2,
        panels: vec![p1, p2],
    };
    write(
        "results/bench/accuracy.svg",
        render_svg(&fig).unwrap().as_bytes(),
    );
    write("results/bench/accuracy.png", &render_png(&fig).unwrap());
}
