//! The multi-threaded step: the arithmetic of the serial loops of
//! `system.rs`, in the same order for every grain, so that the state after
//! any number of steps is bit-identical whatever the number of threads.
//!
//! A force evaluation is two parallel passes over fixed chunks:
//!
//! - pass A goes over the listed pairs, chunk by chunk, with the serial
//!   loop's sweep (`system/sweep.rs`: the touch test, the law four pairs
//!   at a time), and adds each touching pair's force and torque into its
//!   two grains, in pair order (each pair owns its tangential history `ξ`,
//!   so advancing it in parallel is race-free). A chunk adds directly
//!   into the grains above every grain that an earlier chunk names (a
//!   bound per chunk, found with the pair list): no earlier pair names
//!   them, and no later chunk adds into them directly. Its terms for the
//!   other grains, few because the pairs are ordered by cell, are kept in
//!   a list that is added in chunk order after the pass;
//! - pass B goes over the grains, chunk by chunk: each grain adds, in the
//!   serial order, its plane contact, its tether and bond forces (evaluated
//!   into a small buffer beside pass A) and scales by `1/m` and `1/I`;
//!   then the chunk takes the integrator update that follows the
//!   evaluation (the serial step's AB2 update, `Ab2Run`, on the chunk's
//!   grains, or the closing kick of velocity Verlet).
//!
//! A grain's sums are thus formed term by term in exactly the serial order;
//! no floating-point reduction depends on how the work is split. Monitor
//! quantities are reduced chunk by chunk in a fixed order: contact counts are
//! integers, the largest overlap keeps the first pair (in pair order, then
//! plane contacts in grain order) that reaches it, as the serial loop does,
//! and the largest displacement is a `max`, which is exact.

use super::sweep;
use super::System;
use crate::dem::bonds::{bond_force, tether_force};
use crate::dem::contact::{LawCoefficients, Side, Tangential};
use crate::dem::exits::ExitBox;
use crate::dem::grains::Grains;
use crate::math::{Real, V2};
use rayon::prelude::*;

/// A deferred term of pass A (for a grain below the chunk's `own_from`):
/// `k << 1 | (k is the pair's second grain)`, the pair's force on its first
/// grain, and the term `R_k Ft` taken from the grain's torque.
#[derive(Clone, Copy, Debug)]
struct Deferred {
    ent: u32,
    force: V2,
    tq: Real,
}

/// The sink of one pair chunk's sweep: a grain from `own_from` on takes
/// its terms directly, any other grain's terms wait in `deferred`. With
/// `ALL`, every grain is known to be from `own_from` on (the pairs after
/// the chunk's last one that names a lower grain), and nothing is tested.
/// The deferred terms are written into reserved room by a pointer, so that
/// the sweep's loop makes no call (a call would spill its vector registers
/// at every pair).
struct Owned<const ALL: bool> {
    acc: Shared<V2>,
    alpha: Shared<Real>,
    /// Lengths of `acc` and `alpha`.
    lens: (usize, usize),
    /// The least grain that no earlier chunk names.
    own_from: usize,
    /// Room for two terms per touching pair of the chunk (at least as many
    /// as it can defer), and how many are written.
    deferred: *mut Deferred,
    deferred_len: usize,
}

impl<const ALL: bool> Owned<ALL> {
    /// The sink of a chunk whose deferred terms go into `deferred` (empty,
    /// with the room reserved).
    fn new(
        acc: Shared<V2>,
        alpha: Shared<Real>,
        lens: (usize, usize),
        own_from: usize,
        deferred: &mut Vec<Deferred>,
    ) -> Self {
        Owned {
            acc,
            alpha,
            lens,
            own_from,
            deferred: deferred.as_mut_ptr(),
            deferred_len: 0,
        }
    }

