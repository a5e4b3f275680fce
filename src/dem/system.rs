//! The simulated system and its time step.
//!
//! [`System`] is the whole dynamical state of a scene. [`System::run`]
//! advances it by a number of steps; it picks the monomorphised loop for the
//! scene's tangential law and integrator once, outside the loop, so a
//! frictionless scene compiles without any history, torque or rotation work.
//!
//! A step: rebuild the pair list when the grains may have moved half a skin
//! ([`crate::dem::neighbor`]), delete the grains that left since (closing up the
//! arrays in order, the pairs renumbered and kept), evaluate the forces (the
//! contact loop's passes in `system/sweep.rs`, then the plane, tethers, bonds and body
//! forces), and integrate (AB2 four grains at a time in `system/update.rs`, or velocity
//! Verlet, kick–drift–force–kick with the forces on the half-step velocity).
//!
//! The cruising block takes the one displacement the general update would
//! give each of its grains, owed and made later ([`crate::dem::lag`]). Its exit
//! check is its bounding box moved with it, which is exact since rounding is
//! monotonic (the smallest moved position is the moved smallest one); only a
//! box that is not inside the exit box sends the block through the per-grain
//! test. The displacement bound, exits and non-finite values are tracked
//! inside the integration loop as straight-line code over interleaved records
//! (`system/lane.rs`): floating point only, `x · 0` is NaN exactly when `x` is not
//! finite, and a running maximum through every grain would chain each
//! iteration to the last. With a thread pool the same arithmetic runs in
//! `system/par.rs`, in the serial order for every grain, so any thread count gives the
//! serial bits.

use crate::dem::bonds::{bond_energy, bond_force, tether_energy, tether_force, Bond, Tether};
use crate::dem::contact::{
    self, stored_energy, Coulomb, LawCoefficients, NoFriction, Plane, Side, Tangential,
};
use crate::dem::exits::{ExitBox, ExitRecord};
use crate::dem::grains::{Grains, Kind, PermuteScratch};
use crate::dem::lag::Lag;
use crate::dem::material::Material;
use crate::dem::neighbor::{self, NeighborList};
use crate::dem::rng::Rng;
use crate::math::{flat, flat_mut, Real, V2};
use serde::{Deserialize, Serialize};

mod lane;
mod par;
mod sweep;
mod update;

use lane::{Lane, Moved};
use sweep::Kinematics;

/// Time integration scheme.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Second-order Adams–Bashforth (the source's), forward Euler on a fresh first step.
    Ab2,
    /// Velocity Verlet (as LAMMPS); velocity-dependent forces see the half-step velocity.
    VelocityVerlet,
}

/// Largest overlap seen, as a fraction of the smaller diameter of the pair.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OverlapRecord {
    /// `δ / min(di, dj)`.
    pub ratio: Real,
    /// Stable ids of the pair (the second is `u32::MAX` for the test plane).
    pub ids: [u32; 2],
    /// Step at which it was seen.
    pub step: u64,
}

/// Running health indicators, updated inside the step loop at no extra pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Monitor {
    /// Largest overlap since the start.
    pub max_overlap: OverlapRecord,
    /// Largest overlap since the last [`Monitor::take_window`].
    pub window_overlap: OverlapRecord,
    /// First step at which a non-finite position or velocity appeared.
    pub non_finite_step: Option<u64>,
    /// Contacts (`δ > 0`) at the last force evaluation.
    pub contacts: u64,
}

impl Monitor {
    /// The window's largest overlap, and start a new window.
    pub fn take_window(&mut self) -> OverlapRecord {
        std::mem::take(&mut self.window_overlap)
    }
}

/// The parts of the mechanical energy.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Energy {
    /// `Σ ½ m v²`.
    pub kinetic: Real,
    /// `Σ ½ I ω²`.
    pub rotational: Real,
    /// `Σ ½ kn δ² + ½ kt ξ²` over contacts.
    pub contacts: Real,
    /// Tether springs.
    pub tethers: Real,
    /// Bond springs.
    pub bonds: Real,
    /// Potential of the constant body forces, `−Σ F·x`.
    pub body: Real,
}

impl Energy {
    /// The total mechanical energy.
    pub fn total(&self) -> Real {
        self.kinetic + self.rotational + self.contacts + self.tethers + self.bonds + self.body
    }
}

/// The whole state of a simulation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct System {
    /// The grains.
    pub grains: Grains,
    /// The contact material.
    pub material: Material,
    /// Time step.
    pub dt: Real,
    /// Simulated time at step 0.
    pub t0: Real,
    /// Steps taken.
    pub step: u64,
    /// Integrator.
    pub scheme: Scheme,
    /// True until the first step of a fresh start (AB2: Euler; Verlet: initial forces).
    pub fresh: bool,
    /// Pair list and contact histories.
    pub nlist: NeighborList,
    /// Tethers (by stable id).
    pub tethers: Vec<Tether>,
    /// Bonds (by stable id).
    pub bonds: Vec<Bond>,
    /// Test plane.
    pub plane: Option<Plane>,
    /// Exit box.
    pub exit_box: Option<ExitBox>,
    /// Record of every deleted grain, in order of deletion.
    pub exits: Vec<ExitRecord>,
    /// Kinetic plus rotational energy carried away by deleted grains.
    pub energy_exited: Real,
    /// Generator state (used only when building the scene so far).
    pub rng: Rng,
    /// Health indicators.
    pub monitor: Monitor,
    /// Indices of grains found outside the exit box, deleted at the next rebuild.
    pending_exit: Vec<u32>,
    #[serde(skip)]
    work: Work,
}

