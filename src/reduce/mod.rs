//! The reduce stage: a campaign's finished jobs into ensemble tables, fitted
//! laws and a report, under `results/<campaign>/reduce/`.
//!
//! | file | what |
//! |---|---|
//! | `meshes.csv` | per scene cell and mesh: mean and standard deviation over seeds of every quantity |
//! | `fits.csv`, `fits.json` | every fit: parameters, uncertainties, χ², points used |
//! | `curves.csv` | the fitted laws, the derived relations and the kinetic-theory curves, sampled |
//! | `checks.csv` | the derived relations and the kinetic curve against the data they were not fitted to |
//! | `steady.csv` | first against second half of the window, per mesh, against the seed spread |
//! | `tg_center.csv` | `Tg(t)` of the (a)-layer bin `−Δy < y ≤ 0`, per job |
//! | `bursts.csv`, `burst_peaks.csv` | bursts of that series ([`bursts`]): the count per job, and each burst |
//! | `ejecta.csv` | ejecta-angle histogram of the deleted grains, per cell |
//! | `snapshot_grains.csv`, `snapshot_contacts.csv`, `snapshot.json` | one stored frame and its contact forces |
//! | `REPORT.md` | the fitted laws written out, with a short reading |
//!
//! Everything is computed from the jobs' archive entries
//! ([`crate::store::archive`]: the `/observables` tables and the last frame
//! of each job's `frames.h5`), in a fixed order, so the same jobs give the
//! same bytes whether their directories are present, absent or partly so. A
//! finished job without a valid entry is read from its directory, and its
//! entry written, first.

pub mod bursts;
pub mod fit;
pub mod kinetic;
mod laws;
mod report;

use crate::campaign::file::CampaignJob;
use crate::campaign::Campaign;
use crate::dem::jet::Dispersity;
use crate::engine::archived::{damaged_warning, entry_of};
use crate::engine::campaign::jobs_dir;
use crate::error::{Error, Result};
use crate::math::Real;
use crate::store::archive::{Archive, Entry, Lookup, Snapshot};
use crate::store::done::{finished, Finished};
use crate::store::frames::Table;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

pub use laws::FitRow;

/// Densest packing of equal disks, `π/(2√3)`.
pub const PHI_MAX: Real = 0.906_899_682_117_108_9;
/// Fewest grain samples a mesh needs, in every seed, to enter a fit.
pub const MIN_GRAIN_SAMPLES: f64 = 100.0;
/// Layer names.
pub const LAYER_NAMES: [&str; 3] = ["a", "b", "c"];

/// The quantities of `meshes.csv`, each with `_mean` and `_std` columns.
pub const QUANTITIES: [&str; 19] = [
    "vx",
    "vy",
    "abs_vy",
    "tg",
    "sqrt_2tg",
    "phi",
    "phi_over_phimax",
    "sxx",
    "syy",
    "sxy",
    "p",
    "dxy",
    "i_t",
    "i_s",
    "mu_star",
    "z",
    "no_contact",
    "dxy_over_sqrt_tg",
    "shear_ratio",
];

/// A scene cell: what differs between cells but not between seeds.
#[derive(Clone, Debug, PartialEq, PartialOrd)]
pub struct Cell {
    /// Bi- or mono-disperse.
    pub dispersity: Dispersity,
    /// μp.
    pub mu_p: Real,
    /// Material name.
    pub material: String,
    /// `φ̃0`.
    pub phi0: Real,
}

impl Cell {
    fn of(j: &CampaignJob) -> Self {
        Cell {
            dispersity: j.dispersity,
            mu_p: j.mu_p,
            material: j.material.clone(),
            phi0: j.phi0,
        }
    }

    /// The group (dispersity, μp, material) the cell belongs to.
    pub fn group(&self) -> Group {
        Group {
            dispersity: self.dispersity,
            mu_p: self.mu_p,
            material: self.material.clone(),
        }
    }
}

/// A group of cells fitted together: the same grains at every `φ̃0`.
#[derive(Clone, Debug, PartialEq, PartialOrd)]
pub struct Group {
    /// Bi- or mono-disperse.
    pub dispersity: Dispersity,
    /// μp.
    pub mu_p: Real,
    /// Material name.
    pub material: String,
}

