//! Pushes: a horizontal force on the torso for a short time, starting at a chosen step.

use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};

/// Smallest and largest push magnitude the tasks allow, N.
pub const PUSH_FORCE_RANGE: [f64; 2] = [250.0, 500.0];

/// A horizontal push on the walker's torso.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PushSpec {
    /// Horizontal force, N; its magnitude must be in [250, 500], the sign is the direction
    /// (+x pushes forward). Default 500.
    pub force: f64,
    /// How long the force acts, s, in (0, 1]. Default 0.1.
    pub duration: f64,
    /// First time step the force acts at. Default 100.
    pub at_step: usize,
}

impl Default for PushSpec {
    fn default() -> Self {
        Self { force: 500.0, duration: 0.1, at_step: 100 }
    }
}

impl PushSpec {
    /// Checks the documented ranges; `name` prefixes the field path.
    pub fn validate(&self, name: &str) -> Result<()> {
        let f = self.force.abs();
        if !(self.force.is_finite() && (PUSH_FORCE_RANGE[0]..=PUSH_FORCE_RANGE[1]).contains(&f)) {
            return Err(invalid(
                format!("{name}.force"),
                format!("magnitude must be in [250, 500] N, got {}", self.force),
            ));
        }
        if !(self.duration.is_finite() && self.duration > 0.0 && self.duration <= 1.0) {
            return Err(invalid(
                format!("{name}.duration"),
                format!("must be in (0, 1] s, got {}", self.duration),
            ));
        }
        Ok(())
    }

    /// Number of time steps the force acts for at step length `dt` (the duration rounded to
    /// whole steps, at least one), so that force × steps × dt is the intended impulse.
    pub fn steps(&self, dt: f64) -> usize {
        ((self.duration / dt).round() as usize).max(1)
    }

    /// The push force at step `t`, N (0 outside the push).
    pub fn force_at(&self, t: usize, dt: f64) -> f64 {
        if t >= self.at_step && t < self.at_step + self.steps(dt) { self.force } else { 0.0 }
    }
}
