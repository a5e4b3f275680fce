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
//!   so advancing it in parallel is race-free). A grain belongs to the
//!   chunk of its first pair (an index rebuilt with the pair list); only
//!   that chunk adds into it directly. A later chunk's terms for the
//!   grain, few because the pairs are ordered by cell, are kept in a list
//!   that is added in chunk order after the pass;
//! - pass B goes over the grains, chunk by chunk: each grain adds, in the
//!   serial order, its plane contact, its tether and bond forces (evaluated
//!   serially beforehand into a small buffer) and scales by `1/m` and
//!   `1/I`; then the chunk takes the integrator update that follows the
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

/// A term of pass A for a grain of an earlier chunk: `k << 1 | (k is the
/// pair's second grain)`, the pair's force on its first grain, and the
/// term `R_k Ft` taken from the grain's torque.
#[derive(Clone, Copy, Debug)]
struct Deferred {
    ent: u32,
    force: V2,
    tq: Real,
}

/// The sink of one pair chunk's sweep: a grain it owns takes its terms
/// directly, any other grain's terms wait in `deferred`.
struct Owned<'a> {
    acc: Shared<V2>,
    alpha: Shared<Real>,
    /// Lengths of `acc` and `alpha`.
    lens: (usize, usize),
    owner: &'a [u32],
    owner_base: usize,
    chunk: u32,
    deferred: &'a mut Vec<Deferred>,
}

impl Owned<'_> {
    /// Whether this chunk owns grain `k` (named by a pair, so at least
    /// `owner_base` and below `n`).
    #[inline(always)]
    fn owns(&self, k: usize) -> bool {
        self.owner[k - self.owner_base] == self.chunk
    }
}

impl sweep::Sink for Owned<'_> {
    fn holds(&self, n: usize, spin: bool) -> bool {
        self.lens.0 >= n && (!spin || self.lens.1 >= n)
    }

    #[inline(always)]
    unsafe fn add(&mut self, i: usize, j: usize, f: V2, tq: Option<(Real, Real)>) {
        let (ti, tj) = tq.unwrap_or_default();
        for (side, k, t) in [(0, i, ti), (1, j, tj)] {
            if self.owns(k) {
                // SAFETY: `k` is below the held lengths (the caller), and
                // this chunk owns grain `k`.
                unsafe {
                    let a = self.acc.at(k);
                    if side == 0 {
                        *a += f;
                    } else {
                        *a -= f;
                    }
                    if tq.is_some() {
                        *self.alpha.at(k) -= t;
                    }
                }
            } else {
                self.deferred.push(Deferred {
                    ent: (k as u32) << 1 | side,
                    force: f,
                    tq: t,
                });
            }
        }
    }
}

/// Buffers and indices of the multi-threaded step (derived, never state).
#[derive(Clone, Debug, Default)]
pub(super) struct Scratch {
    /// Per grain from `owner_base` on, the pair chunk of its first pair
    /// (`u32::MAX`: none).
    owner: Vec<u32>,
    /// The least grain index a pair names.
    owner_base: usize,
    /// `nlist.builds`, chunk length and grain count the owners were found for.
    owner_for: Option<(u64, usize, usize)>,
    /// Per pair chunk, its terms for grains of earlier chunks.
    deferred: Vec<Vec<Deferred>>,
    /// Per pair chunk, its touching pairs.
    touching: Vec<sweep::Touching>,
    /// Per active grain (from `spring_base` on), its tethers then its bonds
    /// in order, as `s << 1 | sign` with `s` an index into `spring_f`
    /// (tethers first, then bonds).
    spring_start: Vec<u32>,
    spring_base: usize,
    spring_ent: Vec<u32>,
    spring_f: Vec<V2>,
    cursor: Vec<u32>,
    /// The spring index is valid for the current resolved indices.
    pub(super) springs_valid: bool,
}

