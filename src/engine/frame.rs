//! The system as the frame store sees it: the groups' layouts, a frame, the
//! exit table, the file's metadata, and the steps where frames fall.

use crate::dem::system::System;
use crate::math::Real;
use crate::scene::build::Scene;
use crate::scene::job::{JobSpec, PrecisionSpec};
use crate::store::frames::{FileMeta, Frame, GroupFrame, GroupLayout, Precision, Table};

/// Where frames fall: step 0 and the steps nearest to `t = 0, Δ, 2Δ, …`.
pub fn frame_steps(t0: Real, dt: Real, interval: Real, steps: u64) -> Vec<u64> {
    let mut out = vec![0u64];
    let mut k = (t0 / interval).ceil().max(0.0) as u64;
    loop {
        let s = ((k as Real * interval - t0) / dt).round();
        if s > steps as Real {
            break;
        }
        let s = s as u64;
        if s > *out.last().unwrap() {
            out.push(s);
        }
        k += 1;
    }
    out
}

/// The frame store's groups of the scene: slots, species, diameters, masses, extra fields.
pub(crate) fn layouts(scene: &Scene) -> Vec<GroupLayout> {
    let fric = scene.system.frictional();
    scene
        .groups
        .iter()
        .map(|g| GroupLayout {
            name: g.name.to_string(),
            slots: g.ids.len(),
            species: g
                .ids
                .iter()
                .map(|&id| scene.species[id as usize] as i32)
                .collect(),
            diameter: g
                .ids
                .iter()
                .map(|&id| scene.diameter[id as usize])
                .collect(),
            mass: g.ids.iter().map(|&id| scene.mass[id as usize]).collect(),
            extra: if fric && g.kind == crate::dem::grains::Kind::Jet {
                vec!["angular_velocity".into()]
            } else {
                Vec::new()
            },
        })
        .collect()
}

/// The frame of `sys` now: every grain in its group's slot (by stable id), empty slots `-1`.
pub(crate) fn frame(sys: &System, groups: &[crate::scene::build::Group], labels: &[i64]) -> Frame {
    let g = &sys.grains;
    let n_ids = labels.len();
    // (group, slot) of each stable id.
    let mut where_: Vec<(u16, u32)> = vec![(u16::MAX, 0); n_ids];
    let mut out: Vec<GroupFrame> = Vec::with_capacity(groups.len());
    for (gi, grp) in groups.iter().enumerate() {
        for (s, &id) in grp.ids.iter().enumerate() {
            where_[id as usize] = (gi as u16, s as u32);
        }
        let slots = grp.ids.len();
        let extra = if sys.frictional() && grp.kind == crate::dem::grains::Kind::Jet {
            vec![vec![f64::NAN; slots]]
        } else {
            Vec::new()
        };
        out.push(GroupFrame {
            id: vec![-1; slots],
            position: vec![[f64::NAN; 2]; slots],
            velocity: vec![[f64::NAN; 2]; slots],
            extra,
        });
    }
    for k in 0..g.len() {
        let id = g.id[k] as usize;
        let (gi, s) = where_[id];
        let f = &mut out[gi as usize];
        let s = s as usize;
        f.id[s] = labels[id];
        f.position[s] = [g.pos[k].x, g.pos[k].y];
        f.velocity[s] = [g.vel[k].x, g.vel[k].y];
        if let Some(w) = f.extra.first_mut() {
            w[s] = g.omega[k];
        }
    }
    Frame {
        step: sys.step as i64,
        time: sys.time(),
        groups: out,
    }
}

/// The exit records as the table `exits`.
pub(crate) fn exit_table(sys: &System, labels: &[i64]) -> Table {
    Table {
        name: "exits".into(),
        columns: ["id", "time", "x", "y", "vx", "vy", "ejecta_angle"]
            .map(String::from)
            .to_vec(),
        rows: sys
            .exits
            .iter()
            .map(|e| {
                vec![
                    labels[e.id as usize] as f64,
                    e.time,
                    e.pos.x,
                    e.pos.y,
                    e.vel.x,
                    e.vel.y,
                    e.ejecta_angle(),
                ]
            })
            .collect(),
    }
}

/// The frame store's metadata of the job: `/parameters` and the storage settings.
pub(crate) fn file_meta(spec: &JobSpec, scene: &Scene) -> FileMeta {
    let m = spec.material();
    let (tc, e) = m.tc_e();
    let mut p = serde_json::json!({
        "job": spec,
        "job_id": crate::campaign::id::job_id(spec),
        "seed": spec.seed,
        "physics_version": crate::PHYSICS_VERSION,
        "engine_version": crate::build_info::ENGINE_VERSION,
        "rustc_version": crate::build_info::RUSTC_VERSION,
        "cargo_lock_hash": crate::build_info::CARGO_LOCK_HASH,
        "kn": m.kn,
        "eta_n": m.eta_n,
        "kt": m.kt,
        "eta_t": m.eta_t,
        "mu_p": m.mu_p,
        "tc": tc,
        "e": e,
        "dt": scene.system.dt,
        "t0": scene.system.t0,
        "steps": scene.steps,
    });
    if let Some(j) = scene.jet {
        p["lattice_sites"] = j.sites.into();
        p["phi_ini"] = j.phi_ini.into();
        p["t_tail"] = j.t_tail.into();
    }
    FileMeta {
        author: "granjet".into(),
        creator: "granjet".into(),
        creator_version: crate::build_info::ENGINE_VERSION.into(),
        parameters: p,
        precision: match spec.output.precision {
            PrecisionSpec::F32 => Precision::F32,
            PrecisionSpec::F64 => Precision::F64,
        },
        deflate_level: spec.output.deflate,
        flush_each_frame: true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frames_at_start_and_multiples() {
        // t0 = −0.5, dt = 0.002: steps of t = 0, 10, 20 are 250, 5250, 10250.
        let f = frame_steps(-0.5, 0.002, 10.0, 10250);
        assert_eq!(f, vec![0, 250, 5250, 10250]);
        assert_eq!(frame_steps(0.0, 0.1, 1.0, 25), vec![0, 10, 20]);
    }
}
