//! `granjet export lammps`: the initial state of a job as a LAMMPS data file
//! (`data.grains`) and an input script (`in.granjet`) with the same grains,
//! contact law, target springs, time step and number of steps, so that both
//! engines can be timed on the same scene.
//!
//! The conversions, and what LAMMPS cannot reproduce, are stated in the
//! header of `in.granjet`:
//!
//! - **Dashpots.** granjet's normal force is `Fn = kn δ − ηn (g·n)`; LAMMPS
//!   `gran/hooke/history` uses `Fn = kn δ − meff γn (g·n)` with the pair's
//!   effective mass `meff = mi mj/(mi + mj)`. So `γn = ηn/meff` and
//!   `γt = ηt/meff`, which is exact only when every pair that can touch has
//!   the same `meff`; the export refuses scenes where it does not (for the
//!   model's equal-mass grains `meff = m/2`, `γn = 2 ηn/m`).
//! - **Masses.** `atom_style sphere` computes a grain's mass from its density
//!   as that of a sphere, `m = ρ π d³/6`, also in 2D; the data file gives
//!   `ρ = 6 m/(π d³)` so the masses are granjet's.

use crate::dem::grains::Kind;
use crate::error::{Error, Result};
use crate::math::Real;
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use std::collections::BTreeMap;
use std::f64::consts::PI;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// Name of the data file in the output directory.
pub const DATA_FILE: &str = "data.grains";
/// Name of the input script in the output directory.
pub const SCRIPT_FILE: &str = "in.granjet";
/// Name of the optional dump file (written by LAMMPS, relative to its working directory).
pub const DUMP_FILE: &str = "dump.grains";

/// Choices of the export that are not in the job.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    /// Write a custom dump (`id type x y vx vy radius mass`, floats as
    /// `%.17g`, so a dumped state is the simulated one to the last bit)
    /// every this many steps.
    pub dump_every: Option<u64>,
    /// Dump only from this simulated time (d/u0) on: `dump_modify delay`
    /// with the first step at or after it (e.g. the measurement window's
    /// start). Without it the dump starts at step 0.
    pub dump_from: Option<Real>,
    /// Delete the jet grains outside the exit box every this many steps
    /// (`fix evaporate`, which also forces a neighbour-list rebuild then).
    pub exit_every: u64,
    /// Use `gran/hooke/history` even for a frictionless material (by default
    /// a frictionless scene uses `gran/hooke`, the same forces without the
    /// tangential history, as granjet keeps none either).
    pub history_always: bool,
}

impl Default for Options {
    fn default() -> Self {
        Options {
            dump_every: None,
            dump_from: None,
            exit_every: 100,
            history_always: false,
        }
    }
}

/// The LAMMPS coefficients of the contact law, derived from granjet's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    /// `kn` (force/distance), as granjet's.
    pub kn: Real,
    /// `kt`, as granjet's.
    pub kt: Real,
    /// `γn = ηn/meff` (1/time).
    pub gamma_n: Real,
    /// `γt = ηt/meff` (1/time).
    pub gamma_t: Real,
    /// `xmu = μp`.
    pub xmu: Real,
    /// The effective mass shared by every pair that can touch.
    pub meff: Real,
}

/// An export, ready to be written.
#[derive(Clone, Debug)]
pub struct Export {
    /// Text of `data.grains`.
    pub data: String,
    /// Text of `in.granjet`.
    pub script: String,
    /// The contact coefficients used.
    pub coefficients: Coefficients,
    /// Grains written.
    pub atoms: usize,
    /// Atom types (one per kind and species).
    pub types: usize,
    /// Wall bonds written.
    pub bonds: usize,
    /// Steps of the run.
    pub steps: u64,
    /// Time step.
    pub dt: Real,
}

/// One atom type: a kind and a species, with the diameters seen in it.
#[derive(Clone, Debug)]
struct AtomType {
    kind: Kind,
    species: u8,
    dmin: Real,
    dmax: Real,
    count: usize,
}

fn refuse(job: &Path, msg: impl Into<String>) -> Error {
    Error::input(job, None, msg)
}

