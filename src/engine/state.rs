//! The whole state of a running job: what a checkpoint holds.

use crate::dem::system::System;
use crate::measure::Measurement;
use crate::scene::build::Scene;
use crate::scene::job::JobSpec;
use serde::{Deserialize, Serialize};

/// The whole state of a running job: what a checkpoint holds.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct JobState {
    /// The simulated system.
    pub system: System,
    /// Index of the next frame to write.
    pub next_frame: u64,
    /// Mechanical energy at the start (for the energy-growth check).
    pub e_ref: f64,
    /// Grain-steps done so far.
    pub grain_steps: u64,
    /// Next step at which telemetry is due.
    pub next_telemetry: u64,
    /// Step of the checkpoint this state was saved in (0 before the first);
    /// it also names the segment being written, which starts there.
    pub checkpointed_at: u64,
    /// The mesh measurement (jet scenes).
    pub measure: Option<Measurement>,
}

impl JobState {
    /// The state of the job `spec`, built as `scene`, before its first step.
    pub fn fresh(spec: &JobSpec, scene: &Scene) -> Self {
        let mut system = scene.system.clone();
        let e_ref = system.energy().total() + system.energy_exited;
        JobState {
            system,
            next_frame: 0,
            e_ref,
            grain_steps: 0,
            next_telemetry: 0,
            checkpointed_at: 0,
            measure: spec.measurement(),
        }
    }
}