/// Derived lookups and scratch buffers, rebuilt from the state when needed.
#[derive(Clone, Debug, Default)]
struct Work {
    /// Array index of each stable id (`u32::MAX` once deleted).
    index_of: Vec<u32>,
    /// Tether and bond indices, resolved after every re-ordering.
    tether_idx: Vec<u32>,
    bond_idx: Vec<[u32; 2]>,
    permute: PermuteScratch,
    /// Valid for the current arrays.
    resolved: bool,
    /// Buffers of the multi-threaded step (unused by the serial one).
    par: par::Scratch,
    /// The per-pair numbers of the list, for the contact loop's sweeps.
    reach: sweep::Reach,
    /// The touching pairs of the serial step's contact loop.
    touching: sweep::Touching,
    /// Threads of the pool the steps are running on (0 or 1: serially).
    threads: usize,
    /// Do the work the cruising shortcut skips (tests of the shortcut).
    no_skip: bool,
    /// Bounding box `[lo, hi]` of the cruising block, moved with it; `None`
    /// after a re-ordering, until the next move measures it again.
    cruise_box: Option<[V2; 2]>,
    /// The block's moves not yet applied to its positions.
    lag: Lag,
}

/// Everything a scene gives to make a [`System`].
#[derive(Clone, Debug)]
pub struct SystemInit {
    /// Grains.
    pub grains: Grains,
    /// Material.
    pub material: Material,
    /// Time step.
    pub dt: Real,
    /// Simulated time at step 0.
    pub t0: Real,
    /// Integrator.
    pub scheme: Scheme,
    /// Neighbour skin.
    pub skin: Real,
    /// Tethers.
    pub tethers: Vec<Tether>,
    /// Bonds.
    pub bonds: Vec<Bond>,
    /// Test plane.
    pub plane: Option<Plane>,
    /// Exit box.
    pub exit_box: Option<ExitBox>,
    /// Generator after scene construction.
    pub rng: Rng,
}

/// Derived data is not state: two systems are equal whatever their scratch holds.
impl PartialEq for Work {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

/// What the contact loop reports besides the forces.
struct ContactSums {
    contacts: u64,
    worst_ratio: Real,
    worst_pair: Option<[u32; 2]>,
}

/// Add the contact forces of the listed pairs (list `edits`) into `acc`
/// (and the torques into `tq`), advance the histories, and track the
/// largest overlap ratio above `worst_ratio` ([`sweep`]).
#[inline(never)]
#[allow(clippy::too_many_arguments)]
fn contact_sums<T: Tangential>(
    law: &LawCoefficients,
    pairs: &[[u32; 2]],
    edits: u64,
    xi: &mut [Real],
    k: Kinematics<'_>,
    mut out: sweep::Totals<'_>,
    worst_ratio: Real,
    reach: &mut sweep::Reach,
    t: &mut sweep::Touching,
) -> ContactSums {
    reach.prepare(pairs, edits, k.rad, 1);
    let r = reach.span(0);
    sweep::find::<T>(pairs, r, &k, xi, t);
    let mut worst = sweep::Worst {
        ratio: worst_ratio,
        pair: None,
    };
    sweep::sums::<T, _>(law, pairs, r, &k, xi, t.entries(), &mut out, &mut worst);
    ContactSums {
        contacts: t.len as u64,
        worst_ratio: worst.ratio,
        worst_pair: worst.pair,
    }
}

/// `for k in 0..n { body }`, with `m` one of four interleaved [`Lane`]
/// records that are merged at the end, so that the running extrema are no
/// chain of dependent steps. The extremum of the same numbers in any order
/// is the same number, so the result does not depend on the interleaving.
/// A macro, not a function taking a closure, so that the body is always
/// inlined into the loop.
macro_rules! moved_over {
    ($n:expr, |$k:ident, $m:ident| $body:block) => {{
        let n: usize = $n;
        let mut lanes = [Lane::EMPTY; 4];
        let mut base = 0;
        while base + 4 <= n {
            for (l, $m) in lanes.iter_mut().enumerate() {
                let $k = base + l;
                $body
            }
            base += 4;
        }
        for $k in base..n {
            let $m = &mut lanes[0];
            $body
        }
        let [mut a, b, c, d] = lanes;
        a.merge(b);
        a.merge(c);
        a.merge(d);
        a
    }};
}

/// The arrays of a run of active grains that the AB2 update reads and
/// writes (the rotational ones may be empty without friction).
struct Ab2Run<'a> {
    pos: &'a mut [V2],
    vel: &'a mut [V2],
    acc: &'a [V2],
    pv: &'a mut [V2],
    pa: &'a mut [V2],
    angle: &'a mut [Real],
    omega: &'a mut [Real],
    alpha: &'a [Real],
    pw: &'a mut [Real],
    pal: &'a mut [Real],
}