/// `bi` or `mono`.
pub fn dispersity_name(d: Dispersity) -> &'static str {
    match d {
        Dispersity::Bi => "bi",
        Dispersity::Mono => "mono",
    }
}

/// What one finished job measured.
struct JobData {
    seed: u64,
    meshes: Table,
    halves: [Table; 2],
    tg: Table,
    exits: Table,
    /// Where the data came from (the archive entry), for messages.
    frames: PathBuf,
    /// The last stored frame and its contact forces.
    snapshot: Snapshot,
    /// `measure.interval` of the job (d/u0).
    interval: Real,
}

/// The ensemble of one mesh of one cell.
#[derive(Clone, Debug)]
pub struct MeshEnsemble {
    /// Layer (0 = (a)).
    pub layer: usize,
    /// Bin (0 = `k = −5`).
    pub bin: usize,
    /// Centre `x`, `y` (d).
    pub x: Real,
    /// Centre `y` (d).
    pub y: Real,
    /// Seeds.
    pub seeds: usize,
    /// Fewest grain samples over the seeds.
    pub grain_samples_min: Real,
    /// The mesh enters the fits.
    pub in_fit: bool,
    /// Per quantity (in [`QUANTITIES`] order): the value of each seed.
    pub per_seed: Vec<Vec<Real>>,
    /// Per quantity: mean over seeds.
    pub mean: Vec<Real>,
    /// Per quantity: standard deviation over seeds (NaN with one seed).
    pub std: Vec<Real>,
}

impl MeshEnsemble {
    /// Mean of quantity `q`.
    pub fn mean_of(&self, q: &str) -> Real {
        self.mean[qi(q)]
    }

    /// Standard error of the ensemble mean of `q`: `std/√seeds`.
    pub fn stderr_of(&self, q: &str) -> Real {
        self.std[qi(q)] / (self.seeds as Real).sqrt()
    }
}

/// Index of a quantity in [`QUANTITIES`].
fn qi(q: &str) -> usize {
    QUANTITIES
        .iter()
        .position(|&n| n == q)
        .unwrap_or_else(|| panic!("unknown quantity {q}"))
}

/// One cell's ensemble.
#[derive(Clone, Debug)]
pub struct CellEnsemble {
    /// The cell.
    pub cell: Cell,
    /// Restitution `e` and `tc` of its material.
    pub e: Real,
    /// Collision time.
    pub tc: Real,
    /// Seeds reduced.
    pub seeds: Vec<u64>,
    /// Its meshes, layer-major.
    pub meshes: Vec<MeshEnsemble>,
    /// Steady-state check per mesh: for `tg`, `phi`, `p`: (first-half mean, second-half mean, seed std).
    pub steady: Vec<[(Real, Real, Real); 3]>,
}

/// What `granjet reduce` did.
#[derive(Debug, Default)]
pub struct ReduceReport {
    /// Jobs reduced.
    pub jobs: usize,
    /// Jobs of the campaign not finished (skipped).
    pub missing: Vec<String>,
    /// Finished jobs whose products do not match the sizes and SHA-256 their
    /// `DONE` recorded (skipped): id and what is wrong.
    pub damaged: Vec<(String, String)>,
    /// Scene cells.
    pub cells: usize,
    /// Fits made (successful, failed).
    pub fits: (usize, usize),
    /// Files written.
    pub files: Vec<PathBuf>,
}

fn col(t: &Table, path: &Path, name: &str) -> Result<usize> {
    t.columns.iter().position(|c| c == name).ok_or_else(|| {
        Error::input(
            path,
            None,
            format!(
                "table /observables/{} has no column `{name}`; the job was made by another version: rerun it",
                t.name
            ),
        )
    })
}

fn load_job(entry: Entry, path: PathBuf, seed: u64, interval: Real) -> Result<JobData> {
    let rd = |name: &str| {
        entry.table(name).ok_or_else(|| {
            Error::input(
                &path,
                None,
                format!("the archive entry has no table `{name}`; run the job again"),
            )
        })
    };
    Ok(JobData {
        seed,
        meshes: rd("meshes")?,
        halves: [rd("meshes_first_half")?, rd("meshes_second_half")?],
        tg: rd("tg_center")?,
        exits: rd("exits")?,
        snapshot: entry.snapshot,
        frames: path,
        interval,
    })
}

