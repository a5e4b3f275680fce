//! Hard cases, as benches (not part of `cargo nextest run`): each mode runs
//! its simulations one at a time and writes a table under `results/bench/`.
//!
//! ```sh
//! cargo bench --bench hard_cases -- dt-sweep   # results/bench/dt_sweep.md, .csv
//! cargo bench --bench hard_cases -- mono       # results/bench/mono_dense.md
//! cargo bench --bench hard_cases -- energy     # results/bench/energy_longrun.md
//! cargo bench --bench hard_cases -- bursts     # campaigns/bursts.toml: run, reduce, figures; results/bench/bursts.md
//! cargo bench --bench hard_cases -- all
//! ```
//!
//! Work files go to `target/hard-cases/`. On a shared machine prefix with
//! `nice -n 10`.

#[path = "../tests/common/ab2.rs"]
mod ab2;
#[path = "../tests/common/scan.rs"]
mod scan;

use granjet::campaign::id::job_id;
use granjet::dem::jet::Dispersity;
use granjet::dem::system::{Scheme, System};
use granjet::engine::job::{run_job, RunOptions};
use granjet::engine::run::Outcome;
use granjet::engine::state::JobState;
use granjet::scene::build::Scene;
use granjet::scene::job::{JobSpec, SceneSpec};
use granjet::store::checkpoint::CheckpointDir;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args()
        .skip(1)
        .filter(|a| a != "--bench")
        .collect();
    let modes: Vec<&str> = if args.is_empty() || args.iter().any(|a| a == "all") {
        vec!["dt-sweep", "mono", "energy", "bursts"]
    } else {
        args.iter().map(String::as_str).collect()
    };
    std::fs::create_dir_all("results/bench").unwrap();
    for m in modes {
        match m {
            "dt-sweep" => dt_sweep(),
            "mono" => mono(),
            "energy" => energy(),
            "bursts" => bursts(),
            other => panic!("unknown mode {other}: dt-sweep, mono, energy, bursts or all"),
        }
    }
}

fn work(name: &str) -> PathBuf {
    let p = Path::new("target/hard-cases").join(name);
    if p.exists() {
        std::fs::remove_dir_all(&p).unwrap();
    }
    std::fs::create_dir_all(&p).unwrap();
    p
}

fn write(path: &str, text: &str) {
    std::fs::write(path, text).unwrap();
    eprintln!("wrote {path}");
}

fn machine_note() -> String {
    format!(
        "Engine `{}`, `PHYSICS_VERSION` {}; one job at a time on one thread (`nice -n 10`, a 2-core machine shared with other builds: wall times are indicative only).",
        granjet::build_info::ENGINE_VERSION,
        granjet::PHYSICS_VERSION
    )
}

/// What one job did.
struct JobResult {
    completed: bool,
    /// The health error (first sentence) of a stopped job.
    message: String,
    wall: f64,
    steps_done: u64,
    max_overlap: f64,
    /// Smallest `dissipated/E0` over the telemetry (< 0: energy was created).
    min_dissipated: f64,
    /// `dissipated/E0` at the last telemetry record.
    last_dissipated: f64,
    max_contacts: u64,
    /// Largest `contacts / grains in the box` over the `/grains` records.
    max_contacts_per_grain: f64,
    scan: scan::Scan,
    dir: PathBuf,
    spec: JobSpec,
}

