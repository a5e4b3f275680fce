//! Same answers as LAMMPS: the mesh observables of a job run in LAMMPS and
//! in granjet, over several seeds, measured by the same code.
//!
//! ```sh
//! nice -n 10 cargo bench --bench lammps_observables                    # seeds 1 2 3
//! nice -n 10 cargo bench --bench lammps_observables -- --seeds 1,2,3 --job campaigns/jobs/reference.toml
//! nice -n 10 cargo bench --bench lammps_observables -- \
//!     --job campaigns/jobs/reference-bonds-undamped.toml \
//!     --out results/bench/lammps_observables-bonds-undamped
//! ```
//!
//! For each seed the job (default `campaigns/jobs/reference.toml`, its
//! `seed` replaced) runs three times, one process at a time:
//!
//! - `granjet job` as it is (AB2), and again with
//!   `integrator.scheme = "velocity-verlet"`: each job measures its meshes
//!   itself (`/observables/meshes` of `frames.h5`);
//! - LAMMPS (`lmp`, or `$LMP`) on `granjet export lammps JOB --dump-every N
//!   --dump-from START`, with `N` the job's measurement interval in steps and
//!   `START` its window's start: a text dump `id type x y vx vy radius mass`
//!   (floats as `%.17g`) at every sample time of the window. Each snapshot
//!   becomes a `System` (the dumped grains, wall grains too, with kind and
//!   species from the job's scene by id, and the job's material and skin),
//!   whose `System::contact_forces` and `Measurement::sample` are exactly
//!   the calls `engine::run` makes at a sample; `measure::derive` gives the
//!   per-mesh values. Frictionless scenes only: a dump holds no tangential
//!   history.
//!
//! Before that, a self-check runs the job's scene in-process to a sample
//! time and compares the in-job sample with the one rebuilt from its state
//! written as such a dump and read back.
//!
//! The ensembles (mean and standard deviation over seeds per mesh) are then
//! compared in pairs, and `results/bench/lammps_observables.md` and `.csv`
//! (`--out STEM`: `STEM.md`, `STEM.csv`) are written. Work files go to
//! `target/lammps-observables/JOB/` (`$WORK`, `JOB` the job file's stem);
//! finished runs there are reused unless `FRESH=1`. Dumps are removed once
//! measured unless `KEEP_DUMPS=1`.

use granjet::dem::grains::{GrainInit, Grains, Kind};
use granjet::dem::system::{System, SystemInit};
use granjet::math::{Real, V2};
use granjet::measure::{
    derive, sample_sums, Accumulators, Measurement, MeshValues, BINS, LAYERS, VALUE_COLUMNS,
};
use granjet::scene::build::Scene;
use granjet::scene::job::JobSpec;
use granjet::store::frames::read::read_table;
use std::fmt::Write as _;
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

/// The engines, in table order.
const ENGINES: [&str; 3] = ["lammps", "granjet-ab2", "granjet-vv"];
/// Engine pairs compared: LAMMPS against each granjet run, and granjet's two
/// integrators against each other (the control: same engine, other integrator).
const PAIRS: [(usize, usize); 3] = [(0, 1), (0, 2), (1, 2)];
/// Quantities compared: column of [`VALUE_COLUMNS`] and its name.
const QUANTITIES: [(&str, &str); 8] = [
    ("phi", "φ"),
    ("tg", "Tg"),
    ("p", "P"),
    ("mu_star", "μ*"),
    ("vx", "v̄x"),
    ("vy", "v̄y"),
    ("sxy", "σxy"),
    ("z", "Z"),
];
/// A mesh is compared when every run of both engines has at least this many
/// grain samples in it (the in-fit rule of analysis.md).
const MIN_GRAIN_SAMPLES: Real = 100.0;
/// Where the report goes by default (`.md` and `.csv`).
const RESULTS: &str = "results/bench/lammps_observables";

type Res<T> = Result<T, String>;

struct Args {
    job: PathBuf,
    seeds: Vec<u64>,
    /// The report's path without extension.
    out: String,
}

fn parse_args() -> Res<Args> {
    let mut a = Args {
        job: PathBuf::from("campaigns/jobs/reference.toml"),
        seeds: vec![1, 2, 3],
        out: RESULTS.into(),
    };
    let mut it = std::env::args().skip(1).filter(|x| x != "--bench");
    while let Some(x) = it.next() {
        match x.as_str() {
            "--job" => a.job = it.next().ok_or("--job needs a file")?.into(),
            "--out" => a.out = it.next().ok_or("--out needs a path without extension")?,
            "--seeds" => {
                let v = it.next().ok_or("--seeds needs a list, e.g. 1,2,3")?;
                a.seeds = v
                    .split(',')
                    .map(|s| {
                        s.trim()
                            .parse::<u64>()
                            .map_err(|e| format!("--seeds {v}: {e}"))
                    })
                    .collect::<Res<_>>()?;
            }
            other => {
                return Err(format!(
                    "unknown argument {other}: give --job FILE, --seeds LIST, --out STEM"
                ))
            }
        }
    }
    if a.seeds.len() < 2 {
        return Err("give at least two seeds (a standard deviation over seeds is needed)".into());
    }
    Ok(a)
}

fn main() {
    if let Err(e) = run() {
        eprintln!("lammps_observables: {e}");
        std::process::exit(1);
    }
}

/// One run's per-mesh values, in [`VALUE_COLUMNS`] order, layer-major.
type MeshTable = Vec<Vec<Real>>;

struct RunInfo {
    wall_s: Option<Real>,
    grains_left: Option<usize>,
}

fn col(name: &str) -> usize {
    VALUE_COLUMNS
        .iter()
        .position(|c| *c == name)
        .expect("a column of VALUE_COLUMNS")
}

