//! An optional supervised fit of the policy before the first iteration.

use super::Cgps;
use crate::error::{CoreError, Result};
use crate::fit::{self, FitData, FitParams, FitReport};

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
