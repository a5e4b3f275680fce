//! Speed against error: the reference scene at five `Δt/tc` with both
//! integrators, five seeds each, each setting's CPU time against the error
//! of its binary collisions and of its mesh observables.
//!
//! ```sh
//! nice -n 10 cargo bench --bench accuracy             # all 50 runs (≈ 17 min of CPU)
//! nice -n 10 cargo bench --bench accuracy -- --reuse  # reuse finished runs of an earlier call
//! nice -n 10 cargo bench --bench accuracy -- --t-end 150  # a shorter variant (window 90 ≤ t < 150)
//! ```
//!
//! Writes `results/bench/accuracy.md`, `.csv`, `.png` and `.svg`; work files
//! go to `target/accuracy/`. Runs are made one at a time, each on one thread.
//!
//! - Jobs: `campaigns/jobs/reference.toml` (8000 grains, to t = 300, window
//!   180 ≤ t < 300; `--t-end` shortens it) at every `Δt/tc` of [`RATIOS`]
//!   with AB2 and velocity Verlet, each with the seeds of [`SEEDS`].
//! - Collisions: the phase-scanned worst relative errors of restitution and
//!   contact duration of a head-on collision of two free jet grains
//!   (`tests/common/collision.rs`, as `tests/physics.rs`), worst over the
//!   three species pairs.
//! - Observables: φ, P, Tg, μ* of every fitted mesh (layers a and b, the
//!   rules of `granjet reduce`) from `/observables/meshes`, averaged over the
//!   seeds of a setting; the shift of that mean from the AB2
//!   `Δt/tc = 0.005` mean (one common reference), in units of the
//!   seed-to-seed standard deviation pooled over the settings.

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
use granjet::store::frames::read::read_table;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The `Δt/tc` swept.
const RATIOS: [f64; 5] = [0.005, 0.01, 0.02, 0.05, 0.1];
/// The reference run: AB2 at this `Δt/tc`, seed 1.
const REF_RATIO: f64 = 0.005;
/// The seeds of every setting.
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
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    const USAGE: &str =
        "usage: cargo bench --bench accuracy -- [--reuse] [--report-only] [--t-end T] \
                         (writes results/bench/accuracy.{md,csv,png,svg})";
    let mut rest = args.iter();
    while let Some(a) = rest.next() {
        match a.as_str() {
            "--help" | "-h" => {
                println!("{USAGE}");
                return;
            }
            "--reuse" | "--report-only" => {}
            "--t-end" if rest.next().is_some_and(|v| v.parse::<f64>().is_ok()) => {}
            _ => {
                eprintln!("accuracy: unknown or incomplete argument `{a}`\n{USAGE}");
                std::process::exit(2);
            }
        }
    }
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

    // The jobs, one at a time: every seed of every setting, the reference
    // setting first.
    let mut settings = vec![(Scheme::Ab2, REF_RATIO)];
    for scheme in SCHEMES {
        for r in RATIOS {
            if !settings.contains(&(scheme, r)) {
                settings.push((scheme, r));
            }
        }
    }
    let total = settings.len() * SEEDS.len();
    let mut runs: Vec<Run> = Vec::with_capacity(total);
    for &(scheme, r) in &settings {
        for seed in SEEDS {
            eprint!("[{}/{total}] ", runs.len() + 1);
            runs.push(job(&root, &base, scheme, r, seed, reuse, report_only));
        }
    }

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

/// Per quantity: median and max over the fitted meshes of `|Δ|/σ`, and the
/// mean of the signed `Δ/σ`, where `Δ` is the shift of the ensemble mean.
#[derive(Clone, Copy, Debug)]
struct QErr {
    median: f64,
    max: f64,
    bias: f64,
}

/// The shift of the ensemble means `mean` from `reference` over the meshes
/// `fit` (indices into the tables), in units of `sigma[mesh][q]`.
fn errors(
    mean: &[[f64; 4]],
    reference: &[[f64; 4]],
    fit: &[usize],
    sigma: &[[f64; 4]],
) -> [QErr; 4] {
    std::array::from_fn(|q| {
        let d: Vec<f64> = fit
            .iter()
            .map(|&k| (mean[k][q] - reference[k][q]) / sigma[k][q])
            .collect();
        let a: Vec<f64> = d.iter().map(|x| x.abs()).collect();
        QErr {
            median: median(&a),
            max: a.iter().cloned().fold(f64::NEG_INFINITY, f64::max),
            bias: d.iter().sum::<f64>() / d.len() as f64,
        }
    })
}

