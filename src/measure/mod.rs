//! In-job measurement on the meshes near the target (analysis.md).
//!
//! Grains are sampled at a fixed interval. Every sample adds to sums that
//! are additive over samples (counts, `Σ m`, `Σ m v`, per-sample `Σ m u⊗u`
//! about the sample's mesh mean, grain area, the contact virial split half to
//! each grain's mesh, contact ends), so the accumulators are small, exact to
//! checkpoint, and do not depend on the order of samples. The window is kept
//! as two halves, whose sum is the whole window and whose difference is the
//! steady-state check. Derived quantities ([`MeshValues`]) are computed from
//! the sums at the end.
//!
//! Meshes: layers `(0, Δx]`, `(Δx, 2Δx]`, `(2Δx, 3Δx]` with `Δx = 5 d`, bins
//! `kΔy < y ≤ (k+1)Δy` with `Δy = R_tar/5`, `k = −5 … 4`; for the strain rate,
//! half-layers of width `Δx/2` and bins shifted by `Δy/2`. A grain belongs
//! to the mesh holding its centre; wall (and fixed) grains belong to no mesh. Units: the
//! large diameter `d = 1`, the grain mass `m = 1`, `u0 = 1`.

mod tables;

use crate::dem::grains::{Grains, Kind};
use crate::dem::system::PairForce;
use crate::math::{Real, V2};
use serde::{Deserialize, Serialize};

/// Layers measured: (a), (b) and (c).
pub const LAYERS: usize = 3;
/// Bins across `y` per layer.
pub const BINS: usize = 10;
/// Half-layers (two per layer).
pub const HALF_LAYERS: usize = 2 * LAYERS;
/// Shifted bins per layer, centred on `kΔy`, `k = −5 … 5`.
pub const SHIFTED: usize = BINS + 1;
/// Layer width `Δx` (d).
pub const LAYER_WIDTH: Real = 5.0;
/// The (a)-layer bin `−Δy < y ≤ 0` whose `Tg(t)` is recorded: layer 0, bin index 4.
pub const CENTER_MESH: usize = BINS / 2 - 1;

/// Where the meshes are and when they are sampled.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MeshGeometry {
    /// `Δx` (d).
    pub dx: Real,
    /// `Δy = R_tar/5` (d).
    pub dy: Real,
}

impl MeshGeometry {
    /// The meshes of a target of half-width `r_tar`.
    pub fn new(r_tar: Real) -> Self {
        MeshGeometry {
            dx: LAYER_WIDTH,
            dy: r_tar / (BINS as Real / 2.0),
        }
    }

    /// Index of the interval `(k w, (k+1) w]` holding `v`, offset so that
    /// the first interval counted starts at `lo w`.
    fn interval(v: Real, w: Real, lo: i64, n: usize) -> Option<usize> {
        let k = (v / w).ceil() as i64 - 1 - lo;
        (0..n as i64).contains(&k).then_some(k as usize)
    }

    /// Layer of `x` (0 = (a)), if in `(0, 3Δx]`.
    pub fn layer(&self, x: Real) -> Option<usize> {
        Self::interval(x, self.dx, 0, LAYERS)
    }

    /// Half-layer of `x`, if in `(0, 3Δx]`.
    pub fn half_layer(&self, x: Real) -> Option<usize> {
        Self::interval(x, self.dx / 2.0, 0, HALF_LAYERS)
    }

    /// Bin of `y` (0 = `k = −5`), if in `(−5Δy, 5Δy]`.
    pub fn bin(&self, y: Real) -> Option<usize> {
        Self::interval(y, self.dy, -(BINS as i64) / 2, BINS)
    }

    /// Shifted bin of `y` (0 = centred on `−5Δy`), if in `(−11Δy/2, 11Δy/2]`.
    pub fn shifted_bin(&self, y: Real) -> Option<usize> {
        Self::interval(
            y - self.dy / 2.0,
            self.dy,
            -(SHIFTED as i64) / 2 - 1,
            SHIFTED,
        )
    }

    /// Centre `y` of bin `b`.
    pub fn bin_center(&self, b: usize) -> Real {
        (b as Real - (BINS / 2) as Real + 0.5) * self.dy
    }