/// The archive entry of job `j` (directory `dir`): the valid entry, else
/// the one read from its finished, intact directory (and written). `None`
/// when there is neither, with the job added to `report`'s missing or
/// damaged jobs.
fn job_entry(
    archive: &Archive,
    j: &CampaignJob,
    dir: &Path,
    report: &mut ReduceReport,
) -> Result<Option<Entry>> {
    let mut bad_entry = None;
    match archive.lookup(&j.id) {
        Lookup::Valid(e) => return Ok(Some(*e)),
        Lookup::Damaged { path, why } => {
            eprintln!(
                "{}",
                damaged_warning(&path, &why, "the job is read from its directory")
            );
            bad_entry = Some(format!(
                "archive entry {} is damaged: {why}",
                path.display()
            ));
        }
        Lookup::Absent => {}
    }
    // Every product against its SHA-256: a damaged job must not
    // enter the ensemble looking finished.
    match finished(dir, &j.id, true) {
        Finished::Intact => {
            let e = entry_of(j, dir)?;
            archive.write(&e)?;
            Ok(Some(e))
        }
        Finished::No => {
            match bad_entry {
                Some(why) => report.damaged.push((j.id.clone(), why)),
                None => report.missing.push(j.id.clone()),
            }
            Ok(None)
        }
        f => {
            report
                .damaged
                .extend(f.problem().map(|why| (j.id.clone(), why)));
            Ok(None)
        }
    }
}

/// One mesh of one job: where it is, its grain samples and its quantities.
struct SeedMesh {
    layer: usize,
    bin: usize,
    x: Real,
    y: Real,
    grain_samples: Real,
    /// In [`QUANTITIES`] order.
    q: Vec<Real>,
}

/// The per-seed value of every quantity of every mesh of a `meshes` table.
fn quantities(t: &Table, path: &Path) -> Result<Vec<SeedMesh>> {
    let c = |n: &str| col(t, path, n);
    let (layer, bin, x, y, gs) = (
        c("layer")?,
        c("bin")?,
        c("x")?,
        c("y")?,
        c("grain_samples")?,
    );
    let idx: Vec<usize> = [
        "vx",
        "vy",
        "tg",
        "phi",
        "sxx",
        "syy",
        "sxy",
        "p",
        "dxy",
        "i_t",
        "i_s",
        "mu_star",
        "z",
        "no_contact",
    ]
    .iter()
    .map(|n| c(n))
    .collect::<Result<_>>()?;
    Ok(t.rows
        .iter()
        .map(|r| {
            let g = |k: usize| r[idx[k]];
            let (vx, vy, tg, phi, sxx, syy, sxy, p, dxy) =
                (g(0), g(1), g(2), g(3), g(4), g(5), g(6), g(7), g(8));
            let sgn = crate::measure::shear_sign(dxy);
            // Grain mass m = 1 and diameter d = 1 (the model's units).
            let q = vec![
                vx,
                vy,
                vy.abs(),
                tg,
                (2.0 * tg).sqrt(),
                phi,
                phi / PHI_MAX,
                sxx,
                syy,
                sxy,
                p,
                dxy,
                g(9),
                g(10),
                g(11),
                g(12),
                g(13),
                dxy.abs() / tg.sqrt(),
                -sxy * sgn / (dxy * dxy),
            ];
            SeedMesh {
                layer: r[layer] as usize,
                bin: r[bin] as usize,
                x: r[x],
                y: r[y],
                grain_samples: r[gs],
                q,
            }
        })
        .collect())
}

fn mean_std(v: &[Real]) -> (Real, Real) {
    let n = v.len() as Real;
    let m = v.iter().sum::<Real>() / n;
    if v.len() < 2 {
        return (m, Real::NAN);
    }
    let var = v.iter().map(|x| (x - m) * (x - m)).sum::<Real>() / (n - 1.0);
    (m, var.sqrt())
}