impl Ab2Run<'_> {
    /// The AB2 step of these grains (translations four at a time, then the
    /// rest; rotations with friction): their running extrema.
    fn update<T: Tangential>(self, h: Real) -> Lane {
        let Ab2Run {
            pos,
            vel,
            acc,
            pv,
            pa,
            angle,
            omega,
            alpha,
            pw,
            pal,
        } = self;
        let len = pos.len();
        let (k, wide) = update::ab2_fours(
            h,
            flat_mut(pos),
            flat_mut(vel),
            flat(acc),
            flat_mut(pv),
            flat_mut(pa),
        );
        let mut lane = wide.fold();
        for k in k..len {
            let v0 = vel[k];
            let a = acc[k];
            let dx = h * (3.0 * v0 - pv[k]);
            let p = pos[k] + dx;
            let v = v0 + h * (3.0 * a - pa[k]);
            pos[k] = p;
            vel[k] = v;
            pv[k] = v0;
            pa[k] = a;
            lane.add(dx.norm2(), v.norm2());
            lane.place(p);
        }
        if T::ON {
            lane.check(update::ab2_spin(h, angle, omega, alpha, pw, pal));
        }
        lane
    }
}

impl System {
    /// A fresh system at step 0.
    pub fn new(init: SystemInit) -> Self {
        let mut grains = init.grains;
        if init.material.is_frictional() {
            grains.restore_rotation();
        } else {
            grains.drop_rotation();
        }
        System {
            grains,
            material: init.material,
            dt: init.dt,
            t0: init.t0,
            step: 0,
            scheme: init.scheme,
            fresh: true,
            nlist: NeighborList::new(init.skin),
            tethers: init.tethers,
            bonds: init.bonds,
            plane: init.plane,
            exit_box: init.exit_box,
            exits: Vec::new(),
            energy_exited: 0.0,
            rng: init.rng,
            monitor: Monitor::default(),
            pending_exit: Vec::new(),
            work: Work::default(),
        }
    }

    /// Simulated time now.
    pub fn time(&self) -> Real {
        self.t0 + self.step as Real * self.dt
    }

    /// True when the scene uses the frictional law.
    pub fn frictional(&self) -> bool {
        self.material.is_frictional()
    }

    /// Advance by `n` steps.
    pub fn run(&mut self, n: u64) {
        match (self.frictional(), self.scheme) {
            (false, Scheme::Ab2) => self.run_with::<NoFriction, false>(n),
            (true, Scheme::Ab2) => self.run_with::<Coulomb, false>(n),
            (false, Scheme::VelocityVerlet) => self.run_with::<NoFriction, true>(n),
            (true, Scheme::VelocityVerlet) => self.run_with::<Coulomb, true>(n),
        }
    }

    /// Advance by `n` steps on the threads of `pool` (serially without one,
    /// or when it has a single thread). The result is bit-identical to
    /// [`System::run`] whatever the number of threads: every grain sums its
    /// contact forces in pair order, exactly as the serial loop does
    /// (`system/par.rs`).
    pub fn run_on(&mut self, n: u64, pool: Option<&rayon::ThreadPool>) {
        match pool {
            Some(pool) if pool.current_num_threads() > 1 => {
                let threads = pool.current_num_threads();
                pool.install(|| match (self.frictional(), self.scheme) {
                    (false, Scheme::Ab2) => self.run_par::<NoFriction, false>(n, threads),
                    (true, Scheme::Ab2) => self.run_par::<Coulomb, false>(n, threads),
                    (false, Scheme::VelocityVerlet) => self.run_par::<NoFriction, true>(n, threads),
                    (true, Scheme::VelocityVerlet) => self.run_par::<Coulomb, true>(n, threads),
                })
            }
            _ => self.run(n),
        }
    }

    /// Advance by `n` steps through the frictional law whatever `μp` is: the
    /// full path that a frictionless scene's shortcut must reproduce bit for
    /// bit at `μp = 0` (for tests and benchmarks).
    pub fn run_full_path(&mut self, n: u64) {
        self.grains.restore_rotation();
        match self.scheme {
            Scheme::Ab2 => self.run_with::<Coulomb, false>(n),
            Scheme::VelocityVerlet => self.run_with::<Coulomb, true>(n),
        }
    }

    /// Advance by `n` steps doing the work the cruising shortcut skips: the
    /// cruising grains are searched for pairs (by brute force), take their
    /// force evaluation and the integrator's general update. It must give
    /// the same bits as [`System::run`] (for tests and benchmarks).
    pub fn run_without_cruise_shortcut(&mut self, n: u64) {
        self.work.no_skip = true;
        self.run(n);
        self.work.no_skip = false;
    }

    /// Grains that take part in the force evaluation and the general update
    /// (all but the cruising block).
    pub fn active_grains(&self) -> usize {
        self.grains.len() - self.first_active()
    }

    /// First grain of the active part: `0..k` cruise (none when the shortcut is off).
    fn first_active(&self) -> usize {
        if self.work.no_skip {
            0
        } else {
            self.nlist.cruising()
        }
    }

    fn run_with<T: Tangential, const VERLET: bool>(&mut self, n: u64) {
        self.run_steps::<T, VERLET>(n);
        self.catch_up();
    }