/// Build the export of the job at `job_path` (already loaded as `spec`).
/// Nothing is written; scenes LAMMPS cannot reproduce are refused.
pub fn export(spec: &JobSpec, job_path: &Path, opts: Options) -> Result<Export> {
    if opts.exit_every == 0 {
        return Err(Error::Usage(
            "--exit-every 0: give a number of steps >= 1".into(),
        ));
    }
    if opts.dump_every == Some(0) {
        return Err(Error::Usage(
            "--dump-every 0: give a number of steps >= 1, or leave the option out for no dump"
                .into(),
        ));
    }
    if let Some(t) = opts.dump_from {
        if !t.is_finite() {
            return Err(Error::Usage(format!(
                "--dump-from {t}: give a finite time (d/u0)"
            )));
        }
        if opts.dump_every.is_none() {
            return Err(Error::Usage(
                "--dump-from needs --dump-every N (the dump it delays)".into(),
            ));
        }
    }
    let scene = Scene::build(spec, job_path)?;
    let sys = &scene.system;
    let g = &sys.grains;
    let n = g.len();
    if n == 0 {
        return Err(refuse(
            job_path,
            "the scene has no grains: nothing to export",
        ));
    }
    if sys.plane.is_some() {
        return Err(refuse(
            job_path,
            "the scene's test plane (`header.plane` of the grain list) is not exported to LAMMPS; remove it",
        ));
    }
    if !g.body_force.is_empty() && g.body_force.iter().any(|f| f.x != 0.0 || f.y != 0.0) {
        return Err(refuse(
            job_path,
            "grains with a `body_force` are not exported to LAMMPS; remove the body forces",
        ));
    }
    if let Some(k) = g.kind.iter().position(|&k| k == Kind::Fixed) {
        return Err(refuse(
            job_path,
            format!(
                "grain {} is `fixed`: fixed grains are not exported to LAMMPS (their contacts would need another effective mass); make it a wall grain",
                scene.labels[g.id[k] as usize]
            ),
        ));
    }
    // Stable id -> index in the arrays.
    let mut index = vec![usize::MAX; scene.labels.len()];
    for (k, &id) in g.id.iter().enumerate() {
        index[id as usize] = k;
    }

    // Atom types: jet species in order, then wall species.
    let mut types: BTreeMap<(u8, u8), AtomType> = BTreeMap::new();
    for k in 0..n {
        let key = (if g.kind[k] == Kind::Jet { 0 } else { 1 }, g.species[k]);
        let d = 2.0 * g.radius[k];
        let t = types.entry(key).or_insert(AtomType {
            kind: g.kind[k],
            species: g.species[k],
            dmin: d,
            dmax: d,
            count: 0,
        });
        t.dmin = t.dmin.min(d);
        t.dmax = t.dmax.max(d);
        t.count += 1;
    }
    let type_of: BTreeMap<(u8, u8), usize> =
        types.keys().enumerate().map(|(i, &k)| (k, i + 1)).collect();
    let atype = |k: usize| type_of[&(if g.kind[k] == Kind::Jet { 0 } else { 1 }, g.species[k])];
    let jet_types: Vec<usize> = types
        .iter()
        .filter(|(_, t)| t.kind == Kind::Jet)
        .map(|(k, _)| type_of[k])
        .collect();
    let wall_types: Vec<usize> = types
        .iter()
        .filter(|(_, t)| t.kind == Kind::Wall)
        .map(|(k, _)| type_of[k])
        .collect();

    // One effective mass for every pair that can touch (jet-jet, jet-wall).
    let mut jet_masses: Vec<Real> = Vec::new();
    let mut all_masses: Vec<Real> = Vec::new();
    for k in 0..n {
        let m = g.mass[k];
        if g.kind[k] == Kind::Jet && !jet_masses.contains(&m) {
            jet_masses.push(m);
        }
        if !all_masses.contains(&m) {
            all_masses.push(m);
        }
    }
    let mut meffs: Vec<Real> = Vec::new();
    for &a in &jet_masses {
        for &b in &all_masses {
            meffs.push(a * b / (a + b));
        }
    }
    let meff = meffs.first().copied().unwrap_or(0.5 * g.mass[0]);
    let (lo, hi) = meffs
        .iter()
        .fold((meff, meff), |(lo, hi), &m| (lo.min(m), hi.max(m)));
    if hi > lo * (1.0 + 1e-12) {
        return Err(refuse(
            job_path,
            format!(
                "grains that can touch have different effective masses ({lo} to {hi}): LAMMPS scales its dashpots with each pair's effective mass, granjet's ηn is the same for every pair, so no single γn matches; give the jet and wall grains one mass"
            ),
        ));
    }
    let mat = sys.material;
    let c = Coefficients {
        kn: mat.kn,
        kt: mat.kt,
        gamma_n: mat.eta_n / meff,
        gamma_t: mat.eta_t / meff,
        xmu: mat.mu_p,
        meff,
    };

    // Tethers: one spring constant and one dashpot, anchored at the start
    // position, on exactly the wall grains (fix spring/self + fix viscous).
    let mut tether_k: Option<(Real, Real)> = None;
    let mut tethered = vec![false; n];
    for t in &sys.tethers {
        let k = index[t.grain as usize];
        let label = scene.labels[t.grain as usize];
        if g.pos[k] != t.anchor {
            return Err(refuse(
                job_path,
                format!("the tether of grain {label} is anchored away from the grain's start position; `fix spring/self` anchors at the start: drop the tether's `anchor`"),
            ));
        }
        match tether_k {
            None => tether_k = Some((t.k, t.eta)),
            Some(p) if p != (t.k, t.eta) => {
                return Err(refuse(
                    job_path,
                    format!("tethers differ (k, eta) = {p:?} and ({}, {}) at grain {label}: the export gives every tether the same `fix spring/self` and `fix viscous`; give all tethers one k and one eta", t.k, t.eta),
                ))
            }
            _ => {}
        }
        tethered[k] = true;
    }
    for (k, &tied) in tethered.iter().enumerate() {
        if (g.kind[k] == Kind::Wall) != tied {
            return Err(refuse(
                job_path,
                format!(
                    "grain {} is {} but {} a tether: the export tethers exactly the wall grains; tether every wall grain and no jet grain (or switch the tethers off)",
                    scene.labels[g.id[k] as usize],
                    if g.kind[k] == Kind::Wall { "a wall grain" } else { "a jet grain" },
                    if tied { "has" } else { "has no" }
                ),
            ));
        }
    }

    // Bonds: harmonic, one bond type per (k, rest); a dashpot other than 0 is not matched.
    let mut bond_types: Vec<(Real, Real)> = Vec::new();
    let mut bond_eta: Vec<Real> = Vec::new();
    let mut bonds: Vec<(usize, u32, u32)> = Vec::new();
    for b in &sys.bonds {
        let key = (b.k, b.rest);
        let t = match bond_types.iter().position(|&x| x == key) {
            Some(t) => t,
            None => {
                bond_types.push(key);
                bond_types.len() - 1
            }
        };
        if b.eta != 0.0 && !bond_eta.contains(&b.eta) {
            bond_eta.push(b.eta);
        }
        bonds.push((t + 1, b.a + 1, b.b + 1));
    }

    let data = data_file(&scene, &types, &atype, &bond_types, &bonds, job_path);
    let script = script(&ScriptInput {
        spec,
        job_path,
        scene: &scene,
        c: &c,
        types: &types,
        jet_types: &jet_types,
        wall_types: &wall_types,
        tether: tether_k,
        bond_types: &bond_types,
        bond_eta: &bond_eta,
        nbonds: bonds.len(),
        opts,
    });
    Ok(Export {
        data,
        script,
        coefficients: c,
        atoms: n,
        types: types.len(),
        bonds: bonds.len(),
        steps: scene.steps,
        dt: sys.dt,
    })
}