/// Write `spec` to `dir/job.toml`, run it in `dir/out` and read its products.
fn run_spec(dir: &Path, spec: &JobSpec) -> JobResult {
    let path = dir.join("job.toml");
    std::fs::write(&path, toml::to_string(spec).unwrap()).unwrap();
    let out = dir.join("out");
    let start = Instant::now();
    let r = run_job(
        &path,
        &out,
        RunOptions {
            quiet: true,
            threads: 1,
            checkpoint_every: None,
        },
    );
    let wall = start.elapsed().as_secs_f64();
    let (completed, message) = match r {
        Ok(Outcome::Done(_)) => (true, String::new()),
        Ok(Outcome::Interrupted { step }) => panic!("interrupted at step {step}"),
        Err(e) => {
            let text = e.to_string();
            assert!(
                text.contains("numerical health"),
                "{}: not a health stop: {text}",
                path.display()
            );
            (false, text)
        }
    };
    let mut res = JobResult {
        completed,
        message,
        wall,
        steps_done: 0,
        max_overlap: 0.0,
        min_dissipated: f64::INFINITY,
        last_dissipated: f64::NAN,
        max_contacts: 0,
        max_contacts_per_grain: 0.0,
        scan: scan::scan_job_dir(&out).unwrap(),
        dir: out.clone(),
        spec: JobSpec::load(&path).unwrap(),
    };
    let mut e0 = f64::NAN;
    for p in scan::product_files(&out) {
        if p.extension().and_then(|e| e.to_str()) != Some("mcap") {
            continue;
        }
        for rec in granjet::store::telemetry::read_all(&p).unwrap() {
            let j = &rec.json;
            let f = |k: &str| j[k].as_f64().unwrap_or(f64::NAN);
            match rec.topic.as_str() {
                "/energy" => {
                    if e0.is_nan() {
                        e0 = f("total") + f("exited") + f("dissipated");
                    }
                    let d = f("dissipated") / e0;
                    res.min_dissipated = res.min_dissipated.min(d);
                    res.last_dissipated = d;
                    res.steps_done = res.steps_done.max(j["step"].as_u64().unwrap_or(0));
                }
                "/grains" => {
                    res.max_overlap = res.max_overlap.max(f("max_overlap"));
                    res.max_contacts = res.max_contacts.max(j["contacts"].as_u64().unwrap_or(0));
                    let (c, g) = (f("contacts"), f("grains"));
                    if g > 0.0 {
                        res.max_contacts_per_grain = res.max_contacts_per_grain.max(c / g);
                    }
                }
                _ => {}
            }
        }
    }
    res
}

fn first_sentence(s: &str) -> String {
    let s = s.replace('|', "/");
    match s.find("; grains") {
        Some(i) => s[..i].to_string(),
        None => s,
    }
}

fn scan_text(s: &scan::Scan) -> String {
    if s.bad == 0 {
        format!("none ({} numbers)", s.values)
    } else {
        format!("**{} non-finite** in {}", s.bad, s.places.join(", "))
    }
}

// ---------------------------------------------------------------------------
// Δt sweep
// ---------------------------------------------------------------------------

const DT_SWEEP: [f64; 8] = [0.02, 0.05, 0.1, 0.15, 0.2, 0.3, 0.4, 0.5];