fn run() -> Res<()> {
    let args = parse_args()?;
    // One work directory per job file: finished runs are reused by seed.
    let job_stem = args.job.file_stem().ok_or("--job needs a file")?;
    let work =
        PathBuf::from(std::env::var("WORK").unwrap_or_else(|_| "target/lammps-observables".into()))
            .join(job_stem);
    let fresh = std::env::var("FRESH").is_ok_and(|v| v == "1");
    let keep_dumps = std::env::var("KEEP_DUMPS").is_ok_and(|v| v == "1");
    let lmp = std::env::var("LMP").unwrap_or_else(|_| "lmp".into());
    let granjet = PathBuf::from(env!("CARGO_BIN_EXE_granjet"));
    let base_text =
        std::fs::read_to_string(&args.job).map_err(|e| format!("{}: {e}", args.job.display()))?;
    let base = JobSpec::load(&args.job).map_err(|e| e.to_string())?;
    if base.material().is_frictional() {
        return Err(format!(
            "{}: frictional material: a LAMMPS dump holds no tangential history, so the contact forces cannot be rebuilt from it; use a frictionless job",
            args.job.display()
        ));
    }
    std::fs::create_dir_all(&work).map_err(|e| format!("{}: {e}", work.display()))?;
    let started = now_utc();
    let load_before = loadavg();
    let lmp_version = Command::new(&lmp)
        .arg("-h")
        .output()
        .ok()
        .and_then(|o| {
            String::from_utf8_lossy(&o.stdout)
                .lines()
                .find_map(|l| l.split_once("Simulator - ").map(|(_, v)| v.trim().to_string()))
        })
        .ok_or_else(|| format!("{lmp} -h gave no version: install LAMMPS (Debian: apt-get install lammps) or set LMP"))?;

    let base_scene = Scene::build(&base, &args.job).map_err(|e| e.to_string())?;
    let m0 = base
        .measurement()
        .ok_or("not a jet job: nothing is measured")?;
    let dt = base_scene.system.dt;
    let every = (m0.interval / dt).round() as u64;
    if every == 0 || ((every as Real) * dt - m0.interval).abs() > 1e-9 * m0.interval {
        return Err(format!(
            "the measurement interval {} is not a whole number of steps of {dt}",
            m0.interval
        ));
    }
    let check = self_check(&base, &args.job)?;
    eprintln!("self-check: {}", check.summary);

    // tables[engine][seed]
    let mut tables: Vec<Vec<MeshTable>> = vec![Vec::new(); ENGINES.len()];
    let mut infos: Vec<Vec<RunInfo>> = (0..ENGINES.len()).map(|_| Vec::new()).collect();
    let mut dump_facts = String::new();
    for &seed in &args.seeds {
        let dir = work.join(format!("seed-{seed}"));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
        let ab2 = write_job(&base_text, &dir.join("job-ab2.toml"), seed, None)?;
        let vv = write_job(
            &base_text,
            &dir.join("job-vv.toml"),
            seed,
            Some("velocity-verlet"),
        )?;
        // LAMMPS first (the longest), then granjet AB2 and velocity Verlet.
        let (t, info, facts) = lammps_run(
            &granjet,
            &lmp,
            &ab2,
            &dir.join("lammps"),
            every,
            (fresh, keep_dumps),
        )?;
        let _ = writeln!(dump_facts, "seed {seed}: {facts}");
        tables[0].push(t);
        infos[0].push(info);
        for (e, job) in [(1, &ab2), (2, &vv)] {
            let out = dir.join(ENGINES[e]);
            let (t, info) = granjet_run(&granjet, job, &out, fresh)?;
            tables[e].push(t);
            infos[e].push(info);
        }
    }
    let load_after = loadavg();

    let report = Report {
        args: &args,
        base: &base,
        tables: &tables,
        infos: &infos,
        check: &check,
        dump_facts: &dump_facts,
        dump_every: every,
        lmp_version: &lmp_version,
        started: &started,
        loads: (&load_before, &load_after),
    };
    let out = &args.out;
    if let Some(parent) = Path::new(out)
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
    {
        std::fs::create_dir_all(parent).map_err(|e| format!("{}: {e}", parent.display()))?;
    }
    let (md, csv) = report.write();
    std::fs::write(format!("{out}.md"), md).map_err(|e| format!("{out}.md: {e}"))?;
    std::fs::write(format!("{out}.csv"), csv).map_err(|e| format!("{out}.csv: {e}"))?;
    eprintln!("wrote {out}.md and {out}.csv");
    Ok(())
}