/// The largest of the four medians: the setting's observable error.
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

/// One setting of the sweep (integrator, `Δt/tc`) and its runs, one per seed.
struct Setting<'a> {
    scheme: Scheme,
    ratio: f64,
    runs: Vec<&'a Run>,
}

impl Setting<'_> {
    fn is_reference(&self) -> bool {
        self.scheme == Scheme::Ab2 && self.ratio == REF_RATIO
    }

    /// The meshes of every seed, if every seed completed.
    fn meshes(&self) -> Option<Vec<&Vec<Mesh>>> {
        self.runs.iter().map(|r| r.meshes.as_ref().ok()).collect()
    }

    /// Median over the seeds of a per-run time.
    fn median_of(&self, f: impl Fn(&Run) -> f64) -> f64 {
        let v: Vec<f64> = self
            .runs
            .iter()
            .map(|r| f(r))
            .filter(|x| x.is_finite())
            .collect();
        if v.is_empty() {
            f64::NAN
        } else {
            median(&v)
        }
    }

    fn outcome(&self) -> String {
        let n = self.runs.len();
        let not_run = self
            .runs
            .iter()
            .filter(|r| r.meshes.as_ref().err().is_some_and(|m| m == NOT_RUN))
            .count();
        let stopped: Vec<&String> = self
            .runs
            .iter()
            .filter_map(|r| r.meshes.as_ref().err())
            .filter(|m| *m != NOT_RUN)
            .collect();
        if let Some(m) = stopped.first() {
            format!(
                "numerical-health error in {} of {n} seeds: `{}`",
                stopped.len(),
                m.replace('|', "/")
            )
        } else if not_run > 0 {
            format!("**{not_run} of {n} seeds not run** (partial table)")
        } else if self.is_reference() {
            format!("completed, {n} seeds (reference)")
        } else {
            format!("completed, {n} seeds")
        }
    }
}

/// Per mesh and quantity, the mean over `m`.
fn ensemble_mean(m: &[&Vec<Mesh>]) -> Vec<[f64; 4]> {
    (0..m[0].len())
        .map(|k| {
            std::array::from_fn(|q| {
                assert!(m
                    .iter()
                    .all(|x| (x[k].layer, x[k].bin) == (m[0][k].layer, m[0][k].bin)));
                m.iter().map(|x| x[k].q[q]).sum::<f64>() / m.len() as f64
            })
        })
        .collect()
}