fn dt_sweep() {
    let base = JobSpec::load(Path::new("campaigns/jobs/reference.toml")).unwrap();
    let root = work("dt-sweep");
    let mut csv = String::from(
        "scheme,dt_over_tc,steps_per_tc,outcome,steps_done,steps_planned,max_overlap,min_dissipated_over_e0,final_dissipated_over_e0,non_finite,wall_s,message\n",
    );
    let mut md = String::from(
        "# Stability limits: a sweep of Δt/tc on the reference scene\n\n\
         `campaigns/jobs/reference.toml` (bi-disperse, frictionless, φ̃0 = 0.9, 8000 grains, \
         tc = 0.1, e = 0.75, to t = 300) at each Δt/tc, with both integrators; above 0.1 with \
         `integrator.allow_dt_over_tc_above_bound = true`. Health bounds are the defaults \
         (overlap ≤ 0.2 of the smaller diameter, energy growth ≤ 1 % of E0, checked every \
         1 d/u0; NaN/inf at any step). `dissipated/E0` is from the `/energy` telemetry \
         (`E0 − E − E_exited`, over E0): a negative minimum means the integrator created energy. \
         Non-finite: every float of `frames.h5` and every number of `telemetry.mcap` (or of the \
         segments a stopped job left), NaN of empty grain slots (the H5MD fill value) aside.\n\n",
    );
    let _ = writeln!(md, "{}\n", machine_note());
    md.push_str("| scheme | Δt/tc | steps per tc | outcome | steps done / planned | largest overlap | min dissipated/E0 | final dissipated/E0 | non-finite values | wall |\n|---|---|---|---|---|---|---|---|---|---|\n");
    let mut notes = String::new();
    for scheme in [Scheme::Ab2, Scheme::VelocityVerlet] {
        for r in DT_SWEEP {
            let mut spec = base.clone();
            let sname = match scheme {
                Scheme::Ab2 => "ab2",
                Scheme::VelocityVerlet => "velocity-verlet",
            };
            spec.name = Some(format!("dt-sweep {sname} {r}"));
            spec.integrator.scheme = scheme;
            spec.integrator.dt_over_tc = r;
            spec.integrator.allow_dt_over_tc_above_bound = r > granjet::scene::job::MAX_DT_OVER_TC;
            let dir = root.join(format!("{sname}-{r}"));
            std::fs::create_dir_all(&dir).unwrap();
            let planned = Scene::build(&spec, &dir.join("job.toml")).unwrap().steps;
            let res = run_spec(&dir, &spec);
            let outcome = if res.completed {
                "completed".to_string()
            } else {
                "numerical-health error".to_string()
            };
            eprintln!(
                "{sname} dt/tc = {r}: {outcome} in {:.1} s {}",
                res.wall, res.message
            );
            let _ = writeln!(
                csv,
                "{sname},{r},{},{outcome},{},{planned},{},{},{},{},{:.2},\"{}\"",
                1.0 / r,
                res.steps_done,
                res.max_overlap,
                res.min_dissipated,
                res.last_dissipated,
                res.scan.bad,
                res.wall,
                res.message.replace('"', "'")
            );
            let _ = writeln!(
                md,
                "| {sname} | {r} | {:.1} | {outcome}{} | {} / {planned} | {:.2} % | {:.4} | {:.4} | {} | {:.1} s |",
                1.0 / r,
                if res.completed { "" } else { " (a)" },
                res.steps_done,
                100.0 * res.max_overlap,
                res.min_dissipated,
                res.last_dissipated,
                scan_text(&res.scan),
                res.wall
            );
            if !res.completed {
                let _ = writeln!(
                    notes,
                    "- {sname}, Δt/tc = {r}: `{}`",
                    first_sentence(&res.message)
                );
            }
        }
    }
    md.push_str("\n(a) The messages of the stopped jobs (`steps done` is the last telemetry record before the stop):\n\n");
    md.push_str(&notes);
    md.push_str("\nRerun: `nice -n 10 cargo bench --bench hard_cases -- dt-sweep` (writes this file and `dt_sweep.csv`).\n");
    write("results/bench/dt_sweep.csv", &csv);
    write("results/bench/dt_sweep.md", &md);
}

// ---------------------------------------------------------------------------
// Mono-disperse, dense
// ---------------------------------------------------------------------------

/// End of the mono-disperse runs: half the source's 300, which keeps the
/// μp = 1.0 run (tc = 0.01) at 750 000 steps.
const MONO_T_END: f64 = 150.0;

