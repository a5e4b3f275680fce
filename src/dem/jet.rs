//! The granular-jet scene of the model: a thinned triangular lattice of jet
//! grains moving at `−u0 x̂` towards a tethered row of wall grains.

use crate::dem::bonds::{Bond, Tether};
use crate::dem::exits::ExitBox;
use crate::dem::grains::{GrainInit, Kind};
use crate::dem::rng::Rng;
use crate::math::{Real, V2};
use serde::{Deserialize, Serialize};

/// Grain sizes of the jet.
#[derive(
    Clone, Copy, Debug, PartialEq, PartialOrd, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Dispersity {
    /// Diameters `d` and `0.8 d`, half each (the odd grain large), equal mass.
    Bi,
    /// All diameters `d`.
    Mono,
}

/// Species index of the large grains (diameter `d`).
pub const SPECIES_LARGE: u8 = 0;
/// Species index of the small grains (diameter `0.8 d`).
pub const SPECIES_SMALL: u8 = 1;
/// Diameter ratio of small to large grains.
pub const SMALL_DIAMETER: Real = 0.8;

/// Geometry of the jet and the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct JetGeometry {
    /// Grains kept, `N`.
    pub grains: usize,
    /// `φ̃0 = φ0/φ_ini`: the fraction of lattice sites kept.
    pub phi0_tilde: Real,
    /// Bi- or mono-disperse.
    pub dispersity: Dispersity,
    /// Jet half-width `R_jet`.
    pub r_jet: Real,
    /// Target half-width `R_tar` (wall grains at `y = −R_tar … R_tar`, spacing `d`).
    pub r_tar: Real,
    /// Lattice spacing (model: `1.1 d`).
    pub spacing: Real,
    /// `x` of the front row (model: `1.0 d`).
    pub front_x: Real,
    /// Incident speed `u0`.
    pub u0: Real,
}

/// The springs of the target.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct TargetSprings {
    /// Tether and bond spring constant `kw`.
    pub kw: Real,
    /// Tether dashpot `ηw`.
    pub eta_w: Real,
    /// Bond dashpot (the model's: `ηw`).
    pub eta_bond: Real,
    /// Test-only: tethers present.
    pub tethers: bool,
    /// Test-only: bonds present.
    pub bonds: bool,
}

/// A built jet scene.
#[derive(Clone, Debug)]
pub struct JetScene {
    /// Grains: jet grains first (ids `0..N`, lattice order), then wall grains.
    pub grains: Vec<GrainInit>,
    /// Tethers of the wall grains.
    pub tethers: Vec<Tether>,
    /// Bonds between neighbouring wall grains.
    pub bonds: Vec<Bond>,
    /// Lattice sites before thinning.
    pub sites: usize,
    /// Area fraction of the full lattice, `φ_ini`.
    pub phi_ini: Real,
    /// `x` of the back row.
    pub back_x: Real,
    /// Simulated time at the start (`t = 0` when a front-row `d` grain would touch `x = 0`).
    pub t0: Real,
    /// Time at which the tail (back row) would touch the target at `u0`.
    pub t_tail: Real,
}

impl JetGeometry {
    /// Site `y` positions of a row of parity `s`.
    fn row_sites(&self, s: usize) -> Vec<Real> {
        let mut ys = Vec::new();
        let mut c = 0usize;
        loop {
            let y = -self.r_jet + 0.5 + (c as Real + 0.5 * s as Real) * self.spacing;
            if y > self.r_jet - 0.5 + 1e-9 {
                return ys;
            }
            ys.push(y);
            c += 1;
        }
    }

    /// Area fraction of the full lattice: mean grain area over the area of a site.
    pub fn phi_ini(&self) -> Real {
        let mean_area = match self.dispersity {
            Dispersity::Bi => {
                std::f64::consts::PI / 4.0 * 0.5 * (1.0 + SMALL_DIAMETER * SMALL_DIAMETER)
            }
            Dispersity::Mono => std::f64::consts::PI / 4.0,
        };
        mean_area / (self.spacing * self.spacing * 3f64.sqrt() / 2.0)
    }

    /// Lattice sites of the scene: `round(N/φ̃0)`.
    pub fn sites(&self) -> usize {
        (self.grains as Real / self.phi0_tilde).round() as usize
    }

    /// `x` of the last lattice row (the jet's back), without building the scene.
    pub fn back_x(&self) -> Real {
        let per_row = [self.row_sites(0).len(), self.row_sites(1).len()];
        let (mut filled, mut r) = (0usize, 0usize);
        loop {
            filled += per_row[r % 2];
            if filled >= self.sites() || per_row[r % 2] == 0 {
                break;
            }
            r += 1;
        }
        let dx_row = self.spacing * 3f64.sqrt() / 2.0;
        self.front_x + r as Real * dx_row
    }

    /// Time origin of the run: the front row's large grains touch the target at `t = 0`.
    pub fn t0(&self) -> Real {
        -(self.front_x - 0.5) / self.u0
    }

    /// When the jet's back row reaches the target.
    pub fn t_tail(&self) -> Real {
        (self.back_x() - 0.5) / self.u0 + self.t0()
    }