fn now_utc() -> String {
    Command::new("date")
        .args(["-u", "+%Y-%m-%dT%H:%M:%SZ"])
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

/// The job text with `seed` set and, optionally, the integrator scheme.
fn write_job(base: &str, path: &Path, seed: u64, scheme: Option<&str>) -> Res<PathBuf> {
    let mut t: toml::Table = base.parse().map_err(|e| format!("job file: {e}"))?;
    t.insert("seed".into(), toml::Value::Integer(seed as i64));
    if let Some(s) = scheme {
        let integ = t
            .entry("integrator")
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        integ
            .as_table_mut()
            .ok_or("`integrator` is not a table")?
            .insert("scheme".into(), toml::Value::String(s.into()));
    }
    let text = toml::to_string(&t).map_err(|e| e.to_string())?;
    JobSpec::parse(path, text.as_bytes()).map_err(|e| e.to_string())?;
    if std::fs::read_to_string(path).ok().as_deref() != Some(text.as_str()) {
        std::fs::write(path, &text).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(path.to_path_buf())
}

/// `granjet job JOB --out OUT` unless done there, and its `/observables/meshes`.
fn granjet_run(granjet: &Path, job: &Path, out: &Path, fresh: bool) -> Res<(MeshTable, RunInfo)> {
    let done = out.join("DONE");
    let mut wall_s = None;
    if fresh || !done.exists() {
        if out.exists() {
            std::fs::remove_dir_all(out).map_err(|e| format!("{}: {e}", out.display()))?;
        }
        eprintln!("granjet job {} --out {}", job.display(), out.display());
        let t = Instant::now();
        let o = Command::new(granjet)
            .arg("job")
            .arg(job)
            .arg("--out")
            .arg(out)
            .output()
            .map_err(|e| format!("granjet: {e}"))?;
        let log = out.with_extension("log");
        let _ = std::fs::write(&log, [o.stdout.as_slice(), o.stderr.as_slice()].concat());
        if !o.status.success() {
            return Err(format!(
                "granjet job {} failed: see {}",
                job.display(),
                log.display()
            ));
        }
        wall_s = Some(t.elapsed().as_secs_f64());
        std::fs::write(out.join("wall_s"), format!("{}\n", wall_s.unwrap_or(0.0)))
            .map_err(|e| e.to_string())?;
    }
    if wall_s.is_none() {
        wall_s = std::fs::read_to_string(out.join("wall_s"))
            .ok()
            .and_then(|s| s.trim().parse().ok());
    }
    let done_json: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(&done).map_err(|e| format!("{}: {e}", done.display()))?,
    )
    .map_err(|e| format!("{}: {e}", done.display()))?;
    let grains_left = done_json["grains_left"].as_u64().map(|n| n as usize);
    let frames = out.join("frames.h5");
    let t = read_table(&frames, "meshes").map_err(|e| e.to_string())?;
    let idx: Vec<usize> = VALUE_COLUMNS
        .iter()
        .map(|c| {
            t.columns.iter().position(|x| x == c).ok_or_else(|| {
                format!(
                    "{}: /observables/meshes has no column {c}",
                    frames.display()
                )
            })
        })
        .collect::<Res<_>>()?;
    let rows = t
        .rows
        .iter()
        .map(|r| idx.iter().map(|&i| r[i]).collect())
        .collect();
    Ok((
        rows,
        RunInfo {
            wall_s,
            grains_left,
        },
    ))
}

/// Export, run LAMMPS with dumps over the window, measure the dumps.
fn lammps_run(
    granjet: &Path,
    lmp: &str,
    job: &Path,
    dir: &Path,
    every: u64,
    (fresh, keep_dumps): (bool, bool),
) -> Res<(MeshTable, RunInfo, String)> {
    let cache = dir.join("meshes.csv");
    let facts_file = dir.join("facts.txt");
    if !fresh && cache.exists() && facts_file.exists() {
        let rows = read_csv_table(&cache)?;
        let facts = std::fs::read_to_string(&facts_file).map_err(|e| e.to_string())?;
        let mut it = facts.lines();
        let wall_s = it.next().and_then(|s| s.parse().ok());
        let grains_left = it.next().and_then(|s| s.parse().ok());
        let text = it.next().unwrap_or("").to_string();
        return Ok((
            rows,
            RunInfo {
                wall_s,
                grains_left,
            },
            text,
        ));
    }
    let spec = JobSpec::load(job).map_err(|e| e.to_string())?;
    let scene = Scene::build(&spec, job).map_err(|e| e.to_string())?;
    let m = spec
        .measurement()
        .ok_or("not a jet job: nothing is measured")?;
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let o = Command::new(granjet)
        .args(["export", "lammps"])
        .arg(job)
        .arg("--out")
        .arg(dir)
        .args(["--dump-every", &every.to_string()])
        .args(["--dump-from", &m.start.to_string()])
        .output()
        .map_err(|e| format!("granjet export: {e}"))?;
    if !o.status.success() {
        return Err(format!(
            "granjet export lammps {} failed: {}",
            job.display(),
            String::from_utf8_lossy(&o.stderr)
        ));
    }
    eprintln!("lmp -in in.granjet in {}", dir.display());
    let t = Instant::now();
    let st = Command::new(lmp)
        .current_dir(dir)
        .env("OMP_NUM_THREADS", "1")
        .args(["-in", "in.granjet", "-log", "log.lammps", "-screen", "none"])
        .status()
        .map_err(|e| format!("{lmp}: {e}"))?;
    if !st.success() {
        return Err(format!(
            "LAMMPS failed: see {}",
            dir.join("log.lammps").display()
        ));
    }
    let wall_s = t.elapsed().as_secs_f64();
    let dump = dir.join(granjet::export::lammps::DUMP_FILE);
    let (acc, facts) = measure_dump(&dump, &spec, &scene, m)?;
    let rows: MeshTable = derive(&acc.0.geometry, &acc.0.whole())
        .iter()
        .map(MeshValues::row)
        .collect();
    write_csv_table(&cache, &rows)?;
    std::fs::write(&facts_file, format!("{wall_s}\n{}\n{facts}\n", acc.1))
        .map_err(|e| e.to_string())?;
    if !keep_dumps {
        std::fs::remove_file(&dump).map_err(|e| format!("{}: {e}", dump.display()))?;
    }
    Ok((
        rows,
        RunInfo {
            wall_s: Some(wall_s),
            grains_left: Some(acc.1),
        },
        facts,
    ))
}

fn write_csv_table(path: &Path, rows: &MeshTable) -> Res<()> {
    let mut s = VALUE_COLUMNS.join(",") + "\n";
    for r in rows {
        let v: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
        s += &(v.join(",") + "\n");
    }
    std::fs::write(path, s).map_err(|e| format!("{}: {e}", path.display()))
}

fn read_csv_table(path: &Path) -> Res<MeshTable> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = text.lines();
    if lines.next() != Some(VALUE_COLUMNS.join(",").as_str()) {
        return Err(format!(
            "{}: other columns; rerun with FRESH=1",
            path.display()
        ));
    }
    lines
        .map(|l| {
            l.split(',')
                .map(|x| {
                    x.parse::<Real>()
                        .map_err(|e| format!("{}: {e}", path.display()))
                })
                .collect()
        })
        .collect()
}

/// One atom of a dump snapshot.
#[derive(Clone, Copy, Debug)]
struct DumpAtom {
    id: u64,
    pos: V2,
    vel: V2,
    radius: Real,
    mass: Real,
}