    /// Add `f` (negated for a pair's second grain, `side` 1) and take `t`
    /// from the torque of grain `k`, or defer both when `k` is below `own_from`.
    ///
    /// # Safety
    /// `k` is below the held lengths, and this is one of the two calls for
    /// a touching pair of the chunk (so the reserved room holds the term).
    #[inline(always)]
    unsafe fn one(&mut self, k: usize, side: u32, f: V2, t: Option<Real>) {
        // SAFETY: as the caller promises; a grain from `own_from` on is
        // written by this chunk alone (`Scratch::own_from`).
        unsafe {
            if ALL || k >= self.own_from {
                let a = self.acc.at(k);
                if side == 0 {
                    *a += f;
                } else {
                    *a -= f;
                }
                if let Some(t) = t {
                    *self.alpha.at(k) -= t;
                }
            } else {
                self.deferred.add(self.deferred_len).write(Deferred {
                    ent: (k as u32) << 1 | side,
                    force: f,
                    tq: t.unwrap_or_default(),
                });
                self.deferred_len += 1;
            }
        }
    }
}

impl<const ALL: bool> sweep::Sink for Owned<ALL> {
    fn holds(&self, n: usize, spin: bool) -> bool {
        self.lens.0 >= n && (!spin || self.lens.1 >= n)
    }

    #[inline(always)]
    unsafe fn add(&mut self, i: usize, j: usize, f: V2, tq: Option<(Real, Real)>) {
        // SAFETY: `i` and `j` are below the held lengths (the caller) and
        // are a listed pair's grains.
        unsafe {
            self.one(i, 0, f, tq.map(|t| t.0));
            self.one(j, 1, f, tq.map(|t| t.1));
        }
    }
}

/// Buffers and indices of the multi-threaded step (derived, never state).
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch {
    /// Per pair chunk, the least grain that no earlier chunk names (one
    /// above the largest they name), and one past the chunk's last pair
    /// (counted in the chunk) that names a grain below that.
    own_from: Vec<(usize, usize)>,
    /// `nlist.builds`, chunk length and grain count `own_from` was found for.
    own_for: Option<(u64, usize, usize)>,
    /// Per pair chunk, its terms for grains below its `own_from`.
    deferred: Vec<Vec<Deferred>>,
    /// Per pair chunk, its touching pairs.
    touching: Vec<sweep::Touching>,
    /// Per active grain (from `spring_base` on), where its entries start in
    /// `spring_ent`: its tethers then its bonds in order, each as the grain
    /// and `s << 1 | sign` with `s` an index into `spring_f` (tethers
    /// first, then bonds).
    spring_start: Vec<u32>,
    spring_base: usize,
    spring_ent: Vec<(u32, u32)>,
    spring_f: Vec<V2>,
    cursor: Vec<u32>,
    /// The spring index is valid for the current resolved indices.
    pub(super) springs_valid: bool,
}

/// A pointer to the start of a per-grain array that the chunks of pass A
/// write through, each to the grains from its `own_from` on that it names.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);
// SAFETY: used only in pass A, where every element is written by the one
// chunk that adds into it directly (`Scratch::own_from`) and read by no other.
unsafe impl<T: Send> Send for Shared<T> {}
unsafe impl<T: Send> Sync for Shared<T> {}

impl<T> Shared<T> {
    /// Element `k` (a method, so that closures capture the whole wrapper).
    ///
    /// # Safety
    /// `k` is within the array, and no one else accesses element `k` meanwhile.
    #[allow(clippy::mut_from_ref)]
    unsafe fn at(&self, k: usize) -> &mut T {
        // SAFETY: as the caller promises.
        unsafe { &mut *self.0.add(k) }
    }
}

/// What pass B does after a grain's force evaluation.
#[derive(Clone, Copy, PartialEq)]
enum After {
    /// Nothing (the set-up evaluation of velocity Verlet).
    Nothing,
    /// The AB2 update; `fresh` first copies the current derivatives into the
    /// previous ones (forward Euler).
    Ab2 { fresh: bool },
    /// The closing half kick of velocity Verlet.
    Kick,
}

/// Largest overlap of a chunk strictly above the window's: ratio and array
/// indices of the pair (the second is `u32::MAX` for the plane).
type Worst = Option<(Real, [u32; 2])>;

/// What a chunk reports, merged in chunk order.
#[derive(Default)]
struct Partial {
    contacts: u64,
    worst: Worst,
    max_dx2: Real,
    bad: bool,
    exits: Vec<u32>,
}