/// Write an export to `out` (created if needed): `data.grains` and `in.granjet`.
pub fn write(e: &Export, out: &Path) -> Result<[PathBuf; 2]> {
    std::fs::create_dir_all(out).map_err(Error::io(out))?;
    let data = out.join(DATA_FILE);
    let script = out.join(SCRIPT_FILE);
    for (p, text) in [(&data, &e.data), (&script, &e.script)] {
        let tmp = p.with_extension("tmp");
        std::fs::write(&tmp, text).map_err(Error::io(&tmp))?;
        std::fs::rename(&tmp, p).map_err(Error::io(p))?;
    }
    Ok([data, script])
}

/// The box of the data file: the exit box plus a margin, or the grains'
/// extent plus a margin without one.
fn bounds(scene: &Scene) -> (Real, Real, Real, Real) {
    const MARGIN: Real = 10.0;
    let g = &scene.system.grains;
    match scene.system.exit_box {
        Some(b) => (
            b.x_min - MARGIN,
            b.x_max + MARGIN,
            -b.y_abs_max - MARGIN,
            b.y_abs_max + MARGIN,
        ),
        None => {
            let (mut x0, mut x1, mut y0, mut y1) = (Real::MAX, Real::MIN, Real::MAX, Real::MIN);
            for p in &g.pos {
                x0 = x0.min(p.x);
                x1 = x1.max(p.x);
                y0 = y0.min(p.y);
                y1 = y1.max(p.y);
            }
            (x0 - MARGIN, x1 + MARGIN, y0 - MARGIN, y1 + MARGIN)
        }
    }
}