/// Read a LAMMPS text dump (`dump custom ... id type x y vx vy radius mass`)
/// and call `f(step, atoms)` for each snapshot.
fn for_each_snapshot(path: &Path, mut f: impl FnMut(u64, &[DumpAtom]) -> Res<()>) -> Res<()> {
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = std::io::BufReader::with_capacity(1 << 20, file).lines();
    let at = |what: &str| format!("{}: {what}", path.display());
    let next = |lines: &mut std::io::Lines<_>| -> Res<Option<String>> {
        lines.next().transpose().map_err(|e| at(&e.to_string()))
    };
    let mut atoms = Vec::new();
    while let Some(l) = next(&mut lines)? {
        if l.trim().is_empty() {
            continue;
        }
        if l != "ITEM: TIMESTEP" {
            return Err(at(&format!("expected ITEM: TIMESTEP, found {l:?}")));
        }
        let step: u64 = next(&mut lines)?
            .ok_or_else(|| at("truncated"))?
            .trim()
            .parse()
            .map_err(|e| at(&format!("timestep: {e}")))?;
        if next(&mut lines)?.as_deref() != Some("ITEM: NUMBER OF ATOMS") {
            return Err(at("expected ITEM: NUMBER OF ATOMS"));
        }
        let n: usize = next(&mut lines)?
            .ok_or_else(|| at("truncated"))?
            .trim()
            .parse()
            .map_err(|e| at(&format!("number of atoms: {e}")))?;
        let bounds = next(&mut lines)?.ok_or_else(|| at("truncated"))?;
        if !bounds.starts_with("ITEM: BOX BOUNDS") {
            return Err(at(&format!("expected ITEM: BOX BOUNDS, found {bounds:?}")));
        }
        for _ in 0..3 {
            next(&mut lines)?;
        }
        let header = next(&mut lines)?.ok_or_else(|| at("truncated"))?;
        let cols: Vec<&str> = header
            .strip_prefix("ITEM: ATOMS ")
            .ok_or_else(|| at(&format!("expected ITEM: ATOMS, found {header:?}")))?
            .split_whitespace()
            .collect();
        let c = |name: &str| {
            cols.iter().position(|x| *x == name).ok_or_else(|| {
                at(&format!(
                    "the dump has no column {name}: export with --dump-every"
                ))
            })
        };
        let (ci, cx, cy, cvx, cvy, cr, cm) = (
            c("id")?,
            c("x")?,
            c("y")?,
            c("vx")?,
            c("vy")?,
            c("radius")?,
            c("mass")?,
        );
        atoms.clear();
        for _ in 0..n {
            let l = next(&mut lines)?.ok_or_else(|| at("truncated snapshot"))?;
            let v: Vec<&str> = l.split_whitespace().collect();
            if v.len() != cols.len() {
                return Err(at(&format!("step {step}: atom line {l:?}")));
            }
            let num = |k: usize| -> Res<Real> {
                v[k].parse::<Real>()
                    .map_err(|e| at(&format!("step {step}: {e} in {l:?}")))
            };
            atoms.push(DumpAtom {
                id: v[ci]
                    .parse()
                    .map_err(|e| at(&format!("step {step}: id: {e}")))?,
                pos: V2::new(num(cx)?, num(cy)?),
                vel: V2::new(num(cvx)?, num(cvy)?),
                radius: num(cr)?,
                mass: num(cm)?,
            });
        }
        f(step, &atoms)?;
    }
    Ok(())
}

/// What the scene says of each stable id: kind, species, radius, mass.
struct ById {
    kind: Vec<Kind>,
    species: Vec<u8>,
    radius: Vec<Real>,
    mass: Vec<Real>,
}

impl ById {
    fn new(scene: &Scene) -> Self {
        let g = &scene.system.grains;
        let n = g.id.iter().map(|&i| i as usize + 1).max().unwrap_or(0);
        let mut b = ById {
            kind: vec![Kind::Jet; n],
            species: vec![0; n],
            radius: vec![Real::NAN; n],
            mass: vec![Real::NAN; n],
        };
        for k in 0..g.len() {
            let i = g.id[k] as usize;
            b.kind[i] = g.kind[k];
            b.species[i] = g.species[k];
            b.radius[i] = g.radius[k];
            b.mass[i] = g.mass[k];
        }
        b
    }
}

/// The grains of a snapshot as a `System` of the job's material and skin:
/// kind and species from the scene by stable id (LAMMPS id − 1), position,
/// velocity, radius and mass as dumped. No tethers, bonds or exit box: they
/// do not enter the contact forces.
fn system_of(scene: &Scene, by_id: &ById, spec: &JobSpec, atoms: &[DumpAtom]) -> Res<System> {
    let mut inits = Vec::with_capacity(atoms.len());
    let mut ids = Vec::with_capacity(atoms.len());
    for a in atoms {
        let id = a.id.checked_sub(1).ok_or("atom id 0")? as usize;
        if id >= by_id.kind.len() || by_id.radius[id].is_nan() {
            return Err(format!("atom {} is no grain of the scene", a.id));
        }
        // LAMMPS's mass is density × sphere volume; it must give granjet's.
        let close = |a: Real, b: Real| (a - b).abs() <= 1e-12 * b.abs();
        if !close(a.radius, by_id.radius[id]) || !close(a.mass, by_id.mass[id]) {
            return Err(format!(
                "atom {}: radius {} and mass {} in the dump, {} and {} in the scene",
                a.id, a.radius, a.mass, by_id.radius[id], by_id.mass[id]
            ));
        }
        inits.push(GrainInit {
            kind: by_id.kind[id],
            species: by_id.species[id],
            pos: a.pos,
            vel: a.vel,
            omega: 0.0,
            diameter: 2.0 * a.radius,
            mass: a.mass,
            body_force: V2::ZERO,
        });
        ids.push(id as u32);
    }
    let mut grains = Grains::from_inits(&inits, false);
    grains.id = ids;
    Ok(System::new(SystemInit {
        grains,
        material: scene.system.material,
        dt: scene.system.dt,
        t0: scene.system.t0,
        scheme: spec.integrator.scheme,
        skin: spec.integrator.skin,
        tethers: Vec::new(),
        bonds: Vec::new(),
        plane: None,
        exit_box: None,
        rng: scene.system.rng.clone(),
    }))
}