/// The mutable per-grain arrays of one chunk of grains, from index `k0`.
struct GrainChunk<'a> {
    k0: usize,
    pos: &'a mut [V2],
    vel: &'a mut [V2],
    acc: &'a mut [V2],
    prev_vel: &'a mut [V2],
    prev_acc: &'a mut [V2],
    angle: &'a mut [Real],
    omega: &'a mut [Real],
    alpha: &'a mut [Real],
    prev_omega: &'a mut [Real],
    prev_alpha: &'a mut [Real],
    plane_xi: &'a mut [Real],
}

/// Items per chunk: some eight chunks per thread for balance on a busy machine.
fn chunk_len(len: usize, threads: usize) -> usize {
    len.div_ceil(8 * threads).max(64)
}

/// Fold `next` into `cur` as the serial loop would have met it after `cur`:
/// a later candidate wins only when strictly larger.
fn merge_worst(cur: &mut Worst, next: Worst) {
    if let Some((r, pr)) = next {
        match cur {
            Some((c, _)) if r <= *c => {}
            _ => *cur = Some((r, pr)),
        }
    }
}

/// Split the per-grain arrays from grain `from` on into chunks of `len`
/// grains (the optional arrays, when empty, give empty slices).
fn grain_chunks(g: &mut Grains, from: usize, len: usize) -> Vec<GrainChunk<'_>> {
    let n = g.len() - from;
    let count = n.div_ceil(len);
    fn tail<T>(v: &mut [T], from: usize) -> &mut [T] {
        if v.is_empty() {
            v
        } else {
            &mut v[from..]
        }
    }
    let mut pos = tail(&mut g.pos, from).chunks_mut(len);
    let mut vel = tail(&mut g.vel, from).chunks_mut(len);
    let mut acc = tail(&mut g.acc, from).chunks_mut(len);
    let mut prev_vel = tail(&mut g.prev_vel, from).chunks_mut(len);
    let mut prev_acc = tail(&mut g.prev_acc, from).chunks_mut(len);
    let mut angle = tail(&mut g.angle, from).chunks_mut(len);
    let mut omega = tail(&mut g.omega, from).chunks_mut(len);
    let mut alpha = tail(&mut g.alpha, from).chunks_mut(len);
    let mut prev_omega = tail(&mut g.prev_omega, from).chunks_mut(len);
    let mut prev_alpha = tail(&mut g.prev_alpha, from).chunks_mut(len);
    let mut plane_xi = tail(&mut g.plane_xi, from).chunks_mut(len);
    (0..count)
        .map(|c| GrainChunk {
            k0: from + c * len,
            pos: pos.next().unwrap_or_default(),
            vel: vel.next().unwrap_or_default(),
            acc: acc.next().unwrap_or_default(),
            prev_vel: prev_vel.next().unwrap_or_default(),
            prev_acc: prev_acc.next().unwrap_or_default(),
            angle: angle.next().unwrap_or_default(),
            omega: omega.next().unwrap_or_default(),
            alpha: alpha.next().unwrap_or_default(),
            prev_omega: prev_omega.next().unwrap_or_default(),
            prev_alpha: prev_alpha.next().unwrap_or_default(),
            plane_xi: plane_xi.next().unwrap_or_default(),
        })
        .collect()
}

/// What pass B reads besides a chunk's own grains.
struct PassB<'a> {
    law: &'a LawCoefficients,
    plane: Option<crate::dem::contact::Plane>,
    radius: &'a [Real],
    inv_mass: &'a [Real],
    inv_inertia: &'a [Real],
    spring_start: &'a [u32],
    spring_base: usize,
    spring_ent: &'a [(u32, u32)],
    spring_f: &'a [V2],
    after: After,
    h: Real,
    exit_box: Option<ExitBox>,
    initial: Real,
}