fn data_file(
    scene: &Scene,
    types: &BTreeMap<(u8, u8), AtomType>,
    atype: &dyn Fn(usize) -> usize,
    bond_types: &[(Real, Real)],
    bonds: &[(usize, u32, u32)],
    job_path: &Path,
) -> String {
    let g = &scene.system.grains;
    let n = g.len();
    let hybrid = !bonds.is_empty();
    let (x0, x1, y0, y1) = bounds(scene);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "LAMMPS data file written by granjet export lammps from {} (2D; density = 6 m/(pi d^3), since atom_style sphere takes a sphere's volume also in 2D)",
        job_path.display()
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "{n} atoms");
    let _ = writeln!(s, "{} atom types", types.len());
    if hybrid {
        let _ = writeln!(s, "{} bonds", bonds.len());
        let _ = writeln!(s, "{} bond types", bond_types.len());
    }
    let _ = writeln!(s);
    let _ = writeln!(s, "{x0} {x1} xlo xhi");
    let _ = writeln!(s, "{y0} {y1} ylo yhi");
    let _ = writeln!(s, "-0.5 0.5 zlo zhi");
    let _ = writeln!(s);
    // Atoms in stable-id order; LAMMPS id = stable id + 1.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&k| g.id[k]);
    if hybrid {
        let _ = writeln!(s, "Atoms # hybrid sphere bond\n");
    } else {
        let _ = writeln!(s, "Atoms # sphere\n");
    }
    for &k in &order {
        let d = 2.0 * g.radius[k];
        let rho = 6.0 * g.mass[k] / (PI * d * d * d);
        let (x, y) = (g.pos[k].x, g.pos[k].y);
        let id = g.id[k] + 1;
        let t = atype(k);
        if hybrid {
            // hybrid: id type x y z, then sphere's (diameter density), then bond's (molecule).
            let mol = if g.kind[k] == Kind::Wall { 1 } else { 0 };
            let _ = writeln!(s, "{id} {t} {x} {y} 0 {d} {rho} {mol}");
        } else {
            let _ = writeln!(s, "{id} {t} {d} {rho} {x} {y} 0");
        }
    }
    let _ = writeln!(s, "\nVelocities\n");
    for &k in &order {
        let id = g.id[k] + 1;
        let w = if g.kind[k] == Kind::Jet {
            g.omega[k]
        } else {
            0.0
        };
        let _ = writeln!(s, "{id} {} {} 0 0 0 {w}", g.vel[k].x, g.vel[k].y);
    }
    if hybrid {
        let _ = writeln!(s, "\nBonds\n");
        for (i, (t, a, b)) in bonds.iter().enumerate() {
            let _ = writeln!(s, "{} {t} {a} {b}", i + 1);
        }
    }
    s
}

struct ScriptInput<'a> {
    spec: &'a JobSpec,
    job_path: &'a Path,
    scene: &'a Scene,
    c: &'a Coefficients,
    types: &'a BTreeMap<(u8, u8), AtomType>,
    jet_types: &'a [usize],
    wall_types: &'a [usize],
    tether: Option<(Real, Real)>,
    bond_types: &'a [(Real, Real)],
    /// The bonds' dashpots other than 0 (none: matched).
    bond_eta: &'a [Real],
    nbonds: usize,
    opts: Options,
}

fn list(v: &[usize]) -> String {
    v.iter()
        .map(|t| t.to_string())
        .collect::<Vec<_>>()
        .join(" ")
}