/// Measure every snapshot of the window: the sums, and the grains of the
/// last snapshot.
fn measure_dump(
    dump: &Path,
    spec: &JobSpec,
    scene: &Scene,
    mut m: Measurement,
) -> Res<((Measurement, usize), String)> {
    let (t0, dt) = (scene.system.t0, scene.system.dt);
    let mut snapshots = 0u64;
    let mut last = 0usize;
    let mut first_t = Real::NAN;
    let mut last_t = Real::NAN;
    let mut contacts_total = 0usize;
    let mut walls_min = usize::MAX;
    let by_id = ById::new(scene);
    for_each_snapshot(dump, |step, atoms| {
        let t = t0 + step as Real * dt;
        snapshots += 1;
        last = atoms.len();
        let k = (t / m.interval).round();
        if (k * m.interval - t).abs() > 1e-6 * m.interval {
            return Err(format!("dump at step {step} (t = {t}) is no sample time"));
        }
        if t < m.start || t >= m.end {
            return Ok(());
        }
        if first_t.is_nan() {
            first_t = t;
        }
        last_t = t;
        let mut sys = system_of(scene, &by_id, spec, atoms)?;
        walls_min = walls_min.min(sys.grains.kind.iter().filter(|&&k| k == Kind::Wall).count());
        let contacts = sys.contact_forces();
        contacts_total += contacts.len();
        m.next = k as u64;
        m.sample(&sys.grains, &contacts, 0);
        Ok(())
    })?;
    let samples = m.whole().samples;
    let expected = ((m.start / m.interval - 1e-9).ceil() as u64..)
        .take_while(|&k| (k as Real) * m.interval < m.end)
        .count() as u64;
    if samples != expected {
        return Err(format!(
            "{}: {samples} snapshots in the window ({} .. {}), {expected} sample times",
            dump.display(),
            m.start,
            m.end
        ));
    }
    let facts = format!(
        "{snapshots} snapshots dumped, {samples} in the window (t = {first_t} .. {last_t}), {:.0} touching pairs per sample, {} wall grains in each",
        contacts_total as Real / samples as Real,
        walls_min
    );
    Ok(((m, last), facts))
}

struct Check {
    summary: String,
}

/// The in-job sample and the one rebuilt from a dump of the same state.
fn self_check(base: &JobSpec, job: &Path) -> Res<Check> {
    const T_CHECK: Real = 30.0;
    let mut scene = Scene::build(base, job).map_err(|e| e.to_string())?;
    let spec = base;
    let m = spec.measurement().ok_or("not a jet job")?;
    let sys = &mut scene.system;
    let steps = ((T_CHECK - sys.t0) / sys.dt).round() as u64;
    sys.run(steps);
    let direct = {
        let c = sys.contact_forces();
        sample_sums(&m.geometry, &sys.grains, &c)
    };
    // The state as a dump: %.17g is exact, and so is Rust's shortest repr.
    let g = &sys.grains;
    let mut text = format!(
        "ITEM: TIMESTEP\n{}\nITEM: NUMBER OF ATOMS\n{}\nITEM: BOX BOUNDS ff ff pp\n0 1\n0 1\n0 1\nITEM: ATOMS id type x y vx vy radius mass\n",
        sys.step,
        g.len()
    );
    let mut order: Vec<usize> = (0..g.len()).collect();
    order.sort_by_key(|&k| g.id[k]);
    for k in order {
        let _ = writeln!(
            text,
            "{} 1 {:e} {:e} {:e} {:e} {:e} {:e}",
            g.id[k] + 1,
            g.pos[k].x,
            g.pos[k].y,
            g.vel[k].x,
            g.vel[k].y,
            g.radius[k],
            g.mass[k]
        );
    }
    let dir = std::env::temp_dir().join(format!("lammps-observables-check-{}", std::process::id()));
    std::fs::create_dir_all(&dir).map_err(|e| e.to_string())?;
    let path = dir.join("dump.grains");
    std::fs::write(&path, text).map_err(|e| e.to_string())?;
    let fresh_scene = Scene::build(base, job).map_err(|e| e.to_string())?;
    let by_id = ById::new(&fresh_scene);
    let mut rebuilt = None;
    for_each_snapshot(&path, |_, atoms| {
        let mut s = system_of(&fresh_scene, &by_id, spec, atoms)?;
        let c = s.contact_forces();
        rebuilt = Some((sample_sums(&m.geometry, &s.grains, &c), c.len()));
        Ok(())
    })?;
    let _ = std::fs::remove_dir_all(&dir);
    let (rebuilt, pairs) = rebuilt.ok_or("no snapshot read back")?;
    let worst = compare_sums(&direct, &rebuilt)?;
    let summary = format!(
        "job `{}` (seed {}) run in-process to t = {T_CHECK} with its own integrator, {pairs} touching pairs: every count of the rebuilt sample equal, the largest relative difference of a sum {worst:.1e}",
        job.display(),
        base.seed
    );
    if worst > 1e-9 {
        return Err(format!("self-check failed: {summary}"));
    }
    Ok(Check { summary })
}

/// Counts must be equal; returns the largest relative difference of a sum
/// (relative to the largest magnitude of that sum over the meshes).
fn compare_sums(a: &Accumulators, b: &Accumulators) -> Res<Real> {
    let mut worst: Real = 0.0;
    let mut cmp = |xs: Vec<Real>, ys: Vec<Real>| {
        let scale = xs.iter().fold(0.0 as Real, |s, x| s.max(x.abs()));
        for (x, y) in xs.iter().zip(&ys) {
            if scale > 0.0 {
                worst = worst.max((x - y).abs() / scale);
            }
        }
    };
    for (x, y) in a.main.iter().zip(&b.main) {
        if x.n != y.n || x.contacts != y.contacts || x.isolated != y.isolated {
            return Err(format!("self-check: counts differ: {x:?} and {y:?}"));
        }
    }
    let f = |acc: &Accumulators, k: usize| -> Vec<Real> {
        acc.main
            .iter()
            .map(|s| match k {
                0 => s.mass,
                1 => s.mv.x,
                2 => s.mv.y,
                3 => s.muu[0],
                4 => s.muu[1],
                5 => s.muu[2],
                6 => s.area,
                7 => s.virial[0],
                8 => s.virial[1],
                9 => s.virial[2],
                _ => s.virial[3],
            })
            .collect()
    };
    for k in 0..11 {
        cmp(f(a, k), f(b, k));
    }
    for (x, y) in a
        .half
        .iter()
        .zip(&b.half)
        .chain(a.shifted.iter().zip(&b.shifted))
    {
        if x.n != y.n {
            return Err("self-check: velocity-grid counts differ".into());
        }
    }
    let vel = |acc: &Accumulators| -> Vec<Real> {
        acc.half
            .iter()
            .chain(&acc.shifted)
            .flat_map(|s| [s.mv.x, s.mv.y])
            .collect()
    };
    cmp(vel(a), vel(b));
    Ok(worst)
}