impl PassB<'_> {
    /// Pass B on one chunk of grains: each grain's remaining terms in the
    /// serial order (plane, then tethers and bonds), `1/m` and `1/I`, and
    /// what follows the evaluation. Every stage is a loop of its own over
    /// the chunk; a grain's arithmetic is the same as one loop's.
    #[inline(never)]
    fn chunk<T: Tangential>(&self, c: GrainChunk<'_>) -> Partial {
        let mut part = Partial::default();
        let (k0, n) = (c.k0, c.acc.len());
        let radius = &self.radius[k0..k0 + n];
        let inv_mass = &self.inv_mass[k0..k0 + n];
        if let Some(plane) = self.plane {
            let mut worst_ratio = self.initial;
            for q in 0..n {
                if inv_mass[q] == 0.0 {
                    continue;
                }
                let side = Side {
                    pos: c.pos[q],
                    vel: c.vel[q],
                    omega: c.omega[q],
                    radius: radius[q],
                };
                let xi = &mut c.plane_xi[q];
                match plane.contact::<T>(self.law, &side, xi) {
                    Some(f) => {
                        c.acc[q] += f.force;
                        if T::ON {
                            c.alpha[q] -= radius[q] * f.ft;
                        }
                        part.contacts += 1;
                        let ratio = f.delta / (2.0 * radius[q]);
                        if ratio > worst_ratio {
                            worst_ratio = ratio;
                            part.worst = Some((ratio, [(k0 + q) as u32, u32::MAX]));
                        }
                    }
                    None => *xi = 0.0,
                }
            }
        }
        // The springs of this chunk's grains, grain by grain in order.
        let ks = k0 - self.spring_base;
        let e = self.spring_start[ks] as usize..self.spring_start[ks + n] as usize;
        for &(k, e) in &self.spring_ent[e] {
            let f = self.spring_f[(e >> 1) as usize];
            let a = &mut c.acc[k as usize - k0];
            if e & 1 == 0 {
                *a += f;
            } else {
                *a -= f;
            }
        }
        for (a, &w) in c.acc.iter_mut().zip(inv_mass) {
            *a = w * *a;
        }
        if T::ON {
            for (t, &w) in c.alpha.iter_mut().zip(&self.inv_inertia[k0..k0 + n]) {
                *t *= w;
            }
        }
        let h = self.h;
        match self.after {
            After::Nothing => {}
            After::Kick => {
                for (v, &a) in c.vel.iter_mut().zip(&*c.acc) {
                    *v += h * a;
                }
                if T::ON {
                    for (w, &t) in c.omega.iter_mut().zip(&*c.alpha) {
                        *w += h * t;
                    }
                }
            }
            After::Ab2 { fresh } => {
                if fresh {
                    c.prev_vel.copy_from_slice(c.vel);
                    c.prev_acc.copy_from_slice(c.acc);
                    if T::ON {
                        c.prev_omega.copy_from_slice(c.omega);
                        c.prev_alpha.copy_from_slice(c.alpha);
                    }
                }
                // The serial step's update, on this chunk's grains.
                let r = if T::ON { 0..n } else { 0..0 };
                let lane = super::Ab2Run {
                    pos: c.pos,
                    vel: c.vel,
                    acc: c.acc,
                    pv: c.prev_vel,
                    pa: c.prev_acc,
                    angle: &mut c.angle[r.clone()],
                    omega: &mut c.omega[r.clone()],
                    alpha: &c.alpha[r.clone()],
                    pw: &mut c.prev_omega[r.clone()],
                    pal: &mut c.prev_alpha[r],
                }
                .update::<T>(h);
                let bx = self.exit_box;
                let m = lane.moved(&bx.unwrap_or(ExitBox::EVERYWHERE));
                part.max_dx2 = m.max_dx2;
                part.bad = m.bad;
                if let (true, Some(b)) = (m.outside, &bx) {
                    let out = c.pos.iter().enumerate().filter(|(_, p)| !b.contains(**p));
                    part.exits.extend(out.map(|(q, _)| (k0 + q) as u32));
                }
            }
        }
        part
    }
}

/// The force of every tether on its grain, then of every bond on its first
/// grain, into `out` (zero for one whose grain has left).
fn spring_forces(
    out: &mut Vec<V2>,
    tethers: &[crate::dem::bonds::Tether],
    tether_idx: &[u32],
    bonds: &[crate::dem::bonds::Bond],
    bond_idx: &[[u32; 2]],
    pos: &[V2],
    vel: &[V2],
) {
    out.clear();
    for (t, &k) in tethers.iter().zip(tether_idx) {
        out.push(if k != u32::MAX {
            let k = k as usize;
            tether_force(t, pos[k], vel[k])
        } else {
            V2::ZERO
        });
    }
    for (b, &[ka, kb]) in bonds.iter().zip(bond_idx) {
        out.push(if ka != u32::MAX && kb != u32::MAX {
            let (ka, kb) = (ka as usize, kb as usize);
            bond_force(b, pos[ka], pos[kb], vel[ka], vel[kb])
        } else {
            V2::ZERO
        });
    }
}