    fn run_steps<T: Tangential, const VERLET: bool>(&mut self, n: u64) {
        for _ in 0..n {
            if VERLET {
                if self.fresh {
                    self.refresh_list::<T>();
                    self.forces::<T>(false);
                    self.fresh = false;
                }
                self.verlet_kick_drift::<T>();
                self.step += 1;
                self.refresh_list::<T>();
                self.forces::<T>(true);
                self.verlet_kick::<T>();
            } else {
                self.refresh_list::<T>();
                self.forces::<T>(true);
                if self.fresh {
                    let g = &mut self.grains;
                    g.prev_vel.copy_from_slice(&g.vel);
                    g.prev_acc.copy_from_slice(&g.acc);
                    if T::ON {
                        g.prev_omega.copy_from_slice(&g.omega);
                        g.prev_alpha.copy_from_slice(&g.alpha);
                    }
                    self.fresh = false;
                }
                self.ab2_update::<T>();
                self.step += 1;
            }
        }
    }

    /// Rebuild the pair list if the grains moved too far; delete the grains
    /// that left; resolve indices.
    fn refresh_list<T: Tangential>(&mut self) {
        if let Some(&first) = self.pending_exit.iter().min() {
            // The exits' records read the leaving grains' positions, and taking
            // them out re-orders the arrays from the first: the block's entries
            // from there on must be current. A rebuild brings those it reads
            // up to date itself.
            let block = &mut self.grains.pos[..self.nlist.cruising()];
            let lag = &mut self.work.lag;
            lag.catch_up_from(block, first as usize, self.work.threads);
        }
        if self.nlist.stale() {
            self.rebuild::<T>();
        } else if !self.pending_exit.is_empty() {
            let exits = self.exits.len();
            let remove = self.record_exits();
            self.nlist
                .remove(&mut self.grains, &remove, &mut self.work.permute);
            let from = remove.first().map_or(self.grains.len(), |&k| k as usize);
            self.pending_exit = remove;
            self.pending_exit.clear();
            self.resolve_from(from, exits);
        } else if !self.work.resolved {
            self.resolve();
        }
    }

    /// Record the grains found outside the exit box (sorted, unique indices).
    fn record_exits(&mut self) -> Vec<u32> {
        let mut remove = std::mem::take(&mut self.pending_exit);
        remove.sort_unstable();
        remove.dedup();
        let time = self.time();
        for &k in &remove {
            let k = k as usize;
            let g = &self.grains;
            self.exits.push(ExitRecord {
                id: g.id[k],
                time,
                pos: g.pos[k],
                vel: g.vel[k],
            });
            self.energy_exited += 0.5 * g.mass[k] * g.vel[k].norm2();
            if g.inv_inertia[k] > 0.0 {
                self.energy_exited += 0.5 * g.omega[k] * g.omega[k] / g.inv_inertia[k];
            }
        }
        remove
    }

    fn rebuild<T: Tangential>(&mut self) {
        let exits = self.exits.len();
        let mut remove = self.record_exits();
        let check = self.work.no_skip;
        let threads = self.work.threads;
        let mut built = self.nlist.rebuild(
            &mut self.grains,
            &remove,
            T::ON,
            &mut self.work.permute,
            &mut self.work.lag,
            check,
            threads,
        );
        remove.clear();
        self.pending_exit = remove;
        if self.nlist.builds == 1 && self.form_cruise::<T>() {
            built = self.nlist.rebuild(
                &mut self.grains,
                &[],
                T::ON,
                &mut self.work.permute,
                &mut self.work.lag,
                check,
                threads,
            );
            // Forming the block re-ordered every grain.
            built.from = 0;
        }
        self.resolve_from(built.from, exits);
        // The box of the block before the hand-over holds the block after it.
        self.work.cruise_box = built.block_box;
    }

    /// Put the grains in rigid free flight into the cruising block (at the
    /// first build). A grain qualifies when nothing but contacts could act on
    /// it (no plane, no body force, no tether or bond), it is a jet grain, its
    /// current and previous derivatives are exactly zero, its velocity equals
    /// its previous one, and the integrator's update leaves its velocity (and
    /// rotation) bit for bit unchanged.
    fn form_cruise<T: Tangential>(&mut self) -> bool {
        if self.plane.is_some() || !self.grains.body_force.is_empty() {
            return false;
        }
        let mut pinned = vec![false; self.grains.len()];
        let ids = self.tethers.iter().map(|t| t.grain);
        for id in ids.chain(self.bonds.iter().flat_map(|b| [b.a, b.b])) {
            if let Some(p) = pinned.get_mut(id as usize) {
                *p = true;
            }
        }
        let g = &self.grains;
        let zero = |v: V2| v.x.to_bits() == 0 && v.y.to_bits() == 0;
        let same = |a: V2, b: V2| a.x.to_bits() == b.x.to_bits() && a.y.to_bits() == b.y.to_bits();
        let candidate = |k: usize| {
            g.kind[k] == Kind::Jet
                && g.inv_mass[k] > 0.0
                && !pinned.get(g.id[k] as usize).copied().unwrap_or(true)
                && same(g.vel[k], g.prev_vel[k])
                && same(g.vel[k] + V2::ZERO, g.vel[k])
                && g.vel[k].norm2().is_finite()
                && zero(g.acc[k])
                && zero(g.prev_acc[k])
                && (!T::ON
                    || ([g.omega[k], g.prev_omega[k], g.alpha[k], g.prev_alpha[k]]
                        .iter()
                        .all(|w| w.to_bits() == 0)
                        && (g.angle[k] + 0.0).to_bits() == g.angle[k].to_bits()))
        };
        let ok: Vec<bool> = (0..g.len()).map(candidate).collect();
        self.nlist
            .form_cruise(&mut self.grains, &mut self.work.permute, |k| ok[k])
    }

