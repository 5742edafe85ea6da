//! The cost-scale schedule: the cost is multiplied by a scale that rises geometrically, ×10
//! over the first 50 iterations by default (Sec. 4: a low cost early gives broad trajectory
//! distributions, good for learning; the higher final cost gives a less stochastic policy).

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// scale(i) = initial_scale · factor^(min(i, ramp_iterations) / ramp_iterations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostSchedule {
    /// The scale at iteration 0. Default 1.
    pub initial_scale: f64,
    /// The total growth: the scale reaches `initial_scale · factor` at `ramp_iterations` and
    /// stays there. Default 10.
    pub factor: f64,
    /// Iterations over which the scale rises; 0 means the final scale from iteration 0.
    /// Default 50.
    pub ramp_iterations: u64,
}

impl Default for CostSchedule {
    fn default() -> Self {
        Self { initial_scale: 1.0, factor: 10.0, ramp_iterations: 50 }
    }
}

impl CostSchedule {
    /// Checks that `initial_scale` and `factor` are finite and > 0.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("cost_schedule.initial_scale", self.initial_scale),
            ("cost_schedule.factor", self.factor),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(CoreError::InvalidParameter {
                    name: name.into(),
                    reason: format!("{v} is not finite and > 0"),
                });
            }
        }
        Ok(())
    }

    /// The cost scale at (0-based) iteration `iteration`.
    pub fn scale(&self, iteration: u64) -> f64 {
        if self.ramp_iterations == 0 {
            return self.initial_scale * self.factor;
        }
        let progress = iteration.min(self.ramp_iterations) as f64 / self.ramp_iterations as f64;
        self.initial_scale * self.factor.powf(progress)
    }
}
