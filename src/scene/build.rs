//! From a job specification to a ready [`System`], with what the job needs
//! to know about the scene (groups of grains for frames, the jet's tail).

use crate::dem::bonds::{Bond, Tether};
use crate::dem::contact::Plane;
use crate::dem::exits::ExitBox;
use crate::dem::grains::{GrainInit, Grains, Kind};
use crate::dem::jet::{JetGeometry, TargetSprings};
use crate::dem::rng::Rng;
use crate::dem::system::{System, SystemInit};
use crate::error::{Error, Result};
use crate::math::{Real, V2};
use crate::scene::grainlist::{GrainList, WORST_SHOWN};
use crate::scene::job::{ExitBoxSpec, JobSpec, SceneSpec};
use std::path::Path;

/// A group of grains written together to frames (`particles/<name>`).
#[derive(Clone, Debug, PartialEq)]
pub struct Group {
    /// Name in the H5MD file.
    pub name: &'static str,
    /// Kind of its grains.
    pub kind: Kind,
    /// Stable ids of its grains, in slot order.
    pub ids: Vec<u32>,
}

/// Facts about the jet scene, reported and recorded.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JetFacts {
    /// Lattice sites before thinning.
    pub sites: usize,
    /// Area fraction of the full lattice.
    pub phi_ini: Real,
    /// Time at which the jet's tail reaches the target.
    pub t_tail: Real,
}

/// A scene ready to run.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The system at step 0.
    pub system: System,
    /// User-facing id of each stable id (for grain lists, the file's id).
    pub labels: Vec<i64>,
    /// Groups, for frames.
    pub groups: Vec<Group>,
    /// Initial diameter of each stable id.
    pub diameter: Vec<Real>,
    /// Initial mass of each stable id.
    pub mass: Vec<Real>,
    /// Species of each stable id.
    pub species: Vec<u8>,
    /// Jet facts, for jet scenes.
    pub jet: Option<JetFacts>,
    /// Number of steps to run.
    pub steps: u64,
}

fn exit_box(s: ExitBoxSpec) -> ExitBox {
    ExitBox {
        x_min: s.x_min,
        x_max: s.x_max,
        y_abs_max: s.y_abs_max,
    }
}

impl Scene {
    /// Build the scene of `spec`; `job_path` locates relative grain-list files
    /// and names the job in errors.
    pub fn build(spec: &JobSpec, job_path: &Path) -> Result<Scene> {
        let material = spec.material();
        let (tc, _) = material.tc_e();
        let dt = spec.integrator.dt_over_tc * tc;
        let eta_w = spec.wall.eta_w_over_eta_n * material.eta_n;
        let eta_bond = spec.wall.bond_eta_over_eta_n() * material.eta_n;
        let mut rng = Rng::new(spec.seed);
        let (inits, labels, tethers, bonds, plane, bx, t0, jet) = match &spec.scene {
            SceneSpec::Jet(j) => {
                let geo = j.geometry();
                let springs = TargetSprings {
                    kw: spec.wall.kw,
                    eta_w,
                    eta_bond,
                    tethers: j.test.tethers,
                    bonds: j.test.bonds,
                };
                let s = geo.build(&springs, &mut rng);
                let bx = j
                    .exit_box
                    .map(exit_box)
                    .unwrap_or_else(|| JetGeometry::default_exit_box(s.back_x));
                let labels = (0..s.grains.len() as i64).collect();
                let facts = JetFacts {
                    sites: s.sites,
                    phi_ini: s.phi_ini,
                    t_tail: s.t_tail,
                };
                (
                    s.grains,
                    labels,
                    s.tethers,
                    s.bonds,
                    None,
                    Some(bx),
                    s.t0,
                    Some(facts),
                )
            }
            SceneSpec::Grains(g) => {
                let file = job_path.parent().unwrap_or(Path::new(".")).join(&g.file);
                let list = GrainList::load(&file)?;
                check_overlaps(&list, &file, spec.health.max_overlap)?;
                let (inits, labels, tethers, bonds, plane) = from_list(&list);
                let bx = list.header.exit_box.map(exit_box);
                (inits, labels, tethers, bonds, plane, bx, 0.0, None)
            }
        };
        let diameter = inits.iter().map(|g| g.diameter).collect();
        let mass = inits.iter().map(|g| g.mass).collect();
        let species = inits.iter().map(|g| g.species).collect();
        let groups = [
            ("jet", Kind::Jet),
            ("wall", Kind::Wall),
            ("fixed", Kind::Fixed),
        ]
        .into_iter()
        .filter_map(|(name, kind)| {
            let ids: Vec<u32> = (0..inits.len() as u32)
                .filter(|&k| inits[k as usize].kind == kind)
                .collect();
            (!ids.is_empty()).then_some(Group { name, kind, ids })
        })
        .collect();
        let grains = Grains::from_inits(&inits, plane.is_some());
        drop(inits);
        let mut system = System::new(SystemInit {
            grains,
            material,
            dt,
            t0,
            scheme: spec.integrator.scheme,
            skin: spec.integrator.skin,
            tethers,
            bonds,
            plane,
            exit_box: bx,
            rng,
        });
        // Grain lists are checked above, with their lines; the jet's lattice here.
        let worst = if jet.is_some() {
            system.worst_initial_overlaps(5)
        } else {
            Vec::new()
        };
        if let Some(w) = worst.first() {
            if w.0 > spec.health.max_overlap {
                let list: Vec<String> = worst
                    .iter()
                    .filter(|w| w.0 > spec.health.max_overlap)
                    .map(|(r, a, b)| {
                        let b = if *b == u32::MAX {
                            "the plane".to_string()
                        } else {
                            format!("grain {}", labels[*b as usize])
                        };
                        format!("grain {} with {b}: {:.1} %", labels[*a as usize], 100.0 * r)
                    })
                    .collect();
                return Err(Error::input(
                    job_path,
                    None,
                    format!(
                        "grains overlap at the start by more than health.max_overlap = {} of the smaller diameter: {}; separate them",
                        spec.health.max_overlap,
                        list.join("; ")
                    ),
                ));
            }
        }
        let steps = ((spec.run.t_end - t0) / dt).round().max(0.0) as u64;
        Ok(Scene {
            system,
            labels,
            groups,
            diameter,
            mass,
            species,
            jet,
            steps,
        })
    }
}