    /// Centre `x` of layer `l`.
    pub fn layer_center(&self, l: usize) -> Real {
        (l as Real + 0.5) * self.dx
    }

    /// Area of one mesh.
    pub fn mesh_area(&self) -> Real {
        self.dx * self.dy
    }
}

/// Sums over the samples of one mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeshSums {
    /// Grain samples.
    pub n: u64,
    /// `Σ m`.
    pub mass: Real,
    /// `Σ m v`.
    pub mv: V2,
    /// `Σ m u⊗u` about each sample's mesh mean: xx, yy, xy.
    pub muu: [Real; 3],
    /// `Σ π R²`.
    pub area: Real,
    /// `Σ F_μ r_ν` over contact halves: xx, yy, xy, yx.
    pub virial: [Real; 4],
    /// Contact ends of the grains (each touching pair counts once per grain).
    pub contacts: u64,
    /// Grain samples with no contact.
    pub isolated: u64,
}

/// Sums of the velocity only (half-layers and shifted bins).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct VelSums {
    /// Grain samples.
    pub n: u64,
    /// `Σ m`.
    pub mass: Real,
    /// `Σ m v`.
    pub mv: V2,
}

impl VelSums {
    fn add(&mut self, o: &VelSums) {
        self.n += o.n;
        self.mass += o.mass;
        self.mv += o.mv;
    }

    /// Mean velocity `Σ m v / Σ m` (NaN when empty).
    pub fn mean(&self) -> V2 {
        if self.mass > 0.0 {
            (1.0 / self.mass) * self.mv
        } else {
            V2::new(Real::NAN, Real::NAN)
        }
    }
}

/// All sums of a stretch of samples.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Accumulators {
    /// Samples taken.
    pub samples: u64,
    /// Main meshes, layer-major: `LAYERS × BINS`.
    pub main: Vec<MeshSums>,
    /// Half-layers × bins: `HALF_LAYERS × BINS`.
    pub half: Vec<VelSums>,
    /// Layers × shifted bins: `LAYERS × SHIFTED`.
    pub shifted: Vec<VelSums>,
}

impl Default for Accumulators {
    fn default() -> Self {
        Accumulators {
            samples: 0,
            main: vec![MeshSums::default(); LAYERS * BINS],
            half: vec![VelSums::default(); HALF_LAYERS * BINS],
            shifted: vec![VelSums::default(); LAYERS * SHIFTED],
        }
    }
}

impl Accumulators {
    /// The sums of `self` and `o` together.
    pub fn merged(&self, o: &Accumulators) -> Accumulators {
        let mut a = self.clone();
        a.samples += o.samples;
        for (x, y) in a.main.iter_mut().zip(&o.main) {
            x.n += y.n;
            x.mass += y.mass;
            x.mv += y.mv;
            for k in 0..3 {
                x.muu[k] += y.muu[k];
            }
            x.area += y.area;
            for k in 0..4 {
                x.virial[k] += y.virial[k];
            }
            x.contacts += y.contacts;
            x.isolated += y.isolated;
        }
        for (x, y) in a.half.iter_mut().zip(&o.half) {
            x.add(y);
        }
        for (x, y) in a.shifted.iter_mut().zip(&o.shifted) {
            x.add(y);
        }
        a
    }
}

/// One point of the `Tg(t)` series of the centre mesh.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TgPoint {
    /// Time (d/u0).
    pub t: Real,
    /// Instantaneous granular temperature (u0²; NaN when the mesh is empty).
    pub tg: Real,
    /// Grains in the mesh.
    pub n: u64,
}

