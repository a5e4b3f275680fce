//! Grains in structure-of-arrays form.
//!
//! Every per-grain quantity is its own array, indexed by the grain's current
//! position in the arrays. Arrays are re-ordered (sorted by cell for
//! locality, compacted when grains leave); a grain keeps its stable `id`
//! through all of that, and everything that must follow a grain — the
//! integrator's previous derivatives included — lives in these arrays.

use crate::math::{Real, V2};
use serde::{Deserialize, Serialize};

/// What a grain is, which decides how it moves and what it touches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    /// A free grain of the jet: feels contacts and body forces, rotates when frictional.
    Jet,
    /// A target grain: translates, does not rotate, feels tethers and bonds and
    /// contacts with jet grains (not with other wall grains).
    Wall,
    /// An immovable grain (infinite mass), in contact with jet grains only.
    Fixed,
}

/// The grains of a scene.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Grains {
    /// Stable id (dense, `0..n_initial`), never reused.
    pub id: Vec<u32>,
    /// Kind of each grain.
    pub kind: Vec<Kind>,
    /// Species index (size class), as written to frames.
    pub species: Vec<u8>,
    /// Radius `R`.
    pub radius: Vec<Real>,
    /// Mass `m` (used by diagnostics; infinite for fixed grains is stored as `inv_mass = 0`).
    pub mass: Vec<Real>,
    /// `1/m`, zero for fixed grains.
    pub inv_mass: Vec<Real>,
    /// `1/I` with `I = m R²/2`, zero for grains that do not rotate.
    pub inv_inertia: Vec<Real>,
    /// Centre position.
    pub pos: Vec<V2>,
    /// Velocity.
    pub vel: Vec<V2>,
    /// Acceleration of the current step, `a(n)`.
    pub acc: Vec<V2>,
    /// AB2 history: `v(n−1)`.
    pub prev_vel: Vec<V2>,
    /// AB2 history: `a(n−1)`.
    pub prev_acc: Vec<V2>,
    /// Rotation angle (empty without friction: [`Grains::drop_rotation`]).
    pub angle: Vec<Real>,
    /// Angular velocity `ω` (z component); kept in every scene (frames store it).
    pub omega: Vec<Real>,
    /// Angular acceleration of the current step (empty without friction).
    pub alpha: Vec<Real>,
    /// AB2 history: `ω(n−1)` (empty without friction).
    pub prev_omega: Vec<Real>,
    /// AB2 history: `α(n−1)` (empty without friction).
    pub prev_alpha: Vec<Real>,
    /// Constant body force per grain (empty when the scene has none).
    pub body_force: Vec<V2>,
    /// Tangential history `ξ` of each grain's contact with the test plane (empty without a plane).
    pub plane_xi: Vec<Real>,
}

/// The initial state of one grain, as given by a scene.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GrainInit {
    /// Kind.
    pub kind: Kind,
    /// Species index.
    pub species: u8,
    /// Position.
    pub pos: V2,
    /// Velocity.
    pub vel: V2,
    /// Angular velocity.
    pub omega: Real,
    /// Diameter.
    pub diameter: Real,
    /// Mass.
    pub mass: Real,
    /// Constant body force.
    pub body_force: V2,
}

impl Grains {
    /// Number of grains present.
    pub fn len(&self) -> usize {
        self.id.len()
    }

    /// True when no grain is left.
    pub fn is_empty(&self) -> bool {
        self.id.is_empty()
    }

    /// Build the arrays from initial states; ids are `0..n` in the given order.
    /// `body_forces` and `plane` decide whether the optional arrays exist;
    /// the four only rotation needs are left to [`Grains::restore_rotation`]
    /// (which [`crate::dem::system::System::new`] calls for a frictional
    /// scene). Every array is allocated at its final length at once.
    pub fn from_inits(inits: &[GrainInit], plane: bool) -> Self {
        let n = inits.len();
        let any_body = inits.iter().any(|g| g.body_force != V2::ZERO);
        let mut g = Grains {
            id: Vec::with_capacity(n),
            kind: Vec::with_capacity(n),
            species: Vec::with_capacity(n),
            radius: Vec::with_capacity(n),
            mass: Vec::with_capacity(n),
            inv_mass: Vec::with_capacity(n),
            inv_inertia: Vec::with_capacity(n),
            pos: Vec::with_capacity(n),
            vel: Vec::with_capacity(n),
            omega: Vec::with_capacity(n),
            body_force: Vec::with_capacity(if any_body { n } else { 0 }),
            ..Grains::default()
        };
        for (k, s) in inits.iter().enumerate() {
            let r = 0.5 * s.diameter;
            let fixed = s.kind == Kind::Fixed;
            g.id.push(k as u32);
            g.kind.push(s.kind);
            g.species.push(s.species);
            g.radius.push(r);
            g.mass.push(s.mass);
            g.inv_mass.push(if fixed { 0.0 } else { 1.0 / s.mass });
            g.inv_inertia.push(if s.kind == Kind::Jet {
                2.0 / (s.mass * r * r)
            } else {
                0.0
            });
            g.pos.push(s.pos);
            let (v, w) = if fixed {
                (V2::ZERO, 0.0)
            } else {
                (s.vel, s.omega)
            };
            g.vel.push(v);
            g.omega.push(if s.kind == Kind::Jet { w } else { 0.0 });
            if any_body {
                g.body_force
                    .push(if fixed { V2::ZERO } else { s.body_force });
            }
        }
        g.acc = vec![V2::ZERO; n];
        g.prev_vel = g.vel.clone();
        g.prev_acc = vec![V2::ZERO; n];
        if plane {
            g.plane_xi = vec![0.0; n];
        }
        g
    }