/// Build a cell's ensemble from its jobs (sorted by seed).
fn ensemble(cell: Cell, e: Real, tc: Real, jobs: &[JobData]) -> Result<CellEnsemble> {
    let per_job: Vec<_> = jobs
        .iter()
        .map(|j| quantities(&j.meshes, &j.frames))
        .collect::<Result<_>>()?;
    let halves: Vec<[Vec<_>; 2]> = jobs
        .iter()
        .map(|j| -> Result<[Vec<_>; 2]> {
            Ok([
                quantities(&j.halves[0], &j.frames)?,
                quantities(&j.halves[1], &j.frames)?,
            ])
        })
        .collect::<Result<_>>()?;
    let n_mesh = per_job[0].len();
    let mut meshes = Vec::with_capacity(n_mesh);
    let mut steady = Vec::with_capacity(n_mesh);
    for m in 0..n_mesh {
        let SeedMesh {
            layer, bin, x, y, ..
        } = per_job[0][m];
        let per_seed: Vec<Vec<Real>> = (0..QUANTITIES.len())
            .map(|q| per_job.iter().map(|j| j[m].q[q]).collect())
            .collect();
        let (mean, std): (Vec<Real>, Vec<Real>) = per_seed.iter().map(|v| mean_std(v)).unzip();
        let gs_min = per_job
            .iter()
            .map(|j| j[m].grain_samples)
            .fold(Real::INFINITY, Real::min);
        let finite_all = |q: &str| per_seed[qi(q)].iter().all(|v| v.is_finite());
        let in_fit = layer < 2
            && gs_min >= MIN_GRAIN_SAMPLES
            && per_seed[qi("p")].iter().all(|&p| p > 0.0)
            && per_seed[qi("dxy")].iter().all(|&d| d != 0.0)
            && [
                "phi",
                "i_t",
                "i_s",
                "mu_star",
                "dxy_over_sqrt_tg",
                "shear_ratio",
            ]
            .iter()
            .all(|q| finite_all(q));
        let st = ["tg", "phi", "p"].map(|q| {
            let k = qi(q);
            let h = |s: usize| mean_std(&halves.iter().map(|j| j[s][m].q[k]).collect::<Vec<_>>()).0;
            (h(0), h(1), std[k])
        });
        steady.push(st);
        meshes.push(MeshEnsemble {
            layer,
            bin,
            x,
            y,
            seeds: jobs.len(),
            grain_samples_min: gs_min,
            in_fit,
            per_seed,
            mean,
            std,
        });
    }
    Ok(CellEnsemble {
        cell,
        e,
        tc,
        seeds: jobs.iter().map(|j| j.seed).collect(),
        meshes,
        steady,
    })
}

/// Format a number for the tables (shortest round-trip form; `NaN` when missing).
pub fn num(v: Real) -> String {
    format!("{v}")
}

/// A CSV field, quoted when it holds a comma or a quote.
pub fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// Write `text` to `path` through a temporary file and a rename.
pub fn write_file(path: &Path, text: &str) -> Result<()> {
    Ok(crate::store::atomic::write_atomic(path, text.as_bytes())?)
}

fn cell_fields(c: &Cell) -> String {
    format!(
        "{},{},{},{}",
        dispersity_name(c.dispersity),
        num(c.mu_p),
        field(&c.material),
        num(c.phi0)
    )
}

fn meshes_csv(cells: &[CellEnsemble]) -> String {
    let mut s = String::from(
        "dispersity,mu_p,material,tc,e,phi0,layer,bin,x,y,seeds,grain_samples_min,in_fit",
    );
    for q in QUANTITIES {
        let _ = write!(s, ",{q}_mean,{q}_std");
    }
    s.push('\n');
    for c in cells {
        for m in &c.meshes {
            let cf = &c.cell;
            let _ = write!(
                s,
                "{},{},{},{},{},{},{},{},{},{},{},{},{}",
                dispersity_name(cf.dispersity),
                num(cf.mu_p),
                field(&cf.material),
                num(c.tc),
                num(c.e),
                num(cf.phi0),
                LAYER_NAMES[m.layer],
                m.bin,
                num(m.x),
                num(m.y),
                m.seeds,
                num(m.grain_samples_min),
                u8::from(m.in_fit)
            );
            for (a, b) in m.mean.iter().zip(&m.std) {
                let _ = write!(s, ",{},{}", num(*a), num(*b));
            }
            s.push('\n');
        }
    }
    s
}

fn steady_csv(cells: &[CellEnsemble]) -> String {
    let mut s = String::from(
        "dispersity,mu_p,material,phi0,layer,bin,in_fit,quantity,first_half,second_half,difference,seed_std,difference_over_std\n",
    );
    for c in cells {
        for (m, st) in c.meshes.iter().zip(&c.steady) {
            for (q, (a, b, sd)) in ["tg", "phi", "p"].iter().zip(st) {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{q},{},{},{},{},{}",
                    cell_fields(&c.cell),
                    LAYER_NAMES[m.layer],
                    m.bin,
                    u8::from(m.in_fit),
                    num(*a),
                    num(*b),
                    num(b - a),
                    num(*sd),
                    num((b - a) / sd)
                );
            }
        }
    }
    s
}