/// Derived quantities of one mesh.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshValues {
    /// Layer (0 = (a)).
    pub layer: usize,
    /// Bin (0 = `k = −5`).
    pub bin: usize,
    /// Centre `x` (d).
    pub x: Real,
    /// Centre `y` (d).
    pub y: Real,
    /// Samples.
    pub samples: u64,
    /// Grain samples.
    pub n: u64,
    /// `v̄x` (u0).
    pub vx: Real,
    /// `v̄y` (u0).
    pub vy: Real,
    /// `Tg` (u0²).
    pub tg: Real,
    /// Area fraction.
    pub phi: Real,
    /// `σxx` (m u0²/d²).
    pub sxx: Real,
    /// `σyy`.
    pub syy: Real,
    /// `σxy` (kinetic part plus `⟨F_x r_y⟩`).
    pub sxy: Real,
    /// `σyx`.
    pub syx: Real,
    /// `P = (σxx + σyy)/2`.
    pub p: Real,
    /// `∂v̄y/∂x` (u0/d).
    pub dvy_dx: Real,
    /// `∂v̄x/∂y` (u0/d).
    pub dvx_dy: Real,
    /// `Dxy = (∂v̄y/∂x + ∂v̄x/∂y)/2`.
    pub dxy: Real,
    /// `I_T = √(Tg/(P d²))`.
    pub i_t: Real,
    /// `I_s = |Dxy| √(m/P)`.
    pub i_s: Real,
    /// `μ* = −σxy sgn(Dxy)/P`.
    pub mu_star: Real,
    /// Coordination number `Z`.
    pub z: Real,
    /// Fraction of grain samples with no contact.
    pub no_contact: Real,
}

/// Names of the [`MeshValues`] columns, in table order.
pub const VALUE_COLUMNS: [&str; 23] = [
    "layer",
    "bin",
    "x",
    "y",
    "samples",
    "grain_samples",
    "vx",
    "vy",
    "tg",
    "phi",
    "sxx",
    "syy",
    "sxy",
    "syx",
    "p",
    "dvy_dx",
    "dvx_dy",
    "dxy",
    "i_t",
    "i_s",
    "mu_star",
    "z",
    "no_contact",
];

impl MeshValues {
    /// The values in [`VALUE_COLUMNS`] order.
    pub fn row(&self) -> Vec<Real> {
        vec![
            self.layer as Real,
            self.bin as Real,
            self.x,
            self.y,
            self.samples as Real,
            self.n as Real,
            self.vx,
            self.vy,
            self.tg,
            self.phi,
            self.sxx,
            self.syy,
            self.sxy,
            self.syx,
            self.p,
            self.dvy_dx,
            self.dvx_dy,
            self.dxy,
            self.i_t,
            self.i_s,
            self.mu_star,
            self.z,
            self.no_contact,
        ]
    }
}

/// `sgn(Dxy)`, NaN where `Dxy` is 0 or missing (no shear sense, so no `μ*`).
pub fn shear_sign(dxy: Real) -> Real {
    if dxy > 0.0 {
        1.0
    } else if dxy < 0.0 {
        -1.0
    } else {
        Real::NAN
    }
}

/// The per-mesh quantities of `acc`: everything derived from the sums.
pub fn derive(geo: &MeshGeometry, acc: &Accumulators) -> Vec<MeshValues> {
    let area = geo.mesh_area();
    let s = acc.samples as Real;
    let mut out = Vec::with_capacity(LAYERS * BINS);
    for l in 0..LAYERS {
        for b in 0..BINS {
            let m = &acc.main[l * BINS + b];
            let n = m.n as Real;
            let (vx, vy) = if m.mass > 0.0 {
                (m.mv.x / m.mass, m.mv.y / m.mass)
            } else {
                (Real::NAN, Real::NAN)
            };
            let tg = if m.n > 0 {
                (m.muu[0] + m.muu[1]) / (2.0 * n)
            } else {
                Real::NAN
            };
            let per = |v: Real| if s > 0.0 { v / (s * area) } else { Real::NAN };
            let phi = per(m.area);
            let sxx = per(m.muu[0] + m.virial[0]);
            let syy = per(m.muu[1] + m.virial[1]);
            let sxy = per(m.muu[2] + m.virial[2]);
            let syx = per(m.muu[2] + m.virial[3]);
            let p = 0.5 * (sxx + syy);
            let lo = acc.half[2 * l * BINS + b].mean().y;
            let hi = acc.half[(2 * l + 1) * BINS + b].mean().y;
            let dvy_dx = (hi - lo) / (geo.dx / 2.0);
            let below = acc.shifted[l * SHIFTED + b].mean().x;
            let above = acc.shifted[l * SHIFTED + b + 1].mean().x;
            let dvx_dy = (above - below) / geo.dy;
            let dxy = 0.5 * (dvy_dx + dvx_dy);
            let mass = if m.n > 0 { m.mass / n } else { Real::NAN };
            let positive = |v: Real| if p > 0.0 { v } else { Real::NAN };
            let sgn = shear_sign(dxy);
            out.push(MeshValues {
                layer: l,
                bin: b,
                x: geo.layer_center(l),
                y: geo.bin_center(b),
                samples: acc.samples,
                n: m.n,
                vx,
                vy,
                tg,
                phi,
                sxx,
                syy,
                sxy,
                syx,
                p,
                dvy_dx,
                dvx_dy,
                dxy,
                i_t: positive((tg / p).sqrt()),
                i_s: positive(dxy.abs() * (mass / p).sqrt()),
                mu_star: positive(-sxy * sgn / p),
                z: if m.n > 0 {
                    m.contacts as Real / n
                } else {
                    Real::NAN
                },
                no_contact: if m.n > 0 {
                    m.isolated as Real / n
                } else {
                    Real::NAN
                },
            });
        }
    }
    out
}