/// The input script, header comment included.
fn script(i: &ScriptInput) -> String {
    let sys = &i.scene.system;
    let c = i.c;
    let mat = sys.material;
    let frictional = mat.mu_p > 0.0;
    let history = frictional || i.opts.history_always;
    let pair_style = if history {
        "gran/hooke/history"
    } else {
        "gran/hooke"
    };
    let steps = i.scene.steps;
    let dt = sys.dt;
    let t0 = sys.t0;
    let scheme = match i.spec.integrator.scheme {
        crate::dem::system::Scheme::Ab2 => "AB2",
        crate::dem::system::Scheme::VelocityVerlet => "velocity Verlet",
    };
    let mut s = String::new();
    let w = &mut s;
    macro_rules! l {
        ($($a:tt)*) => { let _ = writeln!(w, $($a)*); };
    }
    l!(
        "# LAMMPS input written by `granjet export lammps` from the job {}",
        i.job_path.display()
    );
    l!("# Run it where data.grains is: lmp -in in.granjet");
    l!("#");
    l!("# Matched exactly:");
    l!("# - the grains at the start: ids (granjet's stable id + 1), positions, velocities,");
    l!("#   diameters and masses (data.grains gives density = 6 m/(pi d^3), because");
    l!("#   atom_style sphere computes m = density * pi d^3/6, a sphere's volume, also in 2D);");
    l!("# - the normal contact: F = kn delta - eta_n (g.n) in granjet, F = kn delta - meff gamma_n (g.n)");
    l!("#   in {pair_style}, with meff = mi mj/(mi + mj); so gamma_n = eta_n/meff and");
    l!("#   gamma_t = eta_t/meff. Every pair that can touch (jet-jet, jet-wall) has");
    l!(
        "#   meff = {}, so the damping is the same force for every pair:",
        c.meff
    );
    l!(
        "#   kn = {}, eta_n = {} -> gamma_n = {}; kt = {}, eta_t = {} -> gamma_t = {};",
        c.kn,
        mat.eta_n,
        c.gamma_n,
        c.kt,
        mat.eta_t,
        c.gamma_t
    );
    l!("#   no clamp of the normal force at zero (limit_damping is off), as granjet;");
    l!(
        "# - friction: xmu = mu_p = {}, dampflag = 1 (tangential dashpot on), the Coulomb cap",
        c.xmu
    );
    l!("#   on |Fn| and the reset of the spring on sliding are the same rule in both;");
    if frictional {
        l!("#   grains rotate as discs (fix nve/sphere disc: I = m R^2/2);");
    } else {
        l!("#   frictionless: {pair_style} gives no tangential force, and the jet grains");
        l!("#   are integrated without rotation (fix nve), as granjet keeps no history or spin;");
    }
    l!("# - no contact between wall grains (neigh_modify exclude type); wall grains translate");
    l!("#   and do not rotate (fix nve);");
    if let Some((k, eta)) = i.tether {
        l!("# - tethers: spring k = {k} to the start position (fix spring/self, xy) and dashpot");
        l!("#   eta = {eta} on the absolute velocity (fix viscous: F = -gamma v, gamma = eta);");
    }
    if i.nbonds > 0 {
        if i.bond_eta.is_empty() {
            l!("# - wall bonds: bond_style harmonic E = K (r - r0)^2, so K = k/2 (no dashpot, as in the job);");
        } else {
            l!("# - wall bonds, spring part: bond_style harmonic E = K (r - r0)^2, so K = k/2;");
        }
    }
    l!(
        "# - time step dt = {dt} and {steps} steps: t = {t0} .. {}, as granjet's job;",
        t0 + steps as Real * dt
    );
    l!(
        "# - neighbour skin {} with a rebuild when a grain moved half of it.",
        i.spec.integrator.skin
    );
    l!("#");
    l!("# Not matched (trajectories differ; the cost per step is what compares):");
    l!("# - the integrator: LAMMPS runs velocity Verlet; this job uses {scheme};");
    if !i.bond_eta.is_empty() {
        l!(
            "# - the dashpot of the wall bonds (eta = {}) on the neighbours' relative velocity:",
            list_reals(i.bond_eta)
        );
        l!("#   no bond style of this build has one; only the bonds' springs are here;");
    }
    if history {
        l!("# - the tangential history: LAMMPS projects the shear displacement onto the new tangent");
        l!("#   each step, granjet keeps a scalar along the current tangent (the same to first");
        l!("#   order in the contact's rotation per step);");
    }
    if sys.exit_box.is_some() {
        l!("# - exits: granjet deletes a grain at the end of the step it left the exit box;");
        l!(
            "#   here fix evaporate deletes the jet grains outside it every {} steps (and forces",
            i.opts.exit_every
        );
        l!("#   a neighbour-list rebuild then), so a grain that left may fly on up to {} more steps", i.opts.exit_every - 1);
        l!("#   (it moves away from the flow, touching nothing). Not recorded (no exit table).");
    }
    l!("# - outputs: no frames, checkpoints or telemetry; thermo every output.frame_interval;");
    l!("#   a dump only with --dump-every (id type x y vx vy radius mass, floats as %.17g).");
    l!("");
    l!("units           lj");
    l!("dimension       2");
    l!("boundary        f f p");
    if i.nbonds > 0 {
        l!("atom_style      hybrid sphere bond");
    } else {
        l!("atom_style      sphere");
    }
    l!("atom_modify     map array");
    // Ghost cutoff: the pair cutoff, and a bond's length with room to stretch
    // (LAMMPS warns below 1.5 times the longest bond).
    let dmax = i.types.values().map(|t| t.dmax).fold(0.0, Real::max);
    let rest = i.bond_types.iter().map(|b| b.1).fold(0.0, Real::max);
    let cut = (dmax + i.spec.integrator.skin).max(1.6 * rest);
    l!("comm_modify     vel yes cutoff {cut}");
    l!("newton          off");
    l!("read_data       {DATA_FILE}");
    l!("");
    for (k, t) in i.types.iter() {
        let name = match t.kind {
            Kind::Jet => "jet",
            Kind::Wall => "wall",
            Kind::Fixed => "fixed",
        };
        let d = if t.dmin == t.dmax {
            format!("d = {}", t.dmin)
        } else {
            format!("d = {} .. {}", t.dmin, t.dmax)
        };
        l!(
            "# type {}: {name} grains of species {}, {d}, {} grains",
            type_index(i.types, *k),
            t.species,
            t.count
        );
    }
    l!("group           jet type {}", list(i.jet_types));
    if !i.wall_types.is_empty() {
        l!("group           wall type {}", list(i.wall_types));
    }
    l!("");
    l!("# {pair_style} kn kt gamma_n gamma_t xmu dampflag; gamma = eta/meff (per unit effective mass)");
    l!(
        "pair_style      {pair_style} {} {} {} {} {} 1",
        c.kn,
        c.kt,
        c.gamma_n,
        c.gamma_t,
        c.xmu
    );
    l!("pair_coeff      * *");
    if i.nbonds > 0 {
        l!("bond_style      harmonic");
        for (b, (k, rest)) in i.bond_types.iter().enumerate() {
            l!(
                "bond_coeff      {} {} {rest}   # K = k/2, k = {k}",
                b + 1,
                0.5 * k
            );
        }
        l!("special_bonds   lj 0 0 0");
    }
    l!("");
    l!("neighbor        {} bin", i.spec.integrator.skin);
    let mut nm = "neigh_modify    delay 0 every 1 check yes".to_string();
    for (a, &ta) in i.wall_types.iter().enumerate() {
        for &tb in &i.wall_types[a..] {
            let _ = write!(nm, " exclude type {ta} {tb}");
        }
    }
    l!("{nm}");
    l!("timestep        {dt}");
    l!("");
    if frictional {
        l!("fix             move_jet jet nve/sphere disc");
    } else {
        l!("fix             move_jet jet nve");
    }
    if !i.wall_types.is_empty() {
        l!("fix             move_wall wall nve");
    }
    if let Some((k, eta)) = i.tether {
        l!("fix             tether wall spring/self {k} xy");
        l!("fix             tether_dashpot wall viscous {eta}");
    }
    if let Some(b) = sys.exit_box {
        l!("# the exit box: grains outside it are deleted");
        l!(
            "region          exitbox block {} {} {} {} INF INF side out",
            b.x_min,
            b.x_max,
            -b.y_abs_max,
            b.y_abs_max
        );
        l!(
            "fix             exits jet evaporate {} {} exitbox 1",
            i.opts.exit_every,
            sys.grains.len()
        );
    }
    l!("fix             plane all enforce2d");
    l!("");
    let thermo = ((i.spec.output.frame_interval / dt).round() as u64).max(1);
    l!("variable        t equal {t0}+step*dt");
    l!("thermo_style    custom step v_t atoms ke cpu");
    l!("thermo_modify   lost warn norm no");
    l!("thermo          {thermo}");
    if let Some(every) = i.opts.dump_every {
        l!("dump            grains all custom {every} {DUMP_FILE} id type x y vx vy radius mass");
        l!("dump_modify     grains format float %.17g sort id");
        if let Some(t) = i.opts.dump_from {
            // The first step at or after t (a step within 1e-9 of it counts).
            let step = ((t - t0) / dt - 1e-9).ceil().max(0.0) as u64;
            l!(
                "# dumps from t = {t} on: steps >= {step} (t = {})",
                t0 + step as Real * dt
            );
            l!("dump_modify     grains delay {step}");
        }
    }
    l!("run             {steps}");
    s
}

fn type_index(types: &BTreeMap<(u8, u8), AtomType>, key: (u8, u8)) -> usize {
    types.keys().position(|&k| k == key).map_or(0, |p| p + 1)
}

fn list_reals(v: &[Real]) -> String {
    v.iter()
        .map(|x| x.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}