/// Ejecta angle `ψ = atan2(vx, |vy|)` in degrees: 0° along the target, 90° straight back.
pub fn ejecta_angle_deg(vx: Real, vy: Real) -> Real {
    vx.atan2(vy.abs()).to_degrees()
}

/// Width of the ejecta-angle histogram's bins (degrees).
pub const EJECTA_BIN_DEG: Real = 5.0;

fn ejecta_csv(cells: &[(Cell, Vec<&JobData>)]) -> Result<String> {
    let mut s = String::from("dispersity,mu_p,material,phi0,angle_lo,angle_hi,count,fraction\n");
    let nb = (180.0 / EJECTA_BIN_DEG) as usize;
    for (cell, jobs) in cells {
        let mut counts = vec![0u64; nb];
        for j in jobs {
            let (vx, vy) = (
                col(&j.exits, &j.frames, "vx")?,
                col(&j.exits, &j.frames, "vy")?,
            );
            for r in &j.exits.rows {
                let a = ejecta_angle_deg(r[vx], r[vy]);
                let b = (((a + 90.0) / EJECTA_BIN_DEG).floor() as usize).min(nb - 1);
                counts[b] += 1;
            }
        }
        let total: u64 = counts.iter().sum();
        for (b, &n) in counts.iter().enumerate() {
            let lo = -90.0 + b as Real * EJECTA_BIN_DEG;
            let _ = writeln!(
                s,
                "{},{},{},{n},{}",
                cell_fields(cell),
                num(lo),
                num(lo + EJECTA_BIN_DEG),
                num(if total > 0 {
                    n as Real / total as Real
                } else {
                    Real::NAN
                })
            );
        }
    }
    Ok(s)
}

fn tg_csv(cells: &[(Cell, Vec<&JobData>)], tc: &BTreeMap<String, Real>) -> Result<String> {
    let mut s = String::from("dispersity,mu_p,material,tc,phi0,seed,t,tg\n");
    for (cell, jobs) in cells {
        for j in jobs {
            let (t, tg) = (col(&j.tg, &j.frames, "t")?, col(&j.tg, &j.frames, "tg")?);
            for r in &j.tg.rows {
                let _ = writeln!(
                    s,
                    "{},{},{},{},{},{},{},{}",
                    dispersity_name(cell.dispersity),
                    num(cell.mu_p),
                    field(&cell.material),
                    num(tc[&cell.material]),
                    num(cell.phi0),
                    j.seed,
                    num(r[t]),
                    num(r[tg])
                );
            }
        }
    }
    Ok(s)
}