    /// Recompute the id → index map and the tether and bond indices.
    fn resolve(&mut self) {
        let w = &mut self.work;
        let g = &self.grains;
        let n_ids = g.id.iter().map(|&i| i as usize + 1).max().unwrap_or(0);
        let need = n_ids
            .max(
                self.tethers
                    .iter()
                    .map(|t| t.grain as usize + 1)
                    .max()
                    .unwrap_or(0),
            )
            .max(
                self.bonds
                    .iter()
                    .map(|b| b.a.max(b.b) as usize + 1)
                    .max()
                    .unwrap_or(0),
            );
        w.index_of.clear();
        w.index_of.resize(need, u32::MAX);
        for (k, &id) in g.id.iter().enumerate() {
            w.index_of[id as usize] = k as u32;
        }
        w.resolved = true;
        w.cruise_box = None;
        self.link_indices();
    }

    /// [`System::resolve`] after a re-ordering that kept the entries before
    /// `from` in place and deleted only the grains of `exits[exits_before..]`:
    /// only the map entries of those grains and of the entries from `from` on
    /// change. The block's box stays valid: the block lost grains at most.
    fn resolve_from(&mut self, from: usize, exits_before: usize) {
        if !self.work.resolved {
            self.resolve();
            return;
        }
        let w = &mut self.work;
        for e in &self.exits[exits_before..] {
            w.index_of[e.id as usize] = u32::MAX;
        }
        for (k, &id) in self.grains.id.iter().enumerate().skip(from) {
            w.index_of[id as usize] = k as u32;
        }
        self.link_indices();
    }

    /// The tether and bond indices from the id map.
    fn link_indices(&mut self) {
        let w = &mut self.work;
        w.tether_idx.clear();
        w.tether_idx
            .extend(self.tethers.iter().map(|t| w.index_of[t.grain as usize]));
        w.bond_idx.clear();
        w.bond_idx.extend(
            self.bonds
                .iter()
                .map(|b| [w.index_of[b.a as usize], w.index_of[b.b as usize]]),
        );
        w.par.springs_valid = false;
    }

    /// Array index of a stable id, if the grain is still present.
    pub fn index_of(&mut self, id: u32) -> Option<usize> {
        if !self.work.resolved {
            self.resolve();
        }
        match self.work.index_of.get(id as usize) {
            Some(&k) if k != u32::MAX => Some(k as usize),
            _ => None,
        }
    }

    /// Evaluate `a(n)` (and `α(n)`) from the current state. `advance` is false
    /// on the set-up evaluation of velocity Verlet, which must not move histories.
    fn forces<T: Tangential>(&mut self, advance: bool) {
        let mut law = LawCoefficients::new(&self.material, self.dt);
        if !advance {
            law.dt = 0.0;
        }
        // Cruising grains feel nothing: their `a` and `α` stay exactly zero.
        let k0 = self.first_active();
        let g = &mut self.grains;
        let n = g.len();
        // Forces accumulate in `acc` and torques in `alpha`, scaled at the end.
        g.start_forces(k0, T::ON);
        let mut worst_ratio = self.monitor.window_overlap.ratio;
        let sums = contact_sums::<T>(
            &law,
            &self.nlist.pairs,
            self.nlist.edits(),
            &mut self.nlist.xi,
            Kinematics {
                pos: &g.pos,
                vel: &g.vel,
                rad: &g.radius,
                omega: &g.omega,
            },
            sweep::Totals {
                acc: &mut g.acc,
                tq: &mut g.alpha,
            },
            worst_ratio,
            &mut self.work.reach,
            &mut self.work.touching,
        );
        let mut contacts = sums.contacts;
        worst_ratio = sums.worst_ratio;
        let mut worst_pair = sums.worst_pair;
        if let Some(plane) = self.plane {
            for k in 0..n {
                if g.inv_mass[k] == 0.0 {
                    continue;
                }
                let side = Side {
                    pos: g.pos[k],
                    vel: g.vel[k],
                    omega: g.omega[k],
                    radius: g.radius[k],
                };
                let xi = &mut g.plane_xi[k];
                match plane.contact::<T>(&law, &side, xi) {
                    Some(c) => {
                        g.acc[k] += c.force;
                        if T::ON {
                            g.alpha[k] -= g.radius[k] * c.ft;
                        }
                        contacts += 1;
                        let ratio = c.delta / (2.0 * g.radius[k]);
                        if ratio > worst_ratio {
                            worst_ratio = ratio;
                            worst_pair = Some([k as u32, u32::MAX]);
                        }
                    }
                    None => *xi = 0.0,
                }
            }
        }
        for (t, &k) in self.tethers.iter().zip(&self.work.tether_idx) {
            if k != u32::MAX {
                let k = k as usize;
                g.acc[k] += tether_force(t, g.pos[k], g.vel[k]);
            }
        }
        for (b, &[ka, kb]) in self.bonds.iter().zip(&self.work.bond_idx) {
            if ka != u32::MAX && kb != u32::MAX {
                let (ka, kb) = (ka as usize, kb as usize);
                let f = bond_force(b, g.pos[ka], g.pos[kb], g.vel[ka], g.vel[kb]);
                g.acc[ka] += f;
                g.acc[kb] -= f;
            }
        }
        for (a, &w) in g.acc[k0..].iter_mut().zip(&g.inv_mass[k0..]) {
            *a = w * *a;
        }
        if T::ON {
            for (a, &w) in g.alpha[k0..].iter_mut().zip(&g.inv_inertia[k0..]) {
                *a *= w;
            }
        }
        if let Some([a, b]) = worst_pair {
            let id = |k: u32| if k == u32::MAX { k } else { g.id[k as usize] };
            let rec = OverlapRecord {
                ratio: worst_ratio,
                ids: [id(a), id(b)],
                step: self.step,
            };
            self.monitor.window_overlap = rec;
            if rec.ratio > self.monitor.max_overlap.ratio {
                self.monitor.max_overlap = rec;
            }
        }
        self.monitor.contacts = contacts;
    }