impl System {
    /// The steps of [`System::run_with`] on the current rayon pool.
    pub(super) fn run_par<T: Tangential, const VERLET: bool>(&mut self, n: u64, threads: usize) {
        self.work.threads = threads;
        for _ in 0..n {
            if VERLET {
                if self.fresh {
                    self.refresh_list::<T>();
                    self.step_par::<T>(false, After::Nothing, threads);
                    self.fresh = false;
                }
                self.kick_drift_par::<T>(threads);
                self.step += 1;
                self.refresh_list::<T>();
                self.step_par::<T>(true, After::Kick, threads);
            } else {
                self.refresh_list::<T>();
                let fresh = self.fresh;
                self.step_par::<T>(true, After::Ab2 { fresh }, threads);
                self.fresh = false;
                self.step += 1;
            }
        }
        self.catch_up();
        self.work.threads = 0;
    }

    /// Make the chunks' `own_from` (for pair chunks of `pair_len`) and the
    /// spring index current.
    fn index_par(&mut self, pair_len: usize) {
        let k0 = self.first_active();
        let s = &mut self.work.par;
        let n = self.grains.len();
        let key = (self.nlist.builds, pair_len, n);
        if s.own_for != Some(key) {
            s.own_from.clear();
            let mut from = 0;
            for chunk in self.nlist.pairs.chunks(pair_len) {
                let low = |p: &[u32; 2]| (p[0].min(p[1]) as usize) < from;
                let split = chunk.iter().rposition(low).map_or(0, |q| q + 1);
                s.own_from.push((from, split));
                let top = chunk.iter().map(|p| p[0].max(p[1]) as usize + 1).max();
                from = from.max(top.unwrap_or(0));
            }
            s.own_for = Some(key);
        }
        if !s.springs_valid || s.spring_base != k0 || s.spring_start.len() != n - k0 + 1 {
            // Only the active grains `k0..n` read the index.
            s.spring_base = k0;
            // (spring index, grain, sign) in the serial order: tethers, then bonds.
            let nt = self.tethers.len();
            let ent = self
                .work
                .tether_idx
                .iter()
                .enumerate()
                .map(|(t, &k)| (t, k, 0u32))
                .chain(
                    self.work
                        .bond_idx
                        .iter()
                        .enumerate()
                        .filter(|(_, &[a, b])| a != u32::MAX && b != u32::MAX)
                        .flat_map(|(b, &[ka, kb])| [(nt + b, ka, 0), (nt + b, kb, 1)]),
                )
                .filter(|&(_, k, _)| k != u32::MAX && k as usize >= k0);
            let len = n - k0;
            s.spring_start.clear();
            s.spring_start.resize(len + 1, 0);
            for (_, k, _) in ent.clone() {
                s.spring_start[k as usize - k0 + 1] += 1;
            }
            for k in 0..len {
                s.spring_start[k + 1] += s.spring_start[k];
            }
            s.cursor.clear();
            s.cursor.extend_from_slice(&s.spring_start[..len]);
            s.spring_ent.clear();
            s.spring_ent.resize(s.spring_start[len] as usize, (0, 0));
            for (i, k, sign) in ent {
                let c = &mut s.cursor[k as usize - k0];
                s.spring_ent[*c as usize] = (k, (i as u32) << 1 | sign);
                *c += 1;
            }
            s.springs_valid = true;
        }
    }