fn mono() {
    let base = JobSpec::load(Path::new("campaigns/jobs/reference.toml")).unwrap();
    let root = work("mono");
    let mut md = String::from(
        "# Dense, crystallizing scenes: mono-disperse grains at φ̃0 = 0.9\n\n\
         The reference scene (8000 grains, Δt = 0.02 tc, AB2) made mono-disperse and stopped at \
         t = 150 (half the source's run, to keep the μp = 1.0 run at 750 000 steps), \
         with the paper campaign's materials: μp = 0 and 0.2 with tc = 0.1, μp = 1.0 with \
         tc = 0.01 (e = 0.75 each). Contacts: touching pairs (`/grains` telemetry, every 1 d/u0); \
         each carries one tangential history in frictional scenes, which is forgotten when the \
         contact opens. Histories and |ξ| are read from the final checkpoint.\n\n",
    );
    let _ = writeln!(md, "{}\n", machine_note());
    md.push_str("| μp | tc | outcome | steps | largest overlap | most contacts (most contacts per grain in the box) | listed pairs at the end | non-zero histories at the end | largest ‖ξ‖ at the end (d) | min dissipated/E0 | non-finite values | wall |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (mu, tc) in [(0.0, 0.1), (0.2, 0.1), (1.0, 0.01)] {
        let mut spec = base.clone();
        spec.name = Some(format!("mono dense mu_p {mu}"));
        if let SceneSpec::Jet(j) = &mut spec.scene {
            j.dispersity = Dispersity::Mono;
        }
        spec.material.mu_p = mu;
        spec.material.tc = Some(tc);
        spec.material.e = Some(0.75);
        spec.run.t_end = MONO_T_END;
        let dir = root.join(format!("mu{mu}"));
        std::fs::create_dir_all(&dir).unwrap();
        let res = run_spec(&dir, &spec);
        eprintln!(
            "mono mu_p = {mu}: completed {} in {:.1} s",
            res.completed, res.wall
        );
        let id = job_id(&res.spec);
        let last: Option<JobState> = CheckpointDir::new(res.dir.join("checkpoints"))
            .load_latest(granjet::PHYSICS_VERSION, &id)
            .unwrap()
            .map(|l| l.state);
        let (pairs, hist, xi) = match &last {
            Some(st) => {
                let nl = &st.system.nlist;
                (
                    nl.pairs.len().to_string(),
                    nl.xi.iter().filter(|x| **x != 0.0).count().to_string(),
                    if nl.xi.is_empty() {
                        "— (frictionless)".to_string()
                    } else {
                        format!("{:.3e}", nl.xi.iter().fold(0.0f64, |a, x| a.max(x.abs())))
                    },
                )
            }
            None => ("?".into(), "?".into(), "?".into()),
        };
        let _ = writeln!(
            md,
            "| {mu} | {tc} | {} | {} | {:.2} % | {} ({:.2}) | {pairs} | {hist} | {xi} | {:.4} | {} | {:.0} s |",
            if res.completed {
                "completed".to_string()
            } else {
                format!("stopped: {}", first_sentence(&res.message))
            },
            res.steps_done,
            100.0 * res.max_overlap,
            res.max_contacts,
            res.max_contacts_per_grain,
            res.min_dissipated,
            scan_text(&res.scan),
            res.wall
        );
    }
    md.push_str("\nContacts per grain: touching pairs over the grains in the box at the same record, the largest over the run.\n\nRerun: `nice -n 10 cargo bench --bench hard_cases -- mono`.\n");
    write("results/bench/mono_dense.md", &md);
}

// ---------------------------------------------------------------------------
// Long-run energy
// ---------------------------------------------------------------------------

fn grain_line(id: u64, x: f64, y: f64, vx: f64, vy: f64, d: f64, kind: &str) -> String {
    format!(
        "{{\"grain\": {{\"id\": {id}, \"x\": {x:e}, \"y\": {y:e}, \"vx\": {vx:e}, \"vy\": {vy:e}, \"diameter\": {d}, \"mass\": 1.0, \"kind\": \"{kind}\"}}}}\n"
    )
}

/// Build a grain-list scene (elastic, frictionless: kn = 498, ηn = 0).
fn scene(dir: &Path, grains: &str, scheme: &str, dt_over_tc: f64) -> System {
    std::fs::create_dir_all(dir).unwrap();
    std::fs::write(dir.join("grains.jsonl"), grains).unwrap();
    let job = format!(
        "[scene.grains]\nfile = \"grains.jsonl\"\n[material]\nkn = 498.0\neta_n = 0.0\n[integrator]\nscheme = \"{scheme}\"\ndt_over_tc = {dt_over_tc}\n[run]\nt_end = 1e9\n"
    );
    let p = dir.join("job.toml");
    std::fs::write(&p, job).unwrap();
    let spec = JobSpec::load(&p).unwrap();
    Scene::build(&spec, &p).unwrap().system
}