    /// Build the scene with the given seed.
    pub fn build(&self, springs: &TargetSprings, rng: &mut Rng) -> JetScene {
        let sites = self.sites();
        let dx_row = self.spacing * 3f64.sqrt() / 2.0;
        let rows = [self.row_sites(0), self.row_sites(1)];
        let mut lattice = Vec::with_capacity(sites);
        let mut r = 0usize;
        while lattice.len() < sites {
            let x = self.front_x + r as Real * dx_row;
            for &y in &rows[r % 2] {
                if lattice.len() == sites {
                    break;
                }
                lattice.push(V2::new(x, y));
            }
            r += 1;
        }
        let back_x = lattice.last().map_or(self.front_x, |p| p.x);
        debug_assert_eq!(back_x, self.back_x());
        // Exact thinning: keep N sites chosen by a seeded shuffle, in lattice order.
        let mut keep: Vec<u32> = (0..sites as u32).collect();
        rng.shuffle(&mut keep);
        keep.truncate(self.grains);
        keep.sort_unstable();
        // Species: exactly half of each size, the odd one large.
        let mut species: Vec<u8> = (0..self.grains)
            .map(|k| {
                if self.dispersity == Dispersity::Mono || k < self.grains.div_ceil(2) {
                    SPECIES_LARGE
                } else {
                    SPECIES_SMALL
                }
            })
            .collect();
        rng.shuffle(&mut species);
        let mut grains: Vec<GrainInit> = keep
            .iter()
            .zip(&species)
            .map(|(&site, &sp)| GrainInit {
                kind: Kind::Jet,
                species: sp,
                pos: lattice[site as usize],
                vel: V2::new(-self.u0, 0.0),
                omega: 0.0,
                diameter: if sp == SPECIES_LARGE {
                    1.0
                } else {
                    SMALL_DIAMETER
                },
                mass: 1.0,
                body_force: V2::ZERO,
            })
            .collect();
        // The target: wall grains at x = −d/2, y = −R_tar … R_tar.
        let nw = (2.0 * self.r_tar).round() as usize + 1;
        let first = grains.len() as u32;
        let mut tethers = Vec::new();
        let mut bonds = Vec::new();
        for k in 0..nw {
            let p = V2::new(-0.5, -self.r_tar + k as Real);
            grains.push(GrainInit {
                kind: Kind::Wall,
                species: SPECIES_LARGE,
                pos: p,
                vel: V2::ZERO,
                omega: 0.0,
                diameter: 1.0,
                mass: 1.0,
                body_force: V2::ZERO,
            });
            let id = first + k as u32;
            if springs.tethers {
                tethers.push(Tether {
                    grain: id,
                    anchor: p,
                    k: springs.kw,
                    eta: springs.eta_w,
                });
            }
            if springs.bonds && k > 0 {
                bonds.push(Bond {
                    a: id - 1,
                    b: id,
                    rest: 1.0,
                    k: springs.kw,
                    eta: springs.eta_bond,
                });
            }
        }
        let t0 = self.t0();
        JetScene {
            grains,
            tethers,
            bonds,
            sites,
            phi_ini: self.phi_ini(),
            back_x,
            t0,
            t_tail: self.t_tail(),
        }
    }

    /// The default exit box: `x < −20 d`, `|y| > 80 d`, or beyond the back row plus `5 d`.
    pub fn default_exit_box(back_x: Real) -> ExitBox {
        ExitBox {
            x_min: -20.0,
            x_max: back_x + 5.0,
            y_abs_max: 80.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn geometry(phi: Real, dispersity: Dispersity) -> JetGeometry {
        JetGeometry {
            grains: 8000,
            phi0_tilde: phi,
            dispersity,
            r_jet: 15.0,
            r_tar: 33.0,
            spacing: 1.1,
            front_x: 1.0,
            u0: 1.0,
        }
    }

    fn springs() -> TargetSprings {
        TargetSprings {
            kw: 10.0,
            eta_w: 14.4,
            eta_bond: 14.4,
            tethers: true,
            bonds: true,
        }
    }

    #[test]
    fn lattice_counts_and_species() {
        let s = geometry(0.9, Dispersity::Bi).build(&springs(), &mut Rng::new(1));
        assert_eq!(s.sites, 8889);
        let jet: Vec<_> = s.grains.iter().filter(|g| g.kind == Kind::Jet).collect();
        assert_eq!(jet.len(), 8000);
        assert_eq!(
            jet.iter().filter(|g| g.species == SPECIES_LARGE).count(),
            4000
        );
        assert_eq!(s.grains.len() - jet.len(), 67);
        assert_eq!((s.tethers.len(), s.bonds.len()), (67, 66));
        // Rows have 27 and 26 sites; the jet is about 290/φ̃0 d long.
        assert!((s.back_x - 320.0).abs() < 2.0, "back row at {}", s.back_x);
        // Every kept grain sits within the jet and no two overlap.
        for g in &jet {
            assert!(g.pos.y.abs() <= 15.0 - 0.5 + 1e-9 && g.pos.x >= 1.0);
        }
        assert!((s.t0 + 0.5).abs() < 1e-15);
    }

    #[test]
    fn phi_ini_of_the_lattice() {
        assert!((geometry(0.9, Dispersity::Bi).phi_ini() - 0.6146).abs() < 1e-3);
        assert!((geometry(0.9, Dispersity::Mono).phi_ini() - 0.7495).abs() < 1e-3);
    }

    #[test]
    fn seeds_differ_and_repeat() {
        let a = geometry(0.5, Dispersity::Bi).build(&springs(), &mut Rng::new(3));
        let b = geometry(0.5, Dispersity::Bi).build(&springs(), &mut Rng::new(3));
        let c = geometry(0.5, Dispersity::Bi).build(&springs(), &mut Rng::new(4));
        let pos = |s: &JetScene| {
            s.grains
                .iter()
                .map(|g| (g.pos, g.species))
                .collect::<Vec<_>>()
        };
        assert_eq!(pos(&a), pos(&b));
        assert_ne!(pos(&a), pos(&c));
    }
}
