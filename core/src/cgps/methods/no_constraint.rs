//! The ablation of CGPS without its constraint: λ held at 0, so each q_i is optimized
//! against the cost alone, and the policy is fitted to q's samples by behaviour cloning
//! (weights A_t⁻¹).

use serde::{Deserialize, Serialize};

use super::Method;
use super::trajectory_set::{self, Weights};
use crate::cgps::job::{JobWork, Objective, TrajectoryResult};
use crate::cgps::state::RunState;
use crate::error::Result;
use crate::fit::FitData;

/// CGPS with λ = 0.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct NoConstraint;

impl Method for NoConstraint {
    fn work(&self, run: &RunState, _i: usize) -> JobWork {
        trajectory_set::optimize_work(run, Objective::Cost)
    }

    fn prepare(&self, run: &RunState, results: &mut [TrajectoryResult]) -> Result<()> {
        trajectory_set::keep_in_tube(run, results)
    }

    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData> {
        trajectory_set::training_set(run, results, Weights::Uniform)
    }
}
