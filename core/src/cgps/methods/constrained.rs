//! Constrained guided policy search (Algorithm 1): each q_i is optimized against the
//! Lagrangian with the policy terms (Eq. 3, by Algorithm 2), the policy is fitted to q's
//! samples with weights λ_t A_t⁻¹ (Section 3.2), and λ is raised by Eq. 2.

use serde::{Deserialize, Serialize};

use super::Method;
use super::trajectory_set::{self, Weights};
use crate::cgps::job::{JobWork, Objective, PolicyConstraint, TrajectoryResult};
use crate::cgps::state::RunState;
use crate::error::Result;
use crate::fit::FitData;

/// CGPS. Stateless beyond the run: its duals are the run's.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct ConstrainedGps;

impl Method for ConstrainedGps {
    /// Algorithm 2 against the policy once one has been fitted; before the first fit, against
    /// the cost alone.
    fn work(&self, run: &RunState, i: usize) -> JobWork {
        let objective = match run.fitted_policy() {
            Some(policy) => Objective::Constrained(Box::new(PolicyConstraint {
                policy: policy.clone(),
                lambda: run.duals.lambda(i).to_vec(),
            })),
            None => Objective::Cost,
        };
        trajectory_set::optimize_work(run, objective)
    }

    fn prepare(&self, run: &RunState, results: &mut [TrajectoryResult]) -> Result<()> {
        trajectory_set::keep_in_tube(run, results)
    }

    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData> {
        trajectory_set::training_set(run, results, Weights::Duals)
    }

    fn raises_duals(&self) -> bool {
        true
    }
}