/// What a job measures: the schedule, the sums of both window halves and
/// the `Tg(t)` series. Part of the checkpointed state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Measurement {
    /// The meshes.
    pub geometry: MeshGeometry,
    /// Window start (d/u0): samples at `start ≤ t < end` enter the sums.
    pub start: Real,
    /// Window end (d/u0).
    pub end: Real,
    /// Sampling interval (d/u0); samples are at `t = k · interval`, `k ≥ 0`.
    pub interval: Real,
    /// Index `k` of the next sample.
    pub next: u64,
    /// Sums of the first and the second half of the window.
    pub halves: [Accumulators; 2],
    /// `Tg(t)` of the centre mesh at every sample from the impact on.
    pub tg_series: Vec<TgPoint>,
}

impl Measurement {
    /// A measurement over `start ≤ t < end`, sampled every `interval`.
    pub fn new(geometry: MeshGeometry, start: Real, end: Real, interval: Real) -> Self {
        Measurement {
            geometry,
            start,
            end,
            interval,
            next: 0,
            halves: [Accumulators::default(), Accumulators::default()],
            tg_series: Vec::new(),
        }
    }

    /// Time of the next sample.
    pub fn next_time(&self) -> Real {
        self.next as Real * self.interval
    }

    /// The step of the next sample for a run that starts at `t0` with step `dt`.
    pub fn next_step(&self, t0: Real, dt: Real) -> u64 {
        ((self.next_time() - t0) / dt).round().max(0.0) as u64
    }

    /// The sums of the whole window.
    pub fn whole(&self) -> Accumulators {
        self.halves[0].merged(&self.halves[1])
    }

    /// Take the sample due now (at [`Self::next_time`]): the centre mesh's `Tg` always,
    /// the sums inside the window. Returns the `Tg` point recorded.
    ///
    /// The grains `0..contactless` are in no pair of `contacts` (the
    /// cruising block, [`crate::dem::neighbor::NeighborList::cruising`]),
    /// which lets the sample pass over them quickly ([`sample_sums_from`]).
    pub fn sample(
        &mut self,
        grains: &Grains,
        contacts: &[PairForce],
        contactless: usize,
    ) -> TgPoint {
        let t = self.next_time();
        self.next += 1;
        let s = sample_sums_from(&self.geometry, grains, contacts, contactless);
        let c = &s.main[CENTER_MESH];
        let point = TgPoint {
            t,
            tg: if c.n > 0 {
                (c.muu[0] + c.muu[1]) / (2.0 * c.n as Real)
            } else {
                Real::NAN
            },
            n: c.n,
        };
        self.tg_series.push(point);
        if t >= self.start && t < self.end {
            let half = usize::from(t >= 0.5 * (self.start + self.end));
            self.halves[half] = self.halves[half].merged(&s);
        }
        point
    }
}

/// The sums of one sample of `grains` with the touching pairs `contacts`.
pub fn sample_sums(geo: &MeshGeometry, grains: &Grains, contacts: &[PairForce]) -> Accumulators {
    sample_sums_from(geo, grains, contacts, 0)
}