/// Mean and sample standard deviation.
fn mean_sd(v: &[Real]) -> (Real, Real) {
    let n = v.len() as Real;
    let m = v.iter().sum::<Real>() / n;
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (n - 1.0);
    (m, var.sqrt())
}

/// ln Γ(x) for x a positive multiple of 1/2 (exact recurrences).
fn ln_gamma_half(x: Real) -> Real {
    let mut x = x;
    let mut acc = 0.0;
    while x > 1.25 {
        x -= 1.0;
        acc += x.ln();
    }
    if (x - 0.5).abs() < 1e-9 {
        acc + 0.5 * std::f64::consts::PI.ln()
    } else {
        acc
    }
}

/// P(|T| < c) for Student's t with `nu` degrees of freedom (Simpson's rule).
fn t_within(c: Real, nu: Real) -> Real {
    let norm = (ln_gamma_half((nu + 1.0) / 2.0) - ln_gamma_half(nu / 2.0)).exp()
        / (nu * std::f64::consts::PI).sqrt();
    let f = |t: Real| norm * (1.0 + t * t / nu).powf(-(nu + 1.0) / 2.0);
    let n = 2000;
    let h = c / n as Real;
    let mut s = f(0.0) + f(c);
    for i in 1..n {
        s += f(i as Real * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    2.0 * s * h / 3.0
}

/// One compared (pair, mesh, quantity).
struct Cmp {
    pair: usize,
    layer: usize,
    bin: usize,
    q: usize,
    a: (Real, Real),
    b: (Real, Real),
    /// |mean_a − mean_b| / σ, σ = √((sd_a² + sd_b²)/2).
    r: Real,
    /// (mean_a − mean_b) / σ.
    signed: Real,
}

struct Report<'a> {
    args: &'a Args,
    base: &'a JobSpec,
    tables: &'a [Vec<MeshTable>],
    infos: &'a [Vec<RunInfo>],
    check: &'a Check,
    dump_facts: &'a str,
    dump_every: u64,
    lmp_version: &'a str,
    started: &'a str,
    loads: (&'a str, &'a str),
}

fn layer_name(l: usize) -> &'static str {
    ["a", "b", "c"][l]
}

fn fmt(x: Real) -> String {
    if !x.is_finite() {
        return "–".into();
    }
    let a = x.abs();
    if a != 0.0 && !(1e-3..1e4).contains(&a) {
        format!("{x:.3e}")
    } else {
        format!("{x:.4}")
    }
}

