//! The numerical-health checks of a running job.

use crate::dem::system::System;
use crate::error::{Error, Result};
use crate::math::Real;
use crate::scene::job::JobSpec;

/// The numerical-health checks after a chunk of steps, with the mechanical
/// energy `energy` when it is to be checked; an error stops the job before
/// anything of this state is written.
pub(crate) fn health(
    spec: &JobSpec,
    sys: &mut System,
    energy: Option<Real>,
    e_ref: Real,
) -> Result<()> {
    // A step too long for the contact makes the integrator unstable; grains
    // too soft for the flow overlap too far at any step (a shorter `tc` at
    // the same `dt_over_tc` keeps the integrator where it was).
    let unstable =
        "lower integrator.dt_over_tc (0.02 is the source's): the step is too long for the contact";
    let overlap = "stiffen the grains (a shorter material.tc) if they are too soft for the flow, \
                   or lower integrator.dt_over_tc (0.02 is the source's) if the step is too long; \
                   health.max_overlap sets the bound";
    if let Some(step) = sys.monitor.non_finite_step {
        let g = &sys.grains;
        let bad: Vec<u32> = (0..g.len())
            .filter(|&k| !(g.pos[k].is_finite() && g.vel[k].is_finite() && g.omega[k].is_finite()))
            .map(|k| g.id[k])
            .take(10)
            .collect();
        return Err(Error::Health {
            step,
            time: sys.t0 + step as Real * sys.dt,
            quantity: "a position or velocity".into(),
            value: f64::NAN,
            bound: f64::MAX,
            grains: bad,
            hint: unstable.into(),
        });
    }
    let w = sys.monitor.take_window();
    if w.ratio > spec.health.max_overlap {
        return Err(Error::Health {
            step: w.step,
            time: sys.t0 + w.step as Real * sys.dt,
            quantity: "overlap / smaller diameter".into(),
            value: w.ratio,
            bound: spec.health.max_overlap,
            grains: w.ids.into_iter().filter(|&i| i != u32::MAX).collect(),
            hint: overlap.into(),
        });
    }
    if let Some(e) = energy {
        let e = e + sys.energy_exited;
        let bound = spec.health.energy_growth * e_ref.abs().max(Real::MIN_POSITIVE);
        if e - e_ref > bound {
            return Err(Error::Health {
                step: sys.step,
                time: sys.time(),
                quantity: "growth of the mechanical energy (with what left at the exits)".into(),
                value: e - e_ref,
                bound,
                grains: Vec::new(),
                hint: unstable.into(),
            });
        }
    }
    Ok(())
}
