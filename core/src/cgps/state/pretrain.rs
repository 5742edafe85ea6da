//! Starting a run from a policy: an optional supervised fit of the policy before the first
//! iteration, and q_i that follow it.

use super::Cgps;
use crate::error::{CoreError, Result};
use crate::fit::{self, FitData, FitParams, FitReport};
use crate::problem::{Problem, Split};
use crate::trajopt::policy_distribution;

impl Cgps {
    /// Fits the policy to `data` before the first iteration, for example to a demonstration
    /// controller's actions on its own noisy rollouts. Iteration 0's trajectory optimization
    /// then already sees a policy, so the constraint acts from the start, and the first fit to
    /// the q_i warm-starts from it. Without this the first fit starts from random weights.
    ///
    /// Only before the first iteration's jobs: afterwards it is an `OutOfOrder` error and the
    /// run is unchanged. A failed fit also leaves the run unchanged.
    pub fn pretrain_policy(&mut self, data: &FitData, params: &FitParams) -> Result<FitReport> {
        if self.iteration != 0 || self.pending.is_some() || self.policy_fitted {
            return Err(CoreError::OutOfOrder {
                step: "pretrain_policy".into(),
                needs: "a run that has not started its first iteration".into(),
            });
        }
        let report = fit::fit_policy(&mut self.policy, data, params)?;
        self.policy_fitted = true;
        Ok(report)
    }
}

impl Cgps {
    /// Replaces every q_i by the distribution that follows the current policy on condition i
    /// ([`policy_distribution`]), so that q and π agree before the first iteration. For a run
    /// whose policy was just fitted to a demonstration ([`Self::pretrain_policy`]); only
    /// before the first iteration's jobs, and only once a policy has been fitted.
    pub fn follow_policy(&mut self, problem: &dyn Problem) -> Result<()> {
        if self.iteration != 0 || self.pending.is_some() || !self.policy_fitted {
            return Err(CoreError::OutOfOrder {
                step: "follow_policy".into(),
                needs: "a fitted policy and a run that has not started its first iteration".into(),
            });
        }
        if problem.num_conditions(Split::Train) != self.q.len() {
            return Err(CoreError::DimensionMismatch {
                what: "training conditions".into(),
                expected: self.q.len().to_string(),
                got: problem.num_conditions(Split::Train).to_string(),
            });
        }
        let params = &self.config.traj_opt;
        let q = (0..self.q.len())
            .map(|i| {
                let c = problem.condition(Split::Train, i);
                policy_distribution(c.dynamics, &self.policy, c.initial, self.horizon, params)
            })
            .collect::<Result<Vec<_>>>()?;
        self.q = q;
        Ok(())
    }
}