/// `bursts.csv` (one row per job), `burst_peaks.csv` (one row per burst)
/// and the bursts section of `REPORT.md`.
fn bursts_csv(
    cells: &[(Cell, Vec<&JobData>)],
    tc: &BTreeMap<String, Real>,
) -> Result<(String, String, String)> {
    let mut md = format!(
        "## Bursts of Tg(t) in the (a)-layer bin −Δy < y ≤ 0\n\n\
         A burst is a run of samples at t ≥ {} d/u0 whose ln Tg exceeds its running median \
         over ±{} d/u0 by more than {} σ, σ being 1.4826 × the median absolute deviation of \
         that residual over the run; runs less than {} d/u0 apart count as one \
         (`bursts.csv`, each burst in `burst_peaks.csv`). `max excess` is the largest \
         residual of the run in units of σ.\n\n\
         | dispersity | μp | material | tc | φ̃0 | seed | samples | median Tg | σ | max excess | bursts |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
        bursts::BURST_SKIP,
        0.5 * bursts::BURST_WINDOW,
        bursts::BURST_SIGMAS,
        bursts::BURST_MERGE
    );
    let mut counts = String::from(
        "dispersity,mu_p,material,tc,phi0,seed,interval,t_from,t_to,samples,tg_median,sigma_ln,max_excess,bursts\n",
    );
    let mut peaks = String::from(
        "dispersity,mu_p,material,tc,phi0,seed,t_start,t_end,t_peak,tg_peak,baseline\n",
    );
    for (cell, jobs) in cells {
        for j in jobs {
            let (t, tg) = (col(&j.tg, &j.frames, "t")?, col(&j.tg, &j.frames, "tg")?);
            let series: Vec<(Real, Real)> = j.tg.rows.iter().map(|r| (r[t], r[tg])).collect();
            let b = bursts::count_bursts(&series);
            let key = format!(
                "{},{},{},{},{},{}",
                dispersity_name(cell.dispersity),
                num(cell.mu_p),
                field(&cell.material),
                num(tc[&cell.material]),
                num(cell.phi0),
                j.seed
            );
            let _ = writeln!(
                counts,
                "{key},{},{},{},{},{},{},{},{}",
                num(j.interval),
                num(b.span.0),
                num(b.span.1),
                b.samples,
                num(b.median),
                num(b.sigma),
                num(b.max_excess),
                b.bursts.len()
            );
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} | {:.3e} | {:.2} | {:.2} | {} |",
                dispersity_name(cell.dispersity),
                cell.mu_p,
                cell.material,
                tc[&cell.material],
                cell.phi0,
                j.seed,
                b.samples,
                b.median,
                b.sigma,
                b.max_excess,
                b.bursts.len()
            );
            for p in &b.bursts {
                let _ = writeln!(
                    peaks,
                    "{key},{},{},{},{},{}",
                    num(p.t_start),
                    num(p.t_end),
                    num(p.t_peak),
                    num(p.tg_peak),
                    num(p.baseline)
                );
            }
        }
    }
    Ok((counts, peaks, md))
}

/// The snapshot of one job: its last stored frame and final contact forces.
fn snapshot(cell: &Cell, job: &JobData) -> Result<(String, String, String)> {
    let s = &job.snapshot;
    let group = |name: &str| {
        s.groups
            .iter()
            .find(|g| g.name == name)
            .map(|g| g.particles())
            .ok_or_else(|| {
                Error::input(
                    &job.frames,
                    None,
                    format!("the archive entry has no snapshot group `{name}`; run the job again"),
                )
            })
    };
    let (t, jet, wall) = (s.t, group("jet")?, group("wall")?);
    let mut grains = String::from("x,y,r,species,kind\n");
    let mut at = BTreeMap::new();
    for (kind, list) in [("jet", &jet), ("wall", &wall)] {
        for q in list.iter() {
            let (p, d, sp) = (q.pos, q.diameter, q.species);
            at.insert(q.id, p);
            let _ = writeln!(
                grains,
                "{},{},{},{sp},{kind}",
                num(p[0]),
                num(p[1]),
                num(d / 2.0)
            );
        }
    }
    let contacts = s.contacts.table();
    let mut cs = String::from("x0,y0,x1,y1,force\n");
    for r in &contacts.rows {
        if let (Some(a), Some(b)) = (at.get(&(r[0] as i64)), at.get(&(r[1] as i64))) {
            let _ = writeln!(
                cs,
                "{},{},{},{},{}",
                num(a[0]),
                num(a[1]),
                num(b[0]),
                num(b[1]),
                num(r[2].hypot(r[3]))
            );
        }
    }
    let meta = serde_json::json!({
        "dispersity": dispersity_name(cell.dispersity),
        "mu_p": cell.mu_p,
        "material": cell.material,
        "phi0": cell.phi0,
        "seed": job.seed,
        "t": t,
    });
    Ok((grains, cs, format!("{meta:#}\n")))
}