/// [`sample_sums`] when the grains `0..contactless` are in no pair of
/// `contacts`: of those, only the ones whose `x` may put them in a mesh
/// are visited, and the per-grain tables cover just them and the grains
/// after. The sums are the same bits: a grain outside `(0, 4Δx]` adds to
/// no sum, and the grains visited are summed in the same order.
pub fn sample_sums_from(
    geo: &MeshGeometry,
    grains: &Grains,
    contacts: &[PairForce],
    contactless: usize,
) -> Accumulators {
    let g = grains;
    let mut acc = Accumulators {
        samples: 1,
        ..Accumulators::default()
    };
    let reach = (LAYERS + 1) as Real * geo.dx;
    let front: Vec<usize> = (0..contactless)
        .filter(|&k| g.pos[k].x > 0.0 && g.pos[k].x <= reach)
        .collect();
    // Each grain visited and its mesh: `front`, then `contactless..`, whose
    // grain `k` is the entry `entry(k)`.
    let mesh: Vec<(usize, Option<usize>)> = front
        .iter()
        .copied()
        .chain(contactless..g.len())
        .map(|k| {
            if g.kind[k] != Kind::Jet {
                return (k, None);
            }
            let p = g.pos[k];
            (
                k,
                geo.layer(p.x).zip(geo.bin(p.y)).map(|(l, b)| l * BINS + b),
            )
        })
        .collect();
    let entry = |k: usize| {
        assert!(k >= contactless, "a contact of a grain said to have none");
        front.len() + k - contactless
    };
    // First pass: counts, mass, momentum, area.
    for &(k, mk) in &mesh {
        if g.kind[k] != Kind::Jet {
            continue;
        }
        let (p, m, v) = (g.pos[k], g.mass[k], g.vel[k]);
        let vs = VelSums {
            n: 1,
            mass: m,
            mv: m * v,
        };
        if let Some(i) = mk {
            let s = &mut acc.main[i];
            s.n += 1;
            s.mass += m;
            s.mv += m * v;
            s.area += std::f64::consts::PI * g.radius[k] * g.radius[k];
        }
        if let (Some(h), Some(b)) = (geo.half_layer(p.x), geo.bin(p.y)) {
            acc.half[h * BINS + b].add(&vs);
        }
        if let (Some(l), Some(b)) = (geo.layer(p.x), geo.shifted_bin(p.y)) {
            acc.shifted[l * SHIFTED + b].add(&vs);
        }
    }
    // Second pass: fluctuations about this sample's mesh means.
    let means: Vec<V2> = acc
        .main
        .iter()
        .map(|s| {
            if s.mass > 0.0 {
                (1.0 / s.mass) * s.mv
            } else {
                V2::ZERO
            }
        })
        .collect();
    for &(k, m) in &mesh {
        if let Some(i) = m {
            let u = g.vel[k] - means[i];
            let m = g.mass[k];
            let s = &mut acc.main[i].muu;
            s[0] += m * u.x * u.x;
            s[1] += m * u.y * u.y;
            s[2] += m * u.x * u.y;
        }
    }
    // Contacts: half of each virial and one contact end to each grain's mesh.
    let mut touching = vec![0u32; mesh.len()];
    for c in contacts {
        let (i, j) = (c.i as usize, c.j as usize);
        let r = g.pos[i] - g.pos[j];
        let f = c.force;
        // F^{ij} ⊗ r^{ij} = F^{ji} ⊗ r^{ji}: the same tensor for both grains.
        let w = [f.x * r.x, f.y * r.y, f.x * r.y, f.y * r.x];
        for e in [entry(i), entry(j)] {
            touching[e] += 1;
            if let Some(m) = mesh[e].1 {
                let s = &mut acc.main[m];
                for (a, b) in s.virial.iter_mut().zip(w) {
                    *a += 0.5 * b;
                }
                s.contacts += 1;
            }
        }
    }
    for (&(_, m), &t) in mesh.iter().zip(&touching) {
        if let (Some(m), 0) = (m, t) {
            acc.main[m].isolated += 1;
        }
    }
    acc
}