/// The caged oscillator of tests/physics.rs: a jet grain between two fixed
/// grains, both contacts always closed (prestress δ0 = 0.05, amplitude 0.1 δ0).
fn caged(dir: &Path, scheme: &str, dt_over_tc: f64) -> System {
    let delta0 = 0.05;
    let omega = (2.0f64 * 498.0).sqrt();
    let v = 0.1 * delta0 * omega;
    let g = grain_line(0, 0.0, 0.0, v, 0.0, 1.0, "jet")
        + &grain_line(1, -(1.0 - delta0), 0.0, 0.0, 0.0, 1.0, "fixed")
        + &grain_line(2, 1.0 - delta0, 0.0, 0.0, 0.0, 1.0, "fixed");
    scene(dir, &g, scheme, dt_over_tc)
}

/// A closed box: a ring of 50 fixed grains (radius 8) around 90-odd jet
/// grains of both sizes with random velocities of order u0.
fn gas(dir: &Path, scheme: &str, dt_over_tc: f64) -> System {
    let mut rng = granjet::dem::rng::Rng::new(7);
    let mut u = || (rng.next_u64() >> 11) as f64 / (1u64 << 53) as f64 - 0.5;
    let mut g = String::new();
    let mut id = 0;
    let ring = 50;
    let radius = ring as f64 / (2.0 * std::f64::consts::PI);
    for k in 0..ring {
        let a = 2.0 * std::f64::consts::PI * k as f64 / ring as f64;
        g += &grain_line(
            id,
            radius * a.cos(),
            radius * a.sin(),
            0.0,
            0.0,
            1.0,
            "fixed",
        );
        id += 1;
    }
    let r_in = radius - 1.6;
    let mut k = 0;
    for i in -8..=8 {
        for j in -8..=8 {
            let (x, y) = (1.2 * i as f64, 1.2 * j as f64);
            if x.hypot(y) > r_in {
                continue;
            }
            let d = if k % 2 == 0 { 1.0 } else { 0.8 };
            g += &grain_line(id, x, y, 2.0 * u(), 2.0 * u(), d, "jet");
            id += 1;
            k += 1;
        }
    }
    scene(dir, &g, scheme, dt_over_tc)
}

/// Energy record of a long run: `n` steps sampled every `every` steps.
struct Long {
    e0: f64,
    max_rel: f64,
    /// Mean energy of the first and the last block (each 1 % of the run).
    first: f64,
    last: f64,
    /// Mean ln E of the first and last blocks and their centres (steps).
    ln_first: (f64, f64),
    ln_last: (f64, f64),
    wall: f64,
    steps: u64,
    stopped: Option<String>,
    contact_fraction: f64,
}

fn long_run(sys: &mut System, n: u64, every: u64, offset: f64) -> Long {
    let e = |s: &mut System| s.energy().total() - offset;
    let e0 = e(sys);
    let samples = n / every;
    let mut max_rel = 0.0f64;
    let (mut contact_steps, mut grain_steps) = (0.0, 0.0);
    let start = Instant::now();
    let mut stopped = None;
    let jets = (0..sys.grains.len())
        .filter(|&k| matches!(sys.grains.kind[k], granjet::dem::grains::Kind::Jet))
        .count() as f64;
    // (step, E) of every sample taken, up to a stop.
    let mut rec: Vec<(f64, f64)> = Vec::with_capacity(samples as usize);
    for _ in 0..samples {
        sys.run(every);
        let v = e(sys);
        if !v.is_finite() || v > 10.0 * e0 {
            stopped = Some(format!(
                "stopped at step {}: E/E0 = {:.3e}",
                sys.step,
                v / e0
            ));
            break;
        }
        contact_steps += sys.monitor.contacts as f64;
        grain_steps += jets;
        max_rel = max_rel.max((v - e0).abs() / e0);
        rec.push((sys.step as f64, v));
    }
    // The first and the last 1 % of the samples taken (of a stopped run:
    // of those before the stop).
    let block = (rec.len() / 100).max(1).min(rec.len());
    let mean = |part: &[(f64, f64)], f: &dyn Fn(&(f64, f64)) -> f64| {
        part.iter().map(f).sum::<f64>() / part.len().max(1) as f64
    };
    let (head, tail) = (&rec[..block], &rec[rec.len() - block..]);
    Long {
        e0,
        max_rel,
        first: mean(head, &|p| p.1),
        last: mean(tail, &|p| p.1),
        ln_first: (mean(head, &|p| p.1.ln()), mean(head, &|p| p.0)),
        ln_last: (mean(tail, &|p| p.1.ln()), mean(tail, &|p| p.0)),
        wall: start.elapsed().as_secs_f64(),
        steps: sys.step,
        stopped,
        contact_fraction: contact_steps / grain_steps.max(1.0),
    }
}