/// Reduce campaign `c` whose jobs are under `results`.
pub fn reduce(c: &Campaign, results: &Path) -> Result<ReduceReport> {
    let root = jobs_dir(results, c);
    let archive = Archive::of_results(results);
    let mut report = ReduceReport::default();
    let mut by_cell: Vec<(Cell, Vec<(u64, &CampaignJob)>)> = Vec::new();
    for j in &c.jobs {
        let cell = Cell::of(j);
        match by_cell.iter_mut().find(|(k, _)| *k == cell) {
            Some((_, v)) => v.push((j.seed, j)),
            None => by_cell.push((cell, vec![(j.seed, j)])),
        }
    }
    by_cell.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
    let mut loaded: Vec<(Cell, Vec<JobData>, Real, Real)> = Vec::new();
    for (cell, mut jobs) in by_cell {
        jobs.sort_by_key(|(s, _)| *s);
        let mut data = Vec::new();
        let (tc, e) = jobs[0].1.spec.material().tc_e();
        for (seed, j) in jobs {
            let Some(entry) = job_entry(&archive, j, &root.join(&j.id), &mut report)? else {
                continue;
            };
            let interval = j.spec.measure.clone().unwrap_or_default().interval;
            data.push(load_job(entry, archive.path(&j.id), seed, interval)?);
        }
        if !data.is_empty() {
            loaded.push((cell, data, e, tc));
        }
    }
    if loaded.is_empty() {
        return Err(Error::input(
            &c.path,
            None,
            format!(
                "no finished job of campaign {} under {}{}; run `granjet run {}` first",
                c.name,
                root.display(),
                match report.damaged.first() {
                    Some((id, why)) => format!(
                        " with intact products ({} damaged, e.g. {id}: {why})",
                        report.damaged.len()
                    ),
                    None => String::new(),
                },
                c.path.display()
            ),
        ));
    }
    report.jobs = loaded.iter().map(|l| l.1.len()).sum();
    report.cells = loaded.len();
    let cells: Vec<CellEnsemble> = loaded
        .iter()
        .map(|(cell, data, e, tc)| ensemble(cell.clone(), *e, *tc, data))
        .collect::<Result<_>>()?;
    let fits = laws::fit_all(&cells);
    report.fits = (
        fits.iter().filter(|f| f.result.is_ok()).count(),
        fits.iter().filter(|f| f.result.is_err()).count(),
    );
    let jobs_of: Vec<(Cell, Vec<&JobData>)> = loaded
        .iter()
        .map(|(cell, d, _, _)| (cell.clone(), d.iter().collect()))
        .collect();
    let tc: BTreeMap<String, Real> = loaded
        .iter()
        .map(|(cell, _, _, tc)| (cell.material.clone(), *tc))
        .collect();
    // The snapshot: the densest cell of the first group, its first seed.
    let first = &loaded[0].0.group();
    let (snap_cell, snap_jobs, _, _) = loaded
        .iter()
        .filter(|l| l.0.group() == *first)
        .max_by(|a, b| a.0.phi0.total_cmp(&b.0.phi0))
        .expect("a loaded cell");
    let (sg, sc, sm) = snapshot(snap_cell, &snap_jobs[0])?;
    let (bursts_counts, bursts_peaks, bursts_md) = bursts_csv(&jobs_of, &tc)?;
    // Written into a directory of its own and put in place whole, so that
    // `reduce/` holds the outputs of one run, never a mix of two.
    let dir = results.join(&c.name).join("reduce");
    let top = results.join(&c.name);
    std::fs::create_dir_all(&top).map_err(Error::io(&top))?;
    let staging = crate::store::atomic::staging_dir(&dir)?;
    let files = [
        ("meshes.csv", meshes_csv(&cells)),
        ("steady.csv", steady_csv(&cells)),
        ("fits.csv", laws::fits_csv(&fits)),
        ("fits.json", laws::fits_json(&fits)),
        ("curves.csv", laws::curves_csv(&cells, &fits)),
        ("checks.csv", laws::checks_csv(&cells, &fits)),
        ("tg_center.csv", tg_csv(&jobs_of, &tc)?),
        ("bursts.csv", bursts_counts),
        ("burst_peaks.csv", bursts_peaks),
        ("ejecta.csv", ejecta_csv(&jobs_of)?),
        ("snapshot_grains.csv", sg),
        ("snapshot_contacts.csv", sc),
        ("snapshot.json", sm),
        (
            "REPORT.md",
            report::markdown(c, &cells, &fits, &report.missing, &report.damaged) + &bursts_md,
        ),
    ];
    let half = files.len() / 2;
    report.files = files.iter().map(|(name, _)| dir.join(name)).collect();
    let written = files.iter().enumerate().try_for_each(|(i, (name, text))| {
        if i == half {
            crate::store::kill_point::reached("reduce");
        }
        write_file(&staging.join(name), text)
    });
    let placed = written.and_then(|()| Ok(crate::store::atomic::replace_dir(&staging, &dir)?));
    if placed.is_err() {
        let _ = std::fs::remove_dir_all(&staging);
    }
    placed?;
    Ok(report)
}