/// Refuse a grain list whose grains overlap at the start by more than
/// `bound`, naming the worst pairs with their ids and lines.
fn check_overlaps(list: &GrainList, file: &Path, bound: Real) -> Result<()> {
    let o = list.overlaps(bound, WORST_SHOWN);
    if o.over_bound == 0 && o.complete {
        return Ok(());
    }
    let g = &list.grains;
    let worst: Vec<String> = o
        .worst
        .iter()
        .filter(|w| w.fraction > bound)
        .map(|w| {
            let (la, a) = &g[w.a];
            let pct = 100.0 * w.fraction;
            match w.b {
                Some(b) => {
                    let (lb, b) = &g[b];
                    format!(
                        "grains {} (line {la}) and {} (line {lb}) by {pct:.1} %",
                        a.id, b.id
                    )
                }
                None => format!("grain {} (line {la}) and the plane by {pct:.1} %", a.id),
            }
        })
        .collect();
    let line = o.worst.first().map(|w| g[w.b.unwrap_or(w.a)].0);
    let pairs = if o.complete {
        format!("{} pairs", o.over_bound)
    } else {
        format!(
            "at least {} pairs (the grains are piled up so densely that the search stopped)",
            o.over_bound
        )
    };
    Err(Error::input(
        file,
        line.map(|l| l.to_string()),
        format!(
            "grains overlap at the start by more than health.max_overlap = {bound} of the smaller diameter: {pairs}; the worst: {}; separate them (or raise `health.max_overlap` in the job file)",
            if worst.is_empty() { "none above the bound found yet".to_string() } else { worst.join("; ") }
        ),
    ))
}

type ListParts = (
    Vec<GrainInit>,
    Vec<i64>,
    Vec<Tether>,
    Vec<Bond>,
    Option<Plane>,
);

fn from_list(list: &GrainList) -> ListParts {
    let mut index = std::collections::HashMap::new();
    let mut inits = Vec::with_capacity(list.grains.len());
    let mut labels = Vec::with_capacity(list.grains.len());
    for (k, (_, g)) in list.grains.iter().enumerate() {
        index.insert(g.id, k as u32);
        labels.push(g.id as i64);
        inits.push(GrainInit {
            kind: g.kind,
            species: g.species,
            pos: V2::new(g.x, g.y),
            vel: V2::new(g.vx, g.vy),
            omega: g.omega,
            diameter: g.diameter,
            mass: g.mass,
            body_force: g.body_force.map_or(V2::ZERO, |f| V2::new(f[0], f[1])),
        });
    }
    let tethers = if list.header.tethers {
        list.tethers
            .iter()
            .map(|(_, t)| {
                let k = index[&t.grain];
                Tether {
                    grain: k,
                    anchor: t
                        .anchor
                        .map_or(inits[k as usize].pos, |a| V2::new(a[0], a[1])),
                    k: t.k,
                    eta: t.eta,
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    let bonds = if list.header.bonds {
        list.bonds
            .iter()
            .map(|(_, b)| {
                let (ia, ib) = (index[&b.a], index[&b.b]);
                Bond {
                    a: ia,
                    b: ib,
                    rest: b.rest.unwrap_or_else(|| {
                        (inits[ia as usize].pos - inits[ib as usize].pos).norm()
                    }),
                    k: b.k,
                    eta: b.eta,
                }
            })
            .collect()
    } else {
        Vec::new()
    };
    let plane = list.header.plane.map(|p| {
        let n = V2::new(p.normal[0], p.normal[1]);
        Plane {
            point: V2::new(p.point[0], p.point[1]),
            normal: (1.0 / n.norm()) * n,
        }
    });
    (inits, labels, tethers, bonds, plane)
}