    /// Start a force evaluation, whose sums then accumulate in `acc` and
    /// `alpha`: `acc` holds the body forces (every grain's), or zero from
    /// `k0` on in a scene without any; with `torques`, `alpha` is zero from
    /// `k0` on. The grains before `k0` (the cruising block) feel nothing.
    pub fn start_forces(&mut self, k0: usize, torques: bool) {
        if self.body_force.is_empty() {
            self.acc[k0..].fill(V2::ZERO);
        } else {
            self.acc.copy_from_slice(&self.body_force);
        }
        if torques {
            self.alpha[k0..].fill(0.0);
        }
    }

    /// Drop the arrays only rotation needs (`angle`, `alpha`, `prev_omega`,
    /// `prev_alpha`; `omega` stays, as frames store it): a frictionless
    /// scene never reads or writes them, and they are 32 of its bytes per
    /// grain. Re-ordering skips empty arrays.
    pub fn drop_rotation(&mut self) {
        for v in [
            &mut self.angle,
            &mut self.alpha,
            &mut self.prev_omega,
            &mut self.prev_alpha,
        ] {
            *v = Vec::new();
        }
    }

    /// Make the arrays only rotation needs, when they are missing, as for
    /// a fresh state (`ω(n−1) = ω`, the rest zero). After frictionless
    /// steps these are the values the arrays would hold had they been kept,
    /// since those steps leave `ω` unchanged.
    pub fn restore_rotation(&mut self) {
        let n = self.len();
        if self.angle.len() != n {
            self.angle = vec![0.0; n];
            self.alpha = vec![0.0; n];
            self.prev_omega = self.omega.clone();
            self.prev_alpha = vec![0.0; n];
        }
    }

    /// Re-order every array by `order` (new index `k` takes old index `order[k]`);
    /// `order` may be shorter than the arrays, which drops the grains left out.
    /// `scratch` is reused between calls to avoid allocation.
    pub fn permute(&mut self, order: &[u32], scratch: &mut PermuteScratch) {
        self.permute_from(0, order, scratch, 1);
    }