fn report(runs: &[Run], coll: &[(Scheme, f64, f64, f64)], t_end: f64, reference_t_end: f64) {
    let window = [0.6 * t_end, t_end];
    let n_seeds = SEEDS.len();
    // The settings, by integrator and Δt/tc.
    let mut settings: Vec<Setting> = Vec::new();
    for scheme in SCHEMES {
        for r in RATIOS {
            settings.push(Setting {
                scheme,
                ratio: r,
                runs: runs
                    .iter()
                    .filter(|x| x.scheme == scheme && x.ratio == r)
                    .collect(),
            });
        }
    }
    let reference_setting = settings.iter().find(|s| s.is_reference()).unwrap();
    let reference_runs = reference_setting
        .meshes()
        .expect("every seed of the reference setting (AB2, Δt/tc = 0.005) completed");
    let reference = ensemble_mean(&reference_runs);
    let complete: Vec<(&Setting, Vec<&Vec<Mesh>>)> = settings
        .iter()
        .filter_map(|s| s.meshes().map(|m| (s, m)))
        .collect();

    // The fitted meshes, as `granjet reduce` selects them, in every run of
    // every completed setting: layers a and b, ≥ MIN_GRAIN_SAMPLES grain
    // samples, P > 0, Dxy ≠ 0 and every compared quantity finite.
    let fit: Vec<usize> = (0..reference.len())
        .filter(|&k| {
            complete.iter().flat_map(|(_, m)| m.iter()).all(|m| {
                let x = &m[k];
                x.layer < 2
                    && x.grain_samples >= MIN_GRAIN_SAMPLES
                    && x.q[1] > 0.0
                    && x.dxy != 0.0
                    && x.q.iter().all(|v| v.is_finite())
            })
        })
        .collect();
    let layers = |l: usize| {
        fit.iter()
            .filter(|&&k| reference_runs[0][k].layer == l)
            .count()
    };
    // σ_seed: the seed-to-seed standard deviation, pooled over the completed
    // settings (each about its own mean, so a systematic shift does not
    // enter it).
    let dof = (complete.len() * (n_seeds - 1)) as f64;
    let sigma: Vec<[f64; 4]> = (0..reference.len())
        .map(|k| {
            std::array::from_fn(|q| {
                let ss: f64 = complete
                    .iter()
                    .map(|(_, m)| {
                        let mean = m.iter().map(|x| x[k].q[q]).sum::<f64>() / m.len() as f64;
                        m.iter().map(|x| (x[k].q[q] - mean).powi(2)).sum::<f64>()
                    })
                    .sum();
                (ss / dof).sqrt()
            })
        })
        .collect();
    // With no systematic shift, Δ/σ of two independent n-seed means is
    // N(0, 2/n): the median of |Δ|/σ is then 0.674·√(2/n).
    let floor = 0.674 * (2.0 / n_seeds as f64).sqrt();

    struct Row<'a> {
        setting: &'a Setting<'a>,
        coll: (f64, f64),
        err: Option<[QErr; 4]>,
    }
    let rows: Vec<Row> = settings
        .iter()
        .map(|s| {
            let c = coll
                .iter()
                .find(|c| c.0 == s.scheme && c.1 == s.ratio)
                .map(|c| (c.2, c.3))
                .unwrap();
            let err = s
                .meshes()
                .map(|m| errors(&ensemble_mean(&m), &reference, &fit, &sigma));
            Row {
                setting: s,
                coll: c,
                err,
            }
        })
        .collect();
    let passes = |r: &Row| {
        r.err
            .as_ref()
            .is_some_and(|e| e.iter().all(|q| q.median < 1.0))
    };
    // Per integrator: the largest Δt/tc at which it and every smaller one pass.
    let headline = |s: Scheme| -> (Option<f64>, Option<f64>) {
        let sweep: Vec<&Row> = rows.iter().filter(|r| r.setting.scheme == s).collect();
        let mut monotone = None;
        for r in &sweep {
            if passes(r) {
                monotone = Some(r.setting.ratio);
            } else {
                break;
            }
        }
        let largest = sweep
            .iter()
            .filter(|r| passes(r))
            .map(|r| r.setting.ratio)
            .next_back();
        (monotone, largest)
    };

    // CSV: one line per run, with its setting's errors.
    let mut csv = String::from(
        "scheme,dt_over_tc,seed,outcome,steps,wall_s,cpu_s,restitution_rel_err_worst,duration_rel_err_worst",
    );
    for (q, _) in QS {
        let _ = write!(csv, ",{q}_median,{q}_max,{q}_bias");
    }
    csv.push_str(",fitted_meshes,all_medians_below_1,message\n");
    for r in &rows {
        for run in &r.setting.runs {
            let _ = write!(
                csv,
                "{},{},{},{},{},{:.2},{:.2},{:e},{:e}",
                scheme_name(run.scheme),
                run.ratio,
                run.seed,
                match &run.meshes {
                    Ok(_) => "completed",
                    Err(m) if m == NOT_RUN => NOT_RUN,
                    Err(_) => "numerical-health error",
                },
                run.steps,
                run.wall,
                run.cpu,
                r.coll.0,
                r.coll.1
            );
            for q in 0..4 {
                match &r.err {
                    Some(e) => {
                        let _ = write!(csv, ",{},{},{}", e[q].median, e[q].max, e[q].bias);
                    }
                    None => csv.push_str(",,,"),
                }
            }
            let msg = run.meshes.as_ref().err().cloned().unwrap_or_default();
            let _ = writeln!(
                csv,
                ",{},{},\"{}\"",
                fit.len(),
                passes(r),
                msg.replace('"', "'")
            );
        }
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
            "**Partial table: {missing} of the {} jobs were not run** (marked below); the headline covers the settings whose seeds all ran.\n",
            runs.len()
        );
    }
    let (ab2_mono, ab2_any) = headline(Scheme::Ab2);
    let (vv_mono, vv_any) = headline(Scheme::VelocityVerlet);
    let largest_ratio = RATIOS[RATIOS.len() - 1];
    let show = |v: Option<f64>| match v {
        Some(x) if x == largest_ratio => format!("{x}, the largest of the sweep,"),
        Some(x) => x.to_string(),
        None => "none of the sweep".into(),
    };
    let _ = writeln!(
        md,
        "**The largest Δt/tc at which every observable's error stays below the seed spread is {}** \
         (criterion: for each of φ, P, Tg and μ*, the median over the {} fitted meshes of |Δ|/σ_seed is below 1, where Δ is the shift \
         of the {n_seeds}-seed ensemble mean from the reference's; at that Δt/tc and at every smaller one of the sweep; the sweep's \
         largest Δt/tc is {}).{}\n",
        if ab2_mono == vv_mono {
            format!("{} with both integrators", show(ab2_mono))
        } else {
            format!("{} with AB2 and {} with velocity Verlet", show(ab2_mono), show(vv_mono))
        },
        fit.len(),
        largest_ratio,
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
        "For scale: with no systematic shift at all, the difference of two independent {n_seeds}-seed means is N(0, 2σ²/{n_seeds}), \
         so the median of |Δ|/σ_seed is expected at 0.674·√(2/{n_seeds}) = {floor:.2} (the noise floor of this measure, dotted in \
         the figure). Every setting is compared with the same reference ensemble, whose own mean is off by about σ/√{n_seeds} \
         per mesh: that part of Δ is common to all the rows, and shows as a bias of the same sign in most of them.\n"
    );
    md.push_str("## Method\n\n");
    let _ = writeln!(
        md,
        "- **Scene**: `campaigns/jobs/reference.toml` unchanged but for the integrator, Δt/tc and seed{}: bi-disperse, frictionless, \
         φ̃0 = 0.9, 8000 jet grains, tc = 0.1, e = 0.75, to t = {t_end}, measurement window {} ≤ t < {} sampled every 0.5 d/u0 \
         (the job defaults). Δt/tc ∈ {{{}}} with AB2 (`ab2`) and velocity Verlet (`velocity-verlet`), each with seeds {}.",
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
        "- **Time**: the whole job (`run_job`: scene build, stepping, measurement, frames every 10 d/u0, checkpoints every 20 d/u0, \
         telemetry, joining the products), one job at a time on one thread; the CPU time (user + system, all threads of the \
         process, so the writer thread too) over the job, median over the seeds, and in brackets the median wall time. CPU time \
         is the measure of cost here: it is far less sensitive than wall time to other load on the machine. {}",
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
         `frames.h5` `/observables/meshes` (what `granjet reduce` reads). Per setting, the mean over its {n_seeds} seeds. \
         Reference: **the AB2 Δt/tc = {REF_RATIO} ensemble, one reference for both integrators**. σ_seed: per mesh and quantity, \
         the seed-to-seed standard deviation pooled over the completed settings (each run about its own setting's mean, so a \
         systematic shift does not enter it; {dof} degrees of freedom). Meshes compared: those `granjet reduce` fits, in every run \
         of every completed setting: layers a and b, at least {MIN_GRAIN_SAMPLES} grain samples, P > 0, Dxy ≠ 0, all four \
         quantities finite: {} meshes ({} in a, {} in b). Per quantity: the **median** over these meshes of |Δ|/σ_seed (the \
         criterion), the **max**, and the mean of the signed Δ/σ_seed (**bias**: a systematic shift shows here).",
        fit.len(),
        layers(0),
        layers(1)
    );
    md.push_str(
        "- Runs stopped by the numerical-health checks are listed as such; their setting gets no observable error.\n\n",
    );
    md.push_str("## Table\n\n");
    md.push_str(
        "Each observable cell: median / max (bias) of Δ/σ_seed over the fitted meshes, Δ the shift of the ensemble mean.\n\n",
    );
    md.push_str(
        "| integrator | Δt/tc | outcome | steps | CPU per job (wall) | worst ‖Δe/e‖ | worst ‖Δtc/tc‖ |",
    );
    for (_, l) in QS {
        let _ = write!(md, " {l} |");
    }
    md.push_str(" all medians < 1 |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in &rows {
        let s = r.setting;
        let _ = write!(
            md,
            "| {} | {} | {} | {} | {:.1} s ({:.1} s) | {:.3} % | {:.4} % |",
            scheme_label(s.scheme),
            s.ratio,
            s.outcome(),
            s.runs[0].steps,
            s.median_of(|x| x.cpu),
            s.median_of(|x| x.wall),
            100.0 * r.coll.0,
            100.0 * r.coll.1,
        );
        for q in 0..4 {
            match &r.err {
                Some(_) if s.is_reference() => md.push_str(" 0 (reference) |"),
                Some(e) => {
                    let _ = write!(
                        md,
                        " {} / {} ({:+.2}) |",
                        fmt_e(e[q].median),
                        fmt_e(e[q].max),
                        e[q].bias
                    );
                }
                None => md.push_str(" — |"),
            }
        }
        let _ = writeln!(
            md,
            " {} |",
            match &r.err {
                _ if s.is_reference() => "—",
                Some(_) if passes(r) => "yes",
                Some(_) => "**no**",
                None => "—",
            }
        );
    }
    let cpu_total: f64 = runs.iter().map(|r| r.cpu).filter(|w| w.is_finite()).sum();
    let _ = write!(
        md,
        "\nFigure: `accuracy.png` (and `.svg`): CPU time per job against the observable error (the largest of the four medians) and \
         against the worst restitution error, both integrators, with the Pareto front over all settings. Data: `accuracy.csv` \
         (one line per run).\n\n\
         Rerun: `nice -n 10 cargo bench --bench accuracy` (the jobs above took {:.1} min of CPU time in total here; \
         `-- --reuse` reuses the finished runs in `target/accuracy/`).\n",
        cpu_total / 60.0
    );
    write("results/bench/accuracy.md", md.as_bytes());

    // Figure: per setting, the median CPU time against its errors.
    let cpu: Vec<f64> = rows
        .iter()
        .map(|r| r.setting.median_of(|x| x.cpu))
        .collect();
    let obs: Vec<(f64, f64)> = rows
        .iter()
        .zip(&cpu)
        .map(|(r, &c)| match &r.err {
            Some(e) if !r.setting.is_reference() => (c, worst_median(e)),
            _ => (c, f64::NAN),
        })
        .collect();
    let rest: Vec<(f64, f64)> = rows
        .iter()
        .zip(&cpu)
        .map(|(r, &c)| (c, 100.0 * r.coll.0))
        .collect();
    let finite: Vec<f64> = cpu.iter().cloned().filter(|w| *w > 0.0).collect();
    let (tmin, tmax) = (
        finite.iter().cloned().fold(f64::INFINITY, f64::min) / 1.3,
        finite.iter().cloned().fold(0.0, f64::max) * 1.3,
    );
    let by_scheme = |pts: &[(f64, f64)], s: Scheme| -> Vec<(f64, f64)> {
        rows.iter()
            .zip(pts)
            .filter(|(r, _)| r.setting.scheme == s)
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
    let sweeps = |pts: &[(f64, f64)]| -> Vec<Series> {
        styles
            .iter()
            .map(|&(s, color, shape)| {
                Series::new(
                    format!("{} (Δt/tc 0.1 … 0.005, left to right)", scheme_label(s)),
                    Style::MarkersAndLine { color, shape },
                    by_scheme(pts, s),
                )
            })
            .collect()
    };
    let level = |label: String, y: f64, gray: u8| {
        Series::new(
            label,
            Style::Line {
                color: Color(gray, gray, gray),
                dashed: true,
            },
            vec![(tmin, y), (tmax, y)],
        )
    };
    let mut s1 = sweeps(&obs);
    s1.push(level("shift = seed spread σ_seed".into(), 1.0, 90));
    s1.push(level(
        format!("noise floor, no shift ({floor:.2})"),
        floor,
        170,
    ));
    s1.push(front(&obs));
    let mut p1 = Panel::new(
        format!("Mesh observables ({n_seeds}-seed means; reference: AB2, Δt/tc = 0.005)"),
        "CPU time per job (s)",
        "max over φ, P, Tg, μ* of median |Δ|/σ_seed",
        Content::Series(s1),
    );
    p1.x_log = true;
    p1.x_range = Some((tmin, tmax));
    let top = obs
        .iter()
        .map(|p| p.1)
        .filter(|y| y.is_finite())
        .fold(1.0, f64::max);
    p1.y_range = Some((0.0, 1.8 * top));
    p1.legend = Some(Corner::UpperRight);

    let mut s2 = sweeps(&rest);
    s2.push(front(&rest));
    let mut p2 = Panel::new(
        "Binary collision (phase-scanned worst case)",
        "CPU time per job (s)",
        "worst |Δe/e| (%)",
        Content::Series(s2),
    );
    p2.x_log = true;
    p2.y_log = true;
    p2.x_range = Some((tmin, tmax));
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