/// A pointer to the start of a per-grain array that the chunks of pass A
/// write through, each to the grains it owns.
#[derive(Clone, Copy)]
struct Shared<T>(*mut T);
// SAFETY: used only in pass A, where every element is written by the one
// chunk that owns it (`Scratch::owner`) and read by no other.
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

    /// Make the grains' owners (for pair chunks of `pair_len`) and the
    /// spring index current.
    fn index_par(&mut self, pair_len: usize) {
        let k0 = self.first_active();
        let s = &mut self.work.par;
        let n = self.grains.len();
        let key = (self.nlist.builds, pair_len, n);
        if s.owner_for != Some(key) {
            // Pairs name active grains (and, in tests of the cruising
            // shortcut, cruising ones): the index starts at the least named.
            let pairs = &self.nlist.pairs;
            s.owner_base = pairs
                .iter()
                .map(|p| p[0].min(p[1]) as usize)
                .min()
                .unwrap_or(n);
            s.owner.clear();
            s.owner.resize(n - s.owner_base, u32::MAX);
            for (c, chunk) in pairs.chunks(pair_len).enumerate() {
                for pr in chunk {
                    for &k in pr {
                        let o = &mut s.owner[k as usize - s.owner_base];
                        if *o == u32::MAX {
                            *o = c as u32;
                        }
                    }
                }
            }
            s.owner_for = Some(key);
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
            s.spring_ent.resize(s.spring_start[len] as usize, 0);
            for (i, k, sign) in ent {
                let c = &mut s.cursor[k as usize - k0];
                s.spring_ent[*c as usize] = (i as u32) << 1 | sign;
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

        // Tether and bond forces from the state before any update (few: serial).
        {
            let s = &mut self.work.par;
            let g = &self.grains;
            s.spring_f.clear();
            for (t, &k) in self.tethers.iter().zip(&self.work.tether_idx) {
                s.spring_f.push(if k != u32::MAX {
                    let k = k as usize;
                    tether_force(t, g.pos[k], g.vel[k])
                } else {
                    V2::ZERO
                });
            }
            for (b, &[ka, kb]) in self.bonds.iter().zip(&self.work.bond_idx) {
                s.spring_f.push(if ka != u32::MAX && kb != u32::MAX {
                    let (ka, kb) = (ka as usize, kb as usize);
                    bond_force(b, g.pos[ka], g.pos[kb], g.vel[ka], g.vel[kb])
                } else {
                    V2::ZERO
                });
            }
        }

        // Pass A: the pairs, into `acc` and `alpha` from the body forces.
        let k0 = self.first_active();
        let g = &mut self.grains;
        g.start_forces(k0, T::ON);
        self.work
            .reach
            .prepare(&self.nlist.pairs, self.nlist.edits(), &g.radius);
        let reach = &self.work.reach;
        let s = &mut self.work.par;
        let chunks = np.div_ceil(pair_len);
        s.deferred.resize_with(chunks, Vec::new);
        s.touching.resize_with(chunks, Default::default);
        let part_a: Vec<Partial> = {
            let lens = (g.acc.len(), g.alpha.len());
            let (acc, alpha) = (Shared(g.acc.as_mut_ptr()), Shared(g.alpha.as_mut_ptr()));
            let k = super::Kinematics {
                pos: &g.pos,
                vel: &g.vel,
                rad: &g.radius,
                omega: &g.omega,
            };
            let (owner, owner_base) = (&s.owner, s.owner_base);
            let pairs = &self.nlist.pairs;
            let mut xis = self.nlist.xi.chunks_mut(pair_len);
            let jobs: Vec<_> = pairs
                .chunks(pair_len)
                .zip(s.deferred.iter_mut().zip(s.touching.iter_mut()))
                .enumerate()
                .map(|(c, (prs, d))| (c, prs, xis.next().unwrap_or_default(), d))
                .collect();
            jobs.into_par_iter()
                .map(|(c, prs, xis, (deferred, touching))| {
                    deferred.clear();
                    let r = reach.span(c * pair_len);
                    sweep::find::<T>(prs, r, &k, xis, touching);
                    let mut out = Owned {
                        acc,
                        alpha,
                        lens,
                        owner,
                        owner_base,
                        chunk: c as u32,
                        deferred,
                    };
                    let mut worst = sweep::Worst {
                        ratio: initial,
                        pair: None,
                    };
                    sweep::sums::<T, _>(&law, prs, r, &k, xis, touching, &mut out, &mut worst);
                    Partial {
                        contacts: touching.len as u64,
                        worst: worst.pair.map(|p| (worst.ratio, p)),
                        ..Partial::default()
                    }
                })
                .collect()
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
        let part_b: Vec<Partial> = grain_chunks(g, k0, len)
            .into_par_iter()
            .map(|c| {
                let mut part = Partial::default();
                let mut worst_ratio = initial;
                for q in 0..c.acc.len() {
                    let k = c.k0 + q;
                    let mut a = c.acc[q];
                    let mut tq: Real = if T::ON { c.alpha[q] } else { 0.0 };
                    if let Some(plane) = plane {
                        if inv_mass[k] != 0.0 {
                            let side = Side {
                                pos: c.pos[q],
                                vel: c.vel[q],
                                omega: c.omega[q],
                                radius: radius[k],
                            };
                            let xi = &mut c.plane_xi[q];
                            match plane.contact::<T>(&law, &side, xi) {
                                Some(f) => {
                                    a += f.force;
                                    if T::ON {
                                        tq -= radius[k] * f.ft;
                                    }
                                    part.contacts += 1;
                                    let ratio = f.delta / (2.0 * radius[k]);
                                    if ratio > worst_ratio {
                                        worst_ratio = ratio;
                                        part.worst = Some((ratio, [k as u32, u32::MAX]));
                                    }
                                }
                                None => *xi = 0.0,
                            }
                        }
                    }
                    let ks = k - s.spring_base;
                    let (e0, e1) = (s.spring_start[ks] as usize, s.spring_start[ks + 1] as usize);
                    for &e in &s.spring_ent[e0..e1] {
                        let f = s.spring_f[(e >> 1) as usize];
                        if e & 1 == 0 {
                            a += f;
                        } else {
                            a -= f;
                        }
                    }
                    let a = inv_mass[k] * a;
                    c.acc[q] = a;
                    if T::ON {
                        tq *= inv_inertia[k];
                        c.alpha[q] = tq;
                    }
                    match after {
                        After::Nothing => {}
                        After::Kick => {
                            c.vel[q] += h * a;
                            if T::ON {
                                c.omega[q] += h * tq;
                            }
                        }
                        After::Ab2 { fresh } => {
                            if fresh {
                                c.prev_vel[q] = c.vel[q];
                                c.prev_acc[q] = a;
                                if T::ON {
                                    c.prev_omega[q] = c.omega[q];
                                    c.prev_alpha[q] = tq;
                                }
                            }
                        }
                    }
                }
                if let After::Ab2 { .. } = after {
                    // The serial step's update, on this chunk's grains.
                    let r = if T::ON { 0..c.acc.len() } else { 0..0 };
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
                    let m = lane.moved(&bx.unwrap_or(ExitBox::EVERYWHERE));
                    part.max_dx2 = m.max_dx2;
                    part.bad = m.bad;
                    if let (true, Some(b)) = (m.outside, &bx) {
                        let out = c.pos.iter().enumerate().filter(|(_, p)| !b.contains(**p));
                        part.exits.extend(out.map(|(q, _)| (c.k0 + q) as u32));
                    }
                }
                part
            })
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
            m.merge(super::Moved {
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
        m.merge(super::Moved {
            max_dx2,
            bad,
            outside: false,
        });
        self.after_move(m);
    }
}
