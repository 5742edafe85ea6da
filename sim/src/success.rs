//! [`SuccessParams`]: the thresholds of the success test (`[task.success]`). They sit below
//! the robots, whose fall tests read them, and below the spec that holds them.

use serde::{Deserialize, Serialize};

/// Thresholds of [`crate::Task::success`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SuccessParams {
    /// Walker: the torso centre must stay at least this high above the ground, m. Default 0.8
    /// (the standing height is 1.23 m; a fallen walker's torso is below 0.5 m).
    pub min_height: f64,
    /// Walker: |torso angle| must stay below this, rad. Default 0.8 (about 45°).
    pub max_torso_angle: f64,
    /// The mean forward velocity must reach this fraction of the target. Default 0.8.
    pub velocity_fraction: f64,
}

impl Default for SuccessParams {
    fn default() -> Self {
        Self { min_height: 0.8, max_torso_angle: 0.8, velocity_fraction: 0.8 }
    }
}