    /// Track the displacement bound, exits and non-finite values after a
    /// position update (`m.outside`: some active grain may have left; the
    /// cruising ones were seen to by `cruise_move`).
    fn after_move(&mut self, m: Moved) {
        self.nlist.drift += m.max_dx2.sqrt();
        if m.bad && self.monitor.non_finite_step.is_none() {
            self.monitor.non_finite_step = Some(self.step);
        }
        if m.outside {
            self.find_exits(self.first_active()..self.grains.len());
        }
    }

    /// Record the grains of `range` outside the exit box as pending exits.
    fn find_exits(&mut self, range: std::ops::Range<usize>) {
        if let Some(b) = &self.exit_box {
            let pos = &self.grains.pos;
            self.pending_exit
                .extend(range.filter(|&k| !b.contains(pos[k])).map(|k| k as u32));
        }
    }

    /// Move the cruising grains `0..k0` by the one displacement `dx` they all
    /// take, and record those that left as pending exits.
    fn cruise_move(&mut self, k0: usize, dx: V2) -> Moved {
        if k0 == 0 {
            // No block, or one that moves with the active grains (tests).
            self.nlist.block_moved(None);
            return Moved::default();
        }
        self.nlist.block_moved(Some(dx));
        // The move is owed, not made: every position of the block takes the
        // same additions in the same order when it is made (`catch_up`), so
        // the bits are those of moving every step.
        debug_assert_eq!(k0, self.nlist.cruising());
        if !self.work.lag.takes(dx) {
            self.catch_up();
        }
        self.work.lag.push(dx);
        if let Some(keep) = self.exit_box {
            // Rounding is monotonic, so the smallest of the moved positions is
            // the moved smallest one: the box stays exact as it moves, and the
            // block is inside the exit box when both its corners are.
            let [lo, hi] = match self.work.cruise_box {
                Some([lo, hi]) => [lo + dx, hi + dx],
                None => {
                    self.catch_up();
                    neighbor::bounding_box(&self.grains.pos[..k0])
                }
            };
            self.work.cruise_box = Some([lo, hi]);
            if !(keep.contains(lo) && keep.contains(hi)) {
                self.catch_up();
                self.find_exits(0..k0);
            }
        }
        let mut lane = Lane::EMPTY;
        lane.add(dx.norm2(), self.nlist.cruise.vel.norm2());
        lane.moved(&ExitBox::EVERYWHERE)
    }

    /// Make the block's owed moves ([`Lag`]), on the pool's threads when the
    /// steps run on several.
    fn catch_up(&mut self) {
        let block = &mut self.grains.pos[..self.nlist.cruising()];
        self.work.lag.catch_up(block, self.work.threads);
    }

    fn ab2_update<T: Tangential>(&mut self) {
        let h = 0.5 * self.dt;
        let k0 = self.first_active();
        // Cruising grains: v = v(n−1) = V and a = a(n−1) = 0, so v stays V.
        let vc = self.nlist.cruise.vel;
        let mut m = self.cruise_move(k0, h * (3.0 * vc - vc));
        let g = &mut self.grains;
        let keep = self.exit_box.unwrap_or(ExitBox::EVERYWHERE);
        let n = g.len();
        // The rotational arrays cut to the same range (empty ones without
        // friction, where they are never read).
        let r = if T::ON { k0..n } else { 0..0 };
        let lane = Ab2Run {
            pos: &mut g.pos[k0..n],
            vel: &mut g.vel[k0..n],
            acc: &g.acc[k0..n],
            pv: &mut g.prev_vel[k0..n],
            pa: &mut g.prev_acc[k0..n],
            angle: &mut g.angle[r.clone()],
            omega: &mut g.omega[r.clone()],
            alpha: &g.alpha[r.clone()],
            pw: &mut g.prev_omega[r.clone()],
            pal: &mut g.prev_alpha[r],
        }
        .update::<T>(h);
        m.merge(lane.moved(&keep));
        self.after_move(m);
    }