    /// Re-order the arrays from index `start` on: new index `start + k` takes
    /// old index `order[k]` (every entry `≥ start`); entries before `start`
    /// stay where they are, and grains left out of `order` are dropped.
    ///
    /// Each array is moved once: in place when `order` is ascending (grains
    /// dropped, the rest closing up: no entry is overwritten before it is
    /// read), else gathered into a scratch array that then takes its place,
    /// with the entries before `start` copied along when they are fewer
    /// than those after (otherwise the gathered ones are copied back). With
    /// `threads > 1`, two groups of arrays move at once (on the current
    /// rayon pool).
    pub fn permute_from(
        &mut self,
        start: usize,
        order: &[u32],
        scratch: &mut PermuteScratch,
        threads: usize,
    ) {
        #[derive(Clone, Copy)]
        enum How {
            InPlace,
            Swap,
            CopyBack,
        }
        fn apply<T: Copy>(v: &mut Vec<T>, start: usize, order: &[u32], tmp: &mut Vec<T>, how: How) {
            if v.is_empty() {
                return;
            }
            match how {
                How::InPlace => {
                    for (q, &k) in order.iter().enumerate() {
                        v[start + q] = v[k as usize];
                    }
                    v.truncate(start + order.len());
                }
                How::Swap => {
                    tmp.clear();
                    tmp.extend_from_slice(&v[..start]);
                    tmp.extend(order.iter().map(|&k| v[k as usize]));
                    std::mem::swap(v, tmp);
                }
                How::CopyBack => {
                    tmp.clear();
                    tmp.extend(order.iter().map(|&k| v[k as usize]));
                    v.truncate(start);
                    v.extend_from_slice(tmp);
                }
            }
        }
        debug_assert!(order.iter().all(|&k| k as usize >= start));
        let how = if order.windows(2).all(|w| w[0] < w[1]) {
            How::InPlace
        } else if start <= order.len() {
            How::Swap
        } else {
            How::CopyBack
        };
        // Two groups of about the same bytes per grain, each with scratch
        // of its own: on two threads when asked.
        let s = scratch;
        let mut scalars = || {
            apply(&mut self.id, start, order, &mut s.u32s, how);
            apply(&mut self.kind, start, order, &mut s.kinds, how);
            apply(&mut self.species, start, order, &mut s.u8s, how);
            for v in [
                &mut self.radius,
                &mut self.mass,
                &mut self.inv_mass,
                &mut self.inv_inertia,
                &mut self.angle,
                &mut self.omega,
                &mut self.alpha,
                &mut self.prev_omega,
                &mut self.prev_alpha,
                &mut self.plane_xi,
            ] {
                apply(v, start, order, &mut s.reals, how);
            }
        };
        let mut vectors = || {
            for v in [
                &mut self.pos,
                &mut self.vel,
                &mut self.acc,
                &mut self.prev_vel,
                &mut self.prev_acc,
                &mut self.body_force,
            ] {
                apply(v, start, order, &mut s.vecs, how);
            }
        };
        if threads > 1 {
            rayon::join(scalars, vectors);
        } else {
            scalars();
            vectors();
        }
    }
}

/// Reusable buffers for [`Grains::permute`].
#[derive(Clone, Debug, Default)]
pub struct PermuteScratch {
    u32s: Vec<u32>,
    kinds: Vec<Kind>,
    u8s: Vec<u8>,
    reals: Vec<Real>,
    vecs: Vec<V2>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ten grains told apart by every array (ids, positions, masses).
    fn ten() -> Grains {
        let inits: Vec<GrainInit> = (0..10)
            .map(|k| GrainInit {
                kind: if k % 3 == 0 { Kind::Wall } else { Kind::Jet },
                species: (k % 2) as u8,
                pos: V2::new(k as Real, -(k as Real)),
                vel: V2::new(0.5 * k as Real, 1.0),
                omega: 0.1 * k as Real,
                diameter: 1.0 + 0.01 * k as Real,
                mass: 1.0 + k as Real,
                body_force: V2::ZERO,
            })
            .collect();
        let mut g = Grains::from_inits(&inits, true);
        g.restore_rotation();
        g
    }

    /// Every way of moving the arrays (in place for an ascending order,
    /// swapped in or copied back otherwise) gives the grains `order` names,
    /// on one thread and with the two groups of arrays on two.
    #[test]
    fn every_reordering_path_gives_the_named_grains() {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let cases: [(usize, &[u32]); 4] = [
            (3, &[3, 5, 6, 9]),             // ascending: in place, grains dropped
            (2, &[9, 2, 4, 3, 8, 5]),       // prefix shorter: swapped in
            (7, &[9, 7]),                   // prefix longer: copied back
            (0, &[4, 0, 1, 2, 3, 5, 6, 7]), // from the start
        ];
        for (threads, (start, order)) in [1, 2].into_iter().flat_map(|t| cases.map(|c| (t, c))) {
            let old = ten();
            let mut g = old.clone();
            pool.install(|| g.permute_from(start, order, &mut PermuteScratch::default(), threads));
            let names: Vec<usize> = (0..start)
                .chain(order.iter().map(|&k| k as usize))
                .collect();
            assert_eq!(g.len(), names.len());
            for (q, &k) in names.iter().enumerate() {
                assert_eq!(
                    g.id[q], old.id[k],
                    "{threads} threads, start {start}, order {order:?}"
                );
                assert_eq!(g.kind[q], old.kind[k]);
                assert_eq!(g.species[q], old.species[k]);
                assert_eq!(g.radius[q], old.radius[k]);
                assert_eq!(g.mass[q], old.mass[k]);
                assert_eq!(g.pos[q], old.pos[k]);
                assert_eq!(g.vel[q], old.vel[k]);
                assert_eq!(g.omega[q], old.omega[k]);
                assert_eq!(g.prev_omega[q], old.prev_omega[k]);
            }
            for v in [&g.plane_xi, &g.angle, &g.alpha, &g.prev_alpha] {
                assert_eq!(v.len(), names.len());
            }
            assert!(g.body_force.is_empty(), "an empty array stays empty");
        }
    }
}