    /// One force evaluation (as `forces`) followed by `after`, on the pool.
    fn step_par<T: Tangential>(&mut self, advance: bool, after: After, threads: usize) {
        let mut law = LawCoefficients::new(&self.material, self.dt);
        if !advance {
            law.dt = 0.0;
        }
        let np = self.nlist.pairs.len();
        let pair_len = chunk_len(np, threads);
        self.index_par(pair_len);
        let initial = self.monitor.window_overlap.ratio;

        // Pass A: the pairs, into `acc` and `alpha` from the body forces.
        let k0 = self.first_active();
        let g = &mut self.grains;
        g.start_forces(k0, T::ON);
        self.work
            .reach
            .prepare(&self.nlist.pairs, self.nlist.edits(), &g.radius, threads);
        let reach = &self.work.reach;
        let s = &mut self.work.par;
        let chunks = np.div_ceil(pair_len);
        s.deferred.resize_with(chunks, Vec::new);
        s.touching.resize_with(chunks, Default::default);
        let part_a: Vec<Partial> = {
            let lens = (g.acc.len(), g.alpha.len());
            let (acc, alpha) = (Shared(g.acc.as_mut_ptr()), Shared(g.alpha.as_mut_ptr()));
            let k = sweep::Kinematics {
                pos: &g.pos,
                vel: &g.vel,
                rad: &g.radius,
                omega: &g.omega,
            };
            let own_from = &s.own_from;
            let pairs = &self.nlist.pairs;
            let mut xis = self.nlist.xi.chunks_mut(pair_len);
            let jobs: Vec<_> = pairs
                .chunks(pair_len)
                .zip(s.deferred.iter_mut().zip(s.touching.iter_mut()))
                .enumerate()
                .map(|(c, (prs, d))| (c, prs, xis.next().unwrap_or_default(), d))
                .collect();
            // Tether and bond forces, from the state before any update,
            // beside the pass (they read positions and velocities only).
            let spring_f = &mut s.spring_f;
            let (tethers, bonds) = (&self.tethers, &self.bonds);
            let (tether_idx, bond_idx) = (&self.work.tether_idx, &self.work.bond_idx);
            let springs = || {
                spring_forces(spring_f, tethers, tether_idx, bonds, bond_idx, k.pos, k.vel);
            };
            let pass = || {
                jobs.into_par_iter()
                    .map(|(c, prs, xis, (deferred, touching))| {
                        deferred.clear();
                        let r = reach.span(c * pair_len);
                        sweep::find::<T>(prs, r, &k, xis, touching);
                        // The touching pairs up to the chunk's last that names a
                        // grain below `own_from` may defer terms (two at most
                        // each); those after it add every term directly.
                        let (own_from, split) = own_from[c];
                        let t = touching.entries();
                        let (low, high) = t.split_at(t.partition_point(|&p| (p as usize) < split));
                        deferred.reserve(2 * low.len());
                        let mut out = Owned::<false>::new(acc, alpha, lens, own_from, deferred);
                        let mut worst = sweep::Worst {
                            ratio: initial,
                            pair: None,
                        };
                        sweep::sums::<T, _>(&law, prs, r, &k, xis, low, &mut out, &mut worst);
                        // SAFETY: the sink wrote this many terms into the room
                        // reserved (empty before), one per pair side at most.
                        unsafe { deferred.set_len(out.deferred_len) };
                        let mut out = Owned::<true>::new(acc, alpha, lens, own_from, deferred);
                        sweep::sums::<T, _>(&law, prs, r, &k, xis, high, &mut out, &mut worst);
                        Partial {
                            contacts: touching.len as u64,
                            worst: worst.pair.map(|p| (worst.ratio, p)),
                            ..Partial::default()
                        }
                    })
                    .collect()
            };
            rayon::join(pass, springs).0
        };
        // The later chunks' terms, in chunk and pair order.
        for d in &s.deferred[..chunks] {
            for e in d {
                let kk = (e.ent >> 1) as usize;
                if e.ent & 1 == 0 {
                    g.acc[kk] += e.force;
                } else {
                    g.acc[kk] -= e.force;
                }
                if T::ON {
                    g.alpha[kk] -= e.tq;
                }
            }
        }

        // Pass B: the grains.
        let h = 0.5 * self.dt;
        let plane = self.plane;
        let bx = self.exit_box;
        // The cruising grains `0..k0` feel nothing (their `a` stays zero)
        // and take the one displacement of the block, below.
        let s = &self.work.par;
        let len = chunk_len(g.len() - k0, threads);
        let radius = std::mem::take(&mut g.radius);
        let inv_mass = std::mem::take(&mut g.inv_mass);
        let inv_inertia = std::mem::take(&mut g.inv_inertia);
        let ctx = PassB {
            law: &law,
            plane,
            radius: &radius,
            inv_mass: &inv_mass,
            inv_inertia: &inv_inertia,
            spring_start: &s.spring_start,
            spring_base: s.spring_base,
            spring_ent: &s.spring_ent,
            spring_f: &s.spring_f,
            after,
            h,
            exit_box: bx,
            initial,
        };
        let part_b: Vec<Partial> = grain_chunks(g, k0, len)
            .into_par_iter()
            .map(|c| ctx.chunk::<T>(c))
            .collect();
        g.radius = radius;
        g.inv_mass = inv_mass;
        g.inv_inertia = inv_inertia;

        // The monitor, merged in the serial order.
        let mut contacts = 0u64;
        let mut worst: Worst = None;
        let mut max_dx2: Real = 0.0;
        let mut bad = false;
        for p in part_a.into_iter().chain(part_b) {
            contacts += p.contacts;
            merge_worst(&mut worst, p.worst);
            max_dx2 = max_dx2.max(p.max_dx2);
            bad |= p.bad;
            self.pending_exit.extend_from_slice(&p.exits);
        }
        if let Some((ratio, [a, b])) = worst {
            let g = &self.grains;
            let id = |k: u32| if k == u32::MAX { k } else { g.id[k as usize] };
            let rec = super::OverlapRecord {
                ratio,
                ids: [id(a), id(b)],
                step: self.step,
            };
            self.monitor.window_overlap = rec;
            if rec.ratio > self.monitor.max_overlap.ratio {
                self.monitor.max_overlap = rec;
            }
        }
        self.monitor.contacts = contacts;
        if let After::Ab2 { .. } = after {
            // As in `ab2_update`: v = v(n−1) = V and a = a(n−1) = 0.
            let vc = self.nlist.cruise.vel;
            let mut m = self.cruise_move(k0, h * (3.0 * vc - vc));
            m.merge(super::lane::Moved {
                max_dx2,
                bad,
                outside: false,
            });
            self.after_move(m);
        }
    }