    fn verlet_kick_drift<T: Tangential>(&mut self) {
        let h = 0.5 * self.dt;
        let dt = self.dt;
        let k0 = self.first_active();
        // Cruising grains: a = 0, so v stays V.
        let vc = self.nlist.cruise.vel;
        let mut m = self.cruise_move(k0, dt * (vc + h * V2::ZERO));
        let g = &mut self.grains;
        let keep = self.exit_box.unwrap_or(ExitBox::EVERYWHERE);
        let n = g.len();
        let (pos, vel, acc) = (&mut g.pos[k0..n], &mut g.vel[k0..n], &g.acc[k0..n]);
        let lane = moved_over!(pos.len(), |k, m| {
            let v = vel[k] + h * acc[k];
            let dx = dt * v;
            let p = pos[k] + dx;
            vel[k] = v;
            pos[k] = p;
            m.add(dx.norm2(), v.norm2());
            m.place(p);
        });
        m.merge(lane.moved(&keep));
        if T::ON {
            let (angle, omega, alpha) = (&mut g.angle[k0..n], &mut g.omega[k0..n], &g.alpha[k0..n]);
            for ((th, w), &al) in angle.iter_mut().zip(omega).zip(alpha) {
                *w += h * al;
                *th += dt * *w;
            }
        }
        self.after_move(m);
    }

    fn verlet_kick<T: Tangential>(&mut self) {
        let h = 0.5 * self.dt;
        let k0 = self.first_active();
        let g = &mut self.grains;
        for (v, &a) in g.vel[k0..].iter_mut().zip(&g.acc[k0..]) {
            *v += h * a;
        }
        if T::ON {
            for (w, &a) in g.omega[k0..].iter_mut().zip(&g.alpha[k0..]) {
                *w += h * a;
            }
        }
    }

    /// The mechanical energy now (a diagnostic pass, not part of the step).
    pub fn energy(&mut self) -> Energy {
        if !self.work.resolved {
            self.resolve();
        }
        let law = LawCoefficients::new(&self.material, self.dt);
        let g = &self.grains;
        let mut e = Energy::default();
        for k in 0..g.len() {
            if g.inv_mass[k] > 0.0 {
                e.kinetic += 0.5 * g.mass[k] * g.vel[k].norm2();
            }
            // A grain at rest adds +0.0 to a sum of terms >= 0: skipped, same bits.
            if g.inv_inertia[k] > 0.0 && g.omega[k] != 0.0 {
                e.rotational += 0.5 * g.omega[k] * g.omega[k] / g.inv_inertia[k];
            }
            if !g.body_force.is_empty() {
                e.body -= g.body_force[k].dot(g.pos[k]);
            }
        }
        let fric = self.frictional();
        let w = &mut self.work;
        w.reach
            .prepare(&self.nlist.pairs, self.nlist.edits(), &g.radius, 1);
        let k = Kinematics {
            pos: &g.pos,
            vel: &g.vel,
            rad: &g.radius,
            omega: &g.omega,
        };
        let xi = &self.nlist.xi;
        let span = w.reach.span(0);
        sweep::overlaps(&self.nlist.pairs, span, &k, &mut w.touching, |p, delta| {
            // `find`'s test passes a pair whose `sqrt` rounds up to the reach, and a NaN one.
            if delta > 0.0 {
                e.contacts += stored_energy(&law, delta, if fric { xi[p] } else { 0.0 });
            }
        });
        if let Some(plane) = self.plane {
            for k in 0..g.len() {
                let delta = g.radius[k] - (g.pos[k] - plane.point).dot(plane.normal);
                if delta > 0.0 {
                    let xi = if fric { g.plane_xi[k] } else { 0.0 };
                    e.contacts += stored_energy(&law, delta, xi);
                }
            }
        }
        for (t, &k) in self.tethers.iter().zip(&self.work.tether_idx) {
            if k != u32::MAX {
                e.tethers += tether_energy(t, g.pos[k as usize]);
            }
        }
        for (b, &[ka, kb]) in self.bonds.iter().zip(&self.work.bond_idx) {
            if ka != u32::MAX && kb != u32::MAX {
                e.bonds += bond_energy(b, g.pos[ka as usize], g.pos[kb as usize]);
            }
        }
        e
    }

    /// Total linear momentum of the movable grains.
    pub fn momentum(&self) -> V2 {
        let g = &self.grains;
        let mut p = V2::ZERO;
        for k in 0..g.len() {
            if g.inv_mass[k] > 0.0 {
                p += g.mass[k] * g.vel[k];
            }
        }
        p
    }

    /// Re-evaluate `a(n)` and `α(n)` at the current state without advancing
    /// any history (a diagnostic for tests; it overwrites `acc` and `alpha`).
    pub fn evaluate_forces(&mut self) {
        if !self.work.resolved {
            self.resolve();
        }
        if self.frictional() {
            self.forces::<Coulomb>(false)
        } else {
            self.forces::<NoFriction>(false)
        }
    }

