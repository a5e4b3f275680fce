//! The measurement as tables under `/observables` of a job's frames file.
//!
//! | table | rows | what |
//! |---|---|---|
//! | `meshes` | 30 | [`MeshValues`] of the whole window (columns [`VALUE_COLUMNS`]) |
//! | `meshes_first_half`, `meshes_second_half` | 30 each | the same for each half (steady-state check) |
//! | `mesh_sums` | 60 | the raw sums of both halves ([`MeshSums`]) |
//! | `velocity_sums` | 2 × (60 + 33) | the half-layer and shifted-bin sums of both halves |
//! | `tg_center` | one per sample | `Tg(t)` of the (a)-layer bin `−Δy < y ≤ 0` |
//! | `window` | 1 | start, end, interval, samples per half, `Δx`, `Δy` |
//! | `contacts_final` | one per contact | the touching pairs at the end (stable ids) and their forces |

#[cfg(doc)]
use super::MeshSums;
use super::{derive, Accumulators, Measurement, MeshValues, VALUE_COLUMNS};
use crate::dem::system::PairForce;
use crate::math::Real;
use crate::store::frames::Table;

fn table(name: &str, columns: &[&str], rows: Vec<Vec<Real>>) -> Table {
    Table {
        name: name.into(),
        columns: columns.iter().map(|c| c.to_string()).collect(),
        rows,
    }
}

fn values(name: &str, v: &[MeshValues]) -> Table {
    table(
        name,
        &VALUE_COLUMNS,
        v.iter().map(MeshValues::row).collect(),
    )
}

impl Measurement {
    /// Every table of the measurement, and the final contacts, whose grains
    /// are named by `ids` (array index → stable id).
    pub fn tables(&self, contacts: &[PairForce], ids: &[u32]) -> Vec<Table> {
        let g = &self.geometry;
        let whole = self.whole();
        let mut sums = Vec::new();
        let mut vels = Vec::new();
        for (h, acc) in self.halves.iter().enumerate() {
            push_sums(h, acc, &mut sums, &mut vels);
        }
        vec![
            values("meshes", &derive(g, &whole)),
            values("meshes_first_half", &derive(g, &self.halves[0])),
            values("meshes_second_half", &derive(g, &self.halves[1])),
            table(
                "mesh_sums",
                &[
                    "half",
                    "layer",
                    "bin",
                    "n",
                    "mass",
                    "mvx",
                    "mvy",
                    "muu_xx",
                    "muu_yy",
                    "muu_xy",
                    "area",
                    "virial_xx",
                    "virial_yy",
                    "virial_xy",
                    "virial_yx",
                    "contacts",
                    "isolated",
                ],
                sums,
            ),
            table(
                "velocity_sums",
                &["half", "grid", "column", "bin", "n", "mass", "mvx", "mvy"],
                vels,
            ),
            table(
                "tg_center",
                &["t", "tg", "n"],
                self.tg_series
                    .iter()
                    .map(|p| vec![p.t, p.tg, p.n as Real])
                    .collect(),
            ),
            table(
                "window",
                &[
                    "start",
                    "end",
                    "interval",
                    "samples_first_half",
                    "samples_second_half",
                    "dx",
                    "dy",
                ],
                vec![vec![
                    self.start,
                    self.end,
                    self.interval,
                    self.halves[0].samples as Real,
                    self.halves[1].samples as Real,
                    g.dx,
                    g.dy,
                ]],
            ),
            table(
                "contacts_final",
                &["id_i", "id_j", "fx", "fy"],
                contacts
                    .iter()
                    .map(|c| {
                        vec![
                            ids[c.i as usize] as Real,
                            ids[c.j as usize] as Real,
                            c.force.x,
                            c.force.y,
                        ]
                    })
                    .collect(),
            ),
        ]
    }
}

/// Rows of the raw sums of one half (`grid` 0: half-layers, 1: shifted bins).
fn push_sums(h: usize, acc: &Accumulators, sums: &mut Vec<Vec<Real>>, vels: &mut Vec<Vec<Real>>) {
    for (k, m) in acc.main.iter().enumerate() {
        sums.push(vec![
            h as Real,
            (k / super::BINS) as Real,
            (k % super::BINS) as Real,
            m.n as Real,
            m.mass,
            m.mv.x,
            m.mv.y,
            m.muu[0],
            m.muu[1],
            m.muu[2],
            m.area,
            m.virial[0],
            m.virial[1],
            m.virial[2],
            m.virial[3],
            m.contacts as Real,
            m.isolated as Real,
        ]);
    }
    for (grid, (list, width)) in [(&acc.half, super::BINS), (&acc.shifted, super::SHIFTED)]
        .into_iter()
        .enumerate()
    {
        for (k, v) in list.iter().enumerate() {
            vels.push(vec![
                h as Real,
                grid as Real,
                (k / width) as Real,
                (k % width) as Real,
                v.n as Real,
                v.mass,
                v.mv.x,
                v.mv.y,
            ]);
        }
    }
}