    /// The first half kick and the drift of velocity Verlet, on the pool.
    fn kick_drift_par<T: Tangential>(&mut self, threads: usize) {
        let h = 0.5 * self.dt;
        let dt = self.dt;
        let bx = self.exit_box;
        let k0 = self.first_active();
        let len = chunk_len(self.grains.len() - k0, threads);
        let parts: Vec<Partial> = grain_chunks(&mut self.grains, k0, len)
            .into_par_iter()
            .map(|c| {
                let mut part = Partial::default();
                for q in 0..c.acc.len() {
                    let v = c.vel[q] + h * c.acc[q];
                    let dx = dt * v;
                    let p = c.pos[q] + dx;
                    c.vel[q] = v;
                    c.pos[q] = p;
                    let dx2 = dx.norm2();
                    part.bad |= !(dx2 + v.norm2()).is_finite();
                    part.max_dx2 = part.max_dx2.max(dx2);
                    if let Some(b) = &bx {
                        if !b.contains(p) {
                            part.exits.push((c.k0 + q) as u32);
                        }
                    }
                    if T::ON {
                        let w = c.omega[q] + h * c.alpha[q];
                        c.omega[q] = w;
                        c.angle[q] += dt * w;
                    }
                }
                part
            })
            .collect();
        let mut max_dx2: Real = 0.0;
        let mut bad = false;
        for p in parts {
            max_dx2 = max_dx2.max(p.max_dx2);
            bad |= p.bad;
            self.pending_exit.extend_from_slice(&p.exits);
        }
        // As in `verlet_kick_drift`: a = 0, so v stays V.
        let vc = self.nlist.cruise.vel;
        let mut m = self.cruise_move(k0, dt * (vc + h * V2::ZERO));
        m.merge(super::lane::Moved {
            max_dx2,
            bad,
            outside: false,
        });
        self.after_move(m);
    }
}