impl Report<'_> {
    fn compare(&self) -> Vec<Cmp> {
        let gs = col("grain_samples");
        let mut out = Vec::new();
        for (p, &(ea, eb)) in PAIRS.iter().enumerate() {
            for l in 0..LAYERS {
                for b in 0..BINS {
                    let row = l * BINS + b;
                    let enough = [ea, eb].iter().all(|&e| {
                        self.tables[e]
                            .iter()
                            .all(|t| t[row][gs] >= MIN_GRAIN_SAMPLES)
                    });
                    if !enough {
                        continue;
                    }
                    for (q, (name, _)) in QUANTITIES.iter().enumerate() {
                        let c = col(name);
                        let va: Vec<Real> = self.tables[ea].iter().map(|t| t[row][c]).collect();
                        let vb: Vec<Real> = self.tables[eb].iter().map(|t| t[row][c]).collect();
                        if va.iter().chain(&vb).any(|x| !x.is_finite()) {
                            continue;
                        }
                        let (sa, sb) = (mean_sd(&va), mean_sd(&vb));
                        let sigma = (0.5 * (sa.1 * sa.1 + sb.1 * sb.1)).sqrt();
                        let d = (sa.0 - sb.0).abs();
                        let r = if sigma > 0.0 {
                            d / sigma
                        } else if d == 0.0 {
                            0.0
                        } else {
                            Real::INFINITY
                        };
                        let signed = if sigma > 0.0 {
                            (sa.0 - sb.0) / sigma
                        } else {
                            0.0
                        };
                        out.push(Cmp {
                            signed,
                            pair: p,
                            layer: l,
                            bin: b,
                            q,
                            a: sa,
                            b: sb,
                            r,
                        });
                    }
                }
            }
        }
        out
    }

    fn write(&self) -> (String, String) {
        let cmps = self.compare();
        let n_seeds = self.args.seeds.len() as Real;
        let nu = 2.0 * (n_seeds - 1.0);
        let scale = (n_seeds / 2.0).sqrt();
        let (e1, e2) = (t_within(scale, nu), t_within(2.0 * scale, nu));
        let mut csv =
            String::from("pair,layer,bin,x,y,quantity,mean_a,sd_a,mean_b,sd_b,diff_over_sigma\n");
        let pair_name = |p: usize| format!("{} vs {}", ENGINES[PAIRS[p].0], ENGINES[PAIRS[p].1]);
        for c in &cmps {
            let t = &self.tables[0][0][c.layer * BINS + c.bin];
            let _ = writeln!(
                csv,
                "{},{},{},{},{},{},{:e},{:e},{:e},{:e},{:e}",
                pair_name(c.pair),
                layer_name(c.layer),
                c.bin as i64 - (BINS / 2) as i64,
                t[col("x")],
                t[col("y")],
                QUANTITIES[c.q].0,
                c.a.0,
                c.a.1,
                c.b.0,
                c.b.1,
                c.r
            );
        }
        let mut s = String::new();
        let w = &mut s;
        macro_rules! l {
            ($($a:tt)*) => { let _ = writeln!(w, $($a)*); };
        }
        let m = self.base.measurement().expect("jet job");
        let seeds: Vec<String> = self.args.seeds.iter().map(|s| s.to_string()).collect();
        l!("# Same answers as LAMMPS: mesh observables of both engines");
        l!("");
        l!(
            "Written by `cargo bench --bench lammps_observables` (started {}), job `{}`, seeds {}.",
            self.started,
            self.args.job.display(),
            seeds.join(", ")
        );
        l!(
            "granjet {}, LAMMPS {}; {} cores, load average {} before and {} after (shared machine).",
            granjet::build_info::ENGINE_VERSION,
            self.lmp_version,
            std::thread::available_parallelism().map_or(0, |n| n.get()),
            self.loads.0,
            self.loads.1
        );
        l!("");
        l!("## Method");
        l!("");
        l!("Per seed, three runs of the same scene (the seed sets the lattice thinning and the species shuffle):");
        l!("");
        l!(
            "- **lammps**: `granjet export lammps JOB --dump-every {} --dump-from {}`, then `lmp -in in.granjet`",
            self.dump_every,
            m.start
        );
        l!("  (LAMMPS velocity Verlet, `gran/hooke`, tethers by `fix spring/self` + `fix viscous`, wall bonds as");
        l!("  `bond_style harmonic` springs, exits by `fix evaporate` every 100 steps), dumping");
        l!("  `id type x y vx vy radius mass` as `%.17g` at every sample time of the window. Each snapshot");
        l!("  becomes a granjet `System` (the dumped grains, wall grains too; kind and species from the");
        l!("  job's scene by id; radius and mass as dumped, checked against the scene's to 1e-12; the");
        l!("  job's material and skin), and the calls `engine::run` makes at a sample are made on it:");
        l!("  `System::contact_forces` (the contact law on the dumped positions and velocities; exact for");
        l!("  a frictionless scene, which has no history) and `Measurement::sample`; `measure::derive`");
        l!("  gives the per-mesh values.");
        l!("- **granjet-ab2**: `granjet job JOB` (AB2, the job as given); the job's own `/observables/meshes`.");
        l!("- **granjet-vv**: the same with `integrator.scheme = \"velocity-verlet\"`, LAMMPS's integrator.");
        l!("");
        l!(
            "Window {} ≤ t < {}, a sample every {} d/u0 (the job's defaults), meshes of analysis.md.",
            m.start,
            m.end,
            m.interval
        );
        l!("Self-check of the rebuild: {}.", self.check.summary);
        l!("");
        l!("LAMMPS dumps: ");
        for line in self.dump_facts.lines() {
            l!("- {line}");
        }
        l!("");
        l!("Per mesh and quantity, each engine's ensemble gives a mean and a sample standard deviation");
        l!("over the seeds; two engines are compared by |mean_a − mean_b| / σ with σ = √((sd_a² + sd_b²)/2),");
        l!(
            "the seed-to-seed standard deviation pooled over both. A mesh is compared when every run of both engines has ≥ {MIN_GRAIN_SAMPLES} grain samples in it (and a finite value: μ* needs P > 0 and Dxy ≠ 0).",
        );
        l!(
            "**What agreement looks like** with {} seeds: if both engines sampled the same distribution independently,",
            self.args.seeds.len()
        );
        l!(
            "|Δ|/σ·√(N/2) would follow Student's t with 2(N − 1) = {nu} degrees of freedom, so {:.0} % of the",
            100.0 * e1
        );
        l!(
            "comparisons would fall within 1σ and {:.0} % within 2σ. The seed fixes the incoming jet for",
            100.0 * e2
        );
        l!("both engines alike (free flight is exact in both), so their runs are not independent and the");
        l!("spread of a difference can only be smaller: these fractions are what agreement must at least reach.");
        l!("The granjet-ab2 vs granjet-vv row is the control: one engine, two integrators.");
        l!("");
        l!("## Runs");
        l!("");
        l!("| engine | seed | wall [s] | grains at t = {} |", m.end);
        l!("|---|---|---|---|");
        for (e, infos) in self.infos.iter().enumerate() {
            for (i, info) in infos.iter().enumerate() {
                l!(
                    "| {} | {} | {} | {} |",
                    ENGINES[e],
                    self.args.seeds[i],
                    info.wall_s.map_or("(reused)".into(), |w| format!("{w:.1}")),
                    info.grains_left.map_or("–".into(), |n| n.to_string())
                );
            }
        }
        l!("");
        l!("(LAMMPS's count still holds the grains out of the box since its last `fix evaporate`.)");
        l!("");
        l!("## Agreement counts");
        l!("");
        l!("| comparison | quantity | meshes | within 1σ | within 2σ | a > b in | median (a − b)/σ | worst \\|Δ\\|/σ (mesh) |");
        l!("|---|---|---|---|---|---|---|---|");
        let mut totals = Vec::new();
        for p in 0..PAIRS.len() {
            let mut all = (0, 0, 0);
            for (q, (_, qn)) in QUANTITIES.iter().enumerate() {
                let v: Vec<&Cmp> = cmps.iter().filter(|c| c.pair == p && c.q == q).collect();
                let n1 = v.iter().filter(|c| c.r <= 1.0).count();
                let n2 = v.iter().filter(|c| c.r <= 2.0).count();
                all.0 += v.len();
                all.1 += n1;
                all.2 += n2;
                let worst = v.iter().max_by(|a, b| a.r.total_cmp(&b.r));
                let above = v.iter().filter(|c| c.signed > 0.0).count();
                let mut signed: Vec<Real> = v.iter().map(|c| c.signed).collect();
                signed.sort_by(|a, b| a.total_cmp(b));
                let median = match signed.len() {
                    0 => Real::NAN,
                    n if n % 2 == 1 => signed[n / 2],
                    n => 0.5 * (signed[n / 2 - 1] + signed[n / 2]),
                };
                l!(
                    "| {} | {qn} | {} | {n1} | {n2} | {above} | {} | {} |",
                    pair_name(p),
                    v.len(),
                    fmt(median),
                    worst.map_or("–".into(), |c| format!(
                        "{:.2} ({}, y = {})",
                        c.r,
                        layer_name(c.layer),
                        fmt(self.tables[0][0][c.layer * BINS + c.bin][col("y")])
                    ))
                );
            }
            l!(
                "| **{}** | **all** | **{}** | **{} ({:.0} %)** | **{} ({:.0} %)** | | | |",
                pair_name(p),
                all.0,
                all.1,
                100.0 * all.1 as Real / all.0.max(1) as Real,
                all.2,
                100.0 * all.2 as Real / all.0.max(1) as Real
            );
            totals.push(all);
        }
        l!("");
        l!("## Verdict");
        l!("");
        for (p, all) in totals.iter().enumerate() {
            let f1 = all.1 as Real / all.0.max(1) as Real;
            let f2 = all.2 as Real / all.0.max(1) as Real;
            let verdict = if f1 >= e1 - 0.05 && f2 >= e2 - 0.03 {
                "as close as seeds of one engine are: agree"
            } else if f2 >= e2 - 0.1 {
                "close, with more large differences than seed noise gives"
            } else {
                "differ beyond seed noise"
            };
            l!(
                "- {}: {} of {} comparisons within 1σ ({:.0} %, expected ≥ {:.0} %), {} within 2σ ({:.0} %, expected ≥ {:.0} %): {verdict}.",
                pair_name(p),
                all.1,
                all.0,
                100.0 * f1,
                100.0 * e1,
                all.2,
                100.0 * f2,
                100.0 * e2
            );
        }
        l!("");
        l!("Beyond 2σ:");
        l!("");
        for p in 0..PAIRS.len() {
            let v: Vec<&Cmp> = cmps.iter().filter(|c| c.pair == p && c.r > 2.0).collect();
            if v.is_empty() {
                l!("- {}: none.", pair_name(p));
                continue;
            }
            let items: Vec<String> = v
                .iter()
                .map(|c| {
                    format!(
                        "{} in ({}, y = {}): {} ± {} vs {} ± {} ({:.1}σ)",
                        QUANTITIES[c.q].1,
                        layer_name(c.layer),
                        fmt(self.tables[0][0][c.layer * BINS + c.bin][col("y")]),
                        fmt(c.a.0),
                        fmt(c.a.1),
                        fmt(c.b.0),
                        fmt(c.b.1),
                        c.r
                    )
                })
                .collect();
            l!("- {}: {}.", pair_name(p), items.join("; "));
        }
        l!("");
        l!("## What differs between the runs, and why");
        l!("");
        l!("The grains, masses, contact law (`γ = η/meff`), tethers, bond springs, time step and steps are the");
        l!("same (`granjet export lammps`; the header of `in.granjet` lists the conversions). No run can");
        l!("follow another grain by grain: contacts amplify any difference (rounding, order of sums)");
        l!("exponentially, so only the ensembles can agree. What is not the same:");
        l!("");
        l!("- **The integrator.** LAMMPS runs velocity Verlet, the job AB2. At Δt = 0.02 tc both resolve a");
        l!("  contact in 50 steps, but their errors differ: AB2's dashpot jumps give a restitution error of");
        l!("  up to `ηn Δt/M` (1.15 %) per collision and an undamped contact grows by `(ω0Δt)⁴/2` per step;");
        l!("  Verlet (LAMMPS's and granjet's alike: the dashpot on the half-step velocity) errs otherwise.");
        l!("  A slightly different effective restitution shifts the dissipation, so it would show first");
        l!("  in Tg and in the kinetic part of P.");
        l!("  granjet-vv runs LAMMPS's integrator in granjet: the lammps vs granjet-vv row isolates the");
        l!("  rest, and granjet-ab2 vs granjet-vv is the integrator alone.");
        let bond_eta = self.base.wall.bond_eta_over_eta_n();
        if bond_eta > 0.0 {
            l!("- **The wall bonds' dashpots** (`{bond_eta} ηn` on the neighbours' relative velocity) are not in");
            l!("  LAMMPS (no bond style of this build has one); only the bonds' springs and the tethers (spring");
            l!("  and dashpot on the absolute velocity) are. The target's relative motion along it is less");
            l!("  damped in LAMMPS; this reaches the meshes only through the jet–wall contacts of layer (a).");
        } else {
            l!("- **The wall bonds** have no dashpot in this job (`wall.eta_bond_over_eta_n = 0`), as in");
            l!("  LAMMPS (no bond style of this build has one): the target is the same in both engines.");
        }
        l!("- **Exits.** granjet deletes a grain at the end of the step it leaves the box; `fix evaporate`");
        l!("  every 100 steps lets it fly on for up to 99 steps. The box edges are ≥ 20 d from every");
        l!("  mesh and a grain that left touches nothing, so the meshes do not see it.");
        l!("- **The measurement** is the same code on both (the self-check above shows the rebuild from");
        l!("  a dump reproduces the in-job sample to rounding); LAMMPS's state is dumped at the same");
        l!("  sample times, with its full precision.");
        l!("");
        l!("## Per mesh: LAMMPS against granjet-ab2");
        l!("");
        l!("Each cell: LAMMPS mean ± seed standard deviation / granjet-ab2 mean ± seed standard deviation (|Δ|/σ),");
        l!("in bold beyond 2σ; n/sample is LAMMPS's mean number of grains in the mesh per sample. The CSV has every pair.");
        l!("");
        let mut head = "| mesh | n/sample |".to_string();
        let mut rule = "|---|---|".to_string();
        for (_, qn) in QUANTITIES.iter() {
            let _ = write!(head, " {qn} |");
            rule += "---|";
        }
        l!("{head}");
        l!("{rule}");
        for lay in 0..LAYERS {
            for b in 0..BINS {
                let row = lay * BINS + b;
                let here: Vec<&Cmp> = cmps
                    .iter()
                    .filter(|c| c.pair == 0 && c.layer == lay && c.bin == b)
                    .collect();
                if here.is_empty() {
                    continue;
                }
                let t = &self.tables[0][0][row];
                let nps = {
                    let v: Vec<Real> = self.tables[0]
                        .iter()
                        .map(|t| t[row][col("grain_samples")] / t[row][col("samples")])
                        .collect();
                    mean_sd(&v).0
                };
                let mut line = format!(
                    "| ({}, y = {}) | {:.1} |",
                    layer_name(lay),
                    fmt(t[col("y")]),
                    nps
                );
                for q in 0..QUANTITIES.len() {
                    match here.iter().find(|c| c.q == q) {
                        Some(c) => {
                            let mark = if c.r > 2.0 { "**" } else { "" };
                            let _ = write!(
                                line,
                                " {} ± {} / {} ± {} ({mark}{:.2}{mark}) |",
                                fmt(c.a.0),
                                fmt(c.a.1),
                                fmt(c.b.0),
                                fmt(c.b.1),
                                c.r
                            );
                        }
                        None => line += " – |",
                    }
                }
                l!("{line}");
            }
        }
        l!("");
        l!(
            "Raw comparisons (every pair, mesh and quantity): `{}.csv`.",
            Path::new(&self.args.out)
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
        );
        (s, csv)
    }
}