    /// Total force `Σ m a` and torque about the origin `Σ (r × m a + I α)` of
    /// the movable grains, from the last force evaluation.
    pub fn force_and_torque_totals(&self) -> (V2, Real) {
        let g = &self.grains;
        let (mut f, mut tq) = (V2::ZERO, 0.0);
        for k in 0..g.len() {
            if g.inv_mass[k] > 0.0 {
                let fk = g.mass[k] * g.acc[k];
                f += fk;
                tq += g.pos[k].cross(fk);
            }
            // No `alpha` without friction: no torque either.
            if let (true, Some(&al)) = (g.inv_inertia[k] > 0.0, g.alpha.get(k)) {
                tq += al / g.inv_inertia[k];
            }
        }
        (f, tq)
    }

    /// `Σ −δ Ft` over touching pairs, computed contact by contact through
    /// [`contact::pair`] with the histories as they stand: the rate at which
    /// contacts change the total angular momentum.
    pub fn contact_lever_torque(&self) -> Real {
        let law = LawCoefficients::new(&self.material, 0.0);
        let g = &self.grains;
        let side = |k: usize| Side {
            pos: g.pos[k],
            vel: g.vel[k],
            omega: g.omega[k],
            radius: g.radius[k],
        };
        let mut lever = 0.0;
        if !self.frictional() {
            return 0.0;
        }
        for (p, pr) in self.nlist.pairs.iter().enumerate() {
            let mut xi = self.nlist.xi[p];
            if let Some(c) = contact::pair::<Coulomb>(
                &law,
                &side(pr[0] as usize),
                &side(pr[1] as usize),
                &mut xi,
            ) {
                lever -= c.delta * c.ft;
            }
        }
        lever
    }

    /// Total angular momentum about the origin, `Σ (m r × v + I ω)`.
    pub fn angular_momentum(&self) -> Real {
        let g = &self.grains;
        let mut l = 0.0;
        for k in 0..g.len() {
            if g.inv_mass[k] > 0.0 {
                l += g.mass[k] * g.pos[k].cross(g.vel[k]);
            }
            if g.inv_inertia[k] > 0.0 {
                l += g.omega[k] / g.inv_inertia[k];
            }
        }
        l
    }
}

impl System {
    /// The `k` largest overlaps now, as `(δ / smaller diameter, id, id)`,
    /// largest first (the second id is `u32::MAX` for the plane). Builds the
    /// pair list if it was never built, exactly as the first step would.
    pub fn worst_initial_overlaps(&mut self, k: usize) -> Vec<(Real, u32, u32)> {
        if self.nlist.builds == 0 {
            if self.frictional() {
                self.rebuild::<Coulomb>();
            } else {
                self.rebuild::<NoFriction>();
            }
        }
        let g = &self.grains;
        let mut all: Vec<(Real, u32, u32)> = Vec::new();
        for pr in &self.nlist.pairs {
            let (i, j) = (pr[0] as usize, pr[1] as usize);
            let delta = g.radius[i] + g.radius[j] - (g.pos[i] - g.pos[j]).norm();
            if delta > 0.0 {
                all.push((
                    delta / (2.0 * g.radius[i].min(g.radius[j])),
                    g.id[i],
                    g.id[j],
                ));
            }
        }
        if let Some(p) = self.plane {
            for i in 0..g.len() {
                let delta = g.radius[i] - (g.pos[i] - p.point).dot(p.normal);
                if delta > 0.0 {
                    all.push((delta / (2.0 * g.radius[i]), g.id[i], u32::MAX));
                }
            }
        }
        all.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        all.truncate(k);
        all
    }
}

/// One touching pair and the force of its contact on the first grain.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairForce {
    /// Array index of the first grain.
    pub i: u32,
    /// Array index of the second grain.
    pub j: u32,
    /// Force on `i` from `j` (on `j`: the opposite).
    pub force: V2,
}

impl System {
    /// The touching grain pairs now and their contact forces, from the
    /// current positions, velocities and stored tangential histories (the
    /// histories are read, not advanced). Plane contacts are not included.
    ///
    /// This is a measurement, and it leaves the trajectory untouched: if the
    /// pair list is stale it is rebuilt here, which is exactly what the next
    /// step would do first (for velocity Verlet the list is always current
    /// at a step boundary).
    pub fn contact_forces(&mut self) -> Vec<PairForce> {
        if self.frictional() {
            self.refresh_list::<Coulomb>();
            self.pair_forces::<Coulomb>()
        } else {
            self.refresh_list::<NoFriction>();
            self.pair_forces::<NoFriction>()
        }
    }

    fn pair_forces<T: Tangential>(&self) -> Vec<PairForce> {
        let law = LawCoefficients::new(&self.material, 0.0);
        let g = &self.grains;
        let side = |k: usize| Side {
            pos: g.pos[k],
            vel: g.vel[k],
            omega: if T::ON { g.omega[k] } else { 0.0 },
            radius: g.radius[k],
        };
        let mut out = Vec::new();
        for (p, pr) in self.nlist.pairs.iter().enumerate() {
            let mut xi = if T::ON { self.nlist.xi[p] } else { 0.0 };
            if let Some(c) =
                contact::pair::<T>(&law, &side(pr[0] as usize), &side(pr[1] as usize), &mut xi)
            {
                out.push(PairForce {
                    i: pr[0],
                    j: pr[1],
                    force: c.force,
                });
            }
        }
        out
    }
}

#[cfg(test)]
mod tests;