fn energy() {
    let root = work("energy");
    const N: u64 = 10_000_000;
    let mut md = String::from(
        "# Long-run energy: elastic, frictionless, closed scenes over 10⁷ steps\n\n\
         Material kn = 498, ηn = 0 (tc = 0.0995 for two unit masses, ω0Δt = π Δt/tc). \
         Energies are the total mechanical energy (kinetic + contact springs), sampled every 37 \
         steps (caged oscillator) or 1000 steps (box); drift compares the means of the first and \
         the last 1 % of the samples (of a run stopped at E > 10 E0: of the samples before the stop), \
         and the rate is the slope of ln E between the two.\n\n",
    );
    let _ = writeln!(md, "{}\n", machine_note());
    md.push_str("## Caged oscillator (a jet grain between two fixed grains, both contacts always closed: ω² = 2kn/m)\n\n");
    md.push_str("| scheme | Δt/tc | θ = ωΔt | steps | max ‖E − E0‖/E0 | (θ)² | drift (last − first)/E0 | measured ln-energy rate per step | exact rate ln‖ζ‖² | θ⁴/2 | measured/exact − 1 | wall |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    let omega = (2.0f64 * 498.0).sqrt();
    for (scheme, r) in [
        ("velocity-verlet", 0.02),
        ("velocity-verlet", 0.05),
        ("ab2", 0.005),
        ("ab2", 0.008),
    ] {
        let mut sys = caged(&root.join(format!("caged-{scheme}-{r}")), scheme, r);
        let theta = omega * sys.dt;
        let l = long_run(&mut sys, N, 37, 498.0 * 0.05 * 0.05);
        let rate = (l.ln_last.0 - l.ln_first.0) / (l.ln_last.1 - l.ln_first.1);
        let exact = ab2::energy_factor(theta).ln();
        let ab2 = scheme == "ab2";
        let _ = writeln!(
            md,
            "| {scheme} | {r} | {theta:.5} | {} | {:.3e} | {:.3e} | {:+.3e} | {rate:.4e} | {} | {} | {} | {:.0} s |",
            l.steps,
            l.max_rel,
            theta * theta,
            (l.last - l.first) / l.e0,
            if ab2 { format!("{exact:.4e}") } else { "—".into() },
            if ab2 { format!("{:.4e}", theta.powi(4) / 2.0) } else { "—".into() },
            if ab2 { format!("{:+.2e}", rate / exact - 1.0) } else { "—".into() },
            l.wall
        );
        eprintln!("caged {scheme} {r}: {:?}", l.stopped);
    }
    md.push_str("\nAB2 runs at smaller Δt than the source's 0.02 tc: there the energy grows by e^(7.8e-6 · 10⁷) and the contacts open long before 10⁷ steps (the 10⁵-step check at 0.02 tc is `tests/physics.rs`).\n\n");
    md.push_str("## Closed box (a ring of 50 fixed grains around jet grains of both sizes, random velocities)\n\n");
    md.push_str("| scheme | Δt/tc | grains | steps | mean contacts per jet grain | max ‖E − E0‖/E0 | drift (last − first)/E0 | measured ln-energy rate per step | θ⁴/2 × contacts per jet grain (a scale only) | wall | note |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for scheme in ["velocity-verlet", "ab2"] {
        let r = 0.02;
        let mut sys = gas(&root.join(format!("box-{scheme}")), scheme, r);
        let n = sys.grains.len();
        // θ of one contact between two unit masses.
        let theta = omega * sys.dt;
        let l = long_run(&mut sys, N, 1000, 0.0);
        let rate = (l.ln_last.0 - l.ln_first.0) / (l.ln_last.1 - l.ln_first.1);
        let _ = writeln!(
            md,
            "| {scheme} | {r} | {n} | {} | {:.3} | {:.3e} | {:+.3e} | {rate:.3e} | {:.3e} | {:.0} s | {} |",
            l.steps,
            l.contact_fraction,
            l.max_rel,
            (l.last - l.first) / l.e0,
            theta.powi(4) / 2.0 * l.contact_fraction,
            l.wall,
            l.stopped.unwrap_or_default()
        );
    }
    md.push_str("\nIn the box, contacts open and close, so the rate of the sustained oscillation is only a scale: each collision also carries the integrators' entry and exit errors.\n\nRerun: `nice -n 10 cargo bench --bench hard_cases -- energy`.\n");
    write("results/bench/energy_longrun.md", &md);
}

// ---------------------------------------------------------------------------
// Bursts
// ---------------------------------------------------------------------------

fn granjet_cli(args: &[&str]) {
    let s = std::process::Command::new(env!("CARGO_BIN_EXE_granjet"))
        .args(args)
        .status()
        .unwrap();
    assert!(s.success(), "granjet {args:?} failed");
}

/// Further seeds of the two softest μp = 1 runs (tc = 0.2, 0.1) of the burst
/// campaign, beside their first seed: whether a burst shows in any of them.
const BURST_EXTRA_SEEDS: [(&str, &[u64]); 2] = [("tc0p2", &[2, 3]), ("tc0p1", &[2, 3])];

fn bursts() {
    use granjet::campaign::file::Campaign;
    use granjet::reduce::bursts::{count_bursts, BURST_MERGE, BURST_SIGMAS, BURST_SKIP};
    let start = Instant::now();
    granjet_cli(&["run", "campaigns/bursts.toml", "--jobs", "1", "--quiet"]);
    let wall = start.elapsed().as_secs_f64();
    granjet_cli(&["reduce", "campaigns/bursts.toml"]);
    granjet_cli(&["figures", "campaigns/bursts.toml"]);
    let csv = std::fs::read_to_string("results/bursts/reduce/bursts.csv").unwrap();
    let mut lines = csv.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| head.iter().position(|h| *h == n).unwrap();
    let mut md = format!(
        "# Burst-like flows: μp = 1.0 at five stiffnesses and the printed material, and the frictionless case\n\n\
         `campaigns/bursts.toml`: bi-disperse, φ̃0 = 0.9, 8000 grains, one seed, to t = 150, \
         Δt = 0.02 tc; e = 0.75, but for the source's printed μp = 1 material (kn = 796, ηn = 10.15: \
         tc = 0.0814, e = 0.44). `Tg(t)` of the (a)-layer bin −Δy < y ≤ 0 (30–40 grains), sampled \
         every 0.5 d/u0 from the impact. A burst (`src/reduce/bursts.rs`) is a run of samples at \
         t ≥ {BURST_SKIP} whose ln Tg exceeds its running median over ±10 d/u0 by more than \
         {BURST_SIGMAS} σ, σ = 1.4826 × the median absolute deviation of that residual over the run \
         (the standard deviation of Gaussian noise, robust to rare bursts); runs less than \
         {BURST_MERGE} d/u0 apart count as one. Gaussian noise crosses {BURST_SIGMAS} σ once in \
         3·10⁴ independent samples; the residual decorrelates within about 1 d/u0. `max excess`: \
         the largest residual of the run, in σ. `3× in σ`: where the former rule's threshold \
         (3 × the running median) sits in this run's noise, ln 3/σ. \
         Figure: `results/bursts/figures/fig10_tg_series.png` (the {BURST_SIGMAS} σ threshold dashed).\n\n",
    );
    let _ = writeln!(md, "{}\n", machine_note());
    md.push_str(
        "| μp | material | tc | seed | samples | median Tg (u0²) | σ of ln Tg | 3× in σ | max excess (σ) | bursts |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    // Over every run of the table: bursts in all, the largest excess.
    let mut summary = (0usize, 0usize, f64::NEG_INFINITY);
    let mut row = |md: &mut String,
                   mu: &str,
                   mat: &str,
                   tc: &str,
                   seed: &str,
                   b: &granjet::reduce::bursts::BurstCount,
                   n: usize| {
        let _ = writeln!(
            md,
            "| {mu} | {mat} | {tc} | {seed} | {} | {:.3e} | {:.2} | {:.1} | {:.2} | {n} |",
            b.samples,
            b.median,
            b.sigma,
            3f64.ln() / b.sigma,
            b.max_excess,
        );
        summary.0 += 1;
        summary.1 += n;
        summary.2 = summary.2.max(b.max_excess);
    };
    for l in lines {
        let f: Vec<&str> = l.split(',').collect();
        let num = |n: &str| f[col(n)].parse::<f64>().unwrap();
        let b = granjet::reduce::bursts::BurstCount {
            samples: f[col("samples")].parse().unwrap(),
            span: (num("t_from"), num("t_to")),
            median: num("tg_median"),
            sigma: num("sigma_ln"),
            max_excess: num("max_excess"),
            bursts: Vec::new(),
        };
        let n: usize = f[col("bursts")].parse().unwrap();
        let tc: f64 = num("tc");
        row(
            &mut md,
            f[col("mu_p")],
            f[col("material")],
            &format!("{tc:.4}"),
            f[col("seed")],
            &b,
            n,
        );
    }
    // Further seeds, as plain jobs (not part of the campaign's reduce).
    let campaign = Campaign::load(Path::new("campaigns/bursts.toml")).unwrap();
    let root = work("bursts-seeds");
    let mut extra = String::new();
    let mut extra_wall = 0.0;
    for (mat, seeds) in BURST_EXTRA_SEEDS {
        let base = campaign
            .jobs
            .iter()
            .find(|j| j.mu_p == 1.0 && j.material == mat && j.seed == 1)
            .unwrap();
        for &seed in seeds {
            let mut spec = base.spec.clone();
            spec.seed = seed;
            spec.name = Some(format!("bursts-mu1-{mat}-seed{seed}"));
            let dir = root.join(format!("{mat}-seed{seed}"));
            std::fs::create_dir_all(&dir).unwrap();
            let r = run_spec(&dir, &spec);
            assert!(r.completed, "{}: {}", dir.display(), r.message);
            extra_wall += r.wall;
            let t = granjet::store::frames::read::read_table(&r.dir.join("frames.h5"), "tg_center")
                .unwrap();
            let (ct, cg) = (
                t.columns.iter().position(|c| c == "t").unwrap(),
                t.columns.iter().position(|c| c == "tg").unwrap(),
            );
            let series: Vec<(f64, f64)> = t.rows.iter().map(|r| (r[ct], r[cg])).collect();
            let b = count_bursts(&series);
            let tc = r.spec.material.resolve().unwrap().tc_e().0;
            let n = b.bursts.len();
            row(
                &mut extra,
                "1",
                mat,
                &format!("{tc:.4}"),
                &seed.to_string(),
                &b,
                n,
            );
        }
    }
    let _ = writeln!(
        md,
        "\nFurther seeds of the two softest μp = 1 runs (tc = 0.2 and 0.1), the same scene and rule \
         (`BURST_EXTRA_SEEDS`; work files under `target/hard-cases/bursts-seeds/`, not reduced):\n\n\
         | μp | material | tc | seed | samples | median Tg (u0²) | σ of ln Tg | 3× in σ | max excess (σ) | bursts |\n|---|---|---|---|---|---|---|---|---|---|\n{extra}"
    );
    let _ = writeln!(
        md,
        "Bursts in all {} runs: {}; the largest excursion of any run is {:.2} σ.\n",
        summary.0, summary.1, summary.2
    );
    // Under a second: every job was already done, from an earlier run.
    let run = if wall < 1.0 {
        "`granjet run` found every job already done".to_string()
    } else {
        format!("`granjet run` took {wall:.0} s here")
    };
    let _ = writeln!(
        md,
        "{run}; the further seeds took {extra_wall:.0} s.\n\nRerun: `nice -n 10 cargo bench --bench hard_cases -- bursts` (runs what is not done, then `granjet reduce` and `granjet figures`, then the further seeds)."
    );
    write("results/bench/bursts.md", &md);
}
