//! Starting a run from a policy: an optional supervised fit of the policy before the first
//! iteration, and q_i that follow it.

use super::Cgps;
use crate::TrajectoryDistribution;
use crate::cgps::CgpsConfig;
use crate::error::{CoreError, Result};
use crate::fit::{self, FitData, FitParams, FitReport};
use crate::policy::GaussianMlpPolicy;
use crate::problem::{Problem, Split};
use crate::trajopt::{TrajOptParams, policy_distribution};

impl Cgps {
    /// Starts a run from a policy fitted to `data` instead of from given q_i: the same as
    /// [`Self::new`], [`Self::pretrain_policy`] and [`Self::follow_policy`] in turn, bit for
    /// bit, without computing initial q_i only to replace them. The q_i follow the fitted
    /// policy on each of `problem`'s training conditions for its horizon.
    pub fn from_fitted_policy(
        config: CgpsConfig,
        problem: &dyn Problem,
        policy_inputs: Vec<usize>,
        data: &FitData,
        params: &FitParams,
    ) -> Result<(Self, FitReport)> {
        config.validate()?;
        let (n, m, horizon) = (problem.state_dim(), problem.action_dim(), problem.horizon());
        let mut policy = super::fresh_policy(&config, n, m, policy_inputs)?;
        let report = fit::fit_policy(&mut policy, data, params)?;
        let q = follow(problem, &policy, horizon, &config.traj_opt)?;
        let horizon = super::check_initial(&q, n, m)?;
        let mut cgps = Self::assemble(config, q, n, m, horizon, policy)?;
        cgps.run.policy_fitted = true;
        Ok((cgps, report))
    }

    /// Fits the policy to `data` before the first iteration, for example to a demonstration
    /// controller's actions on its own noisy rollouts. Iteration 0's trajectory optimization
    /// then already sees a policy, so the constraint acts from the start, and the first fit to
    /// the q_i warm-starts from it. Without this the first fit starts from random weights.
    ///
    /// Only before the first iteration's jobs: afterwards it is an `OutOfOrder` error and the
    /// run is unchanged. A failed fit also leaves the run unchanged.
    pub fn pretrain_policy(&mut self, data: &FitData, params: &FitParams) -> Result<FitReport> {
        if self.run.iteration != 0 || self.pending.is_some() || self.run.policy_fitted {
            return Err(CoreError::OutOfOrder {
                step: "pretrain_policy".into(),
                needs: "a run that has not started its first iteration".into(),
            });
        }
        let report = fit::fit_policy(&mut self.run.policy, data, params)?;
        self.run.policy_fitted = true;
        Ok(report)
    }
}

impl Cgps {
    /// Replaces every q_i by the distribution that follows the current policy on condition i
    /// ([`policy_distribution`]), so that q and π agree before the first iteration. For a run
    /// whose policy was just fitted to a demonstration ([`Self::pretrain_policy`]); only
    /// before the first iteration's jobs, and only once a policy has been fitted.
    pub fn follow_policy(&mut self, problem: &dyn Problem) -> Result<()> {
        if self.run.iteration != 0 || self.pending.is_some() || !self.run.policy_fitted {
            return Err(CoreError::OutOfOrder {
                step: "follow_policy".into(),
                needs: "a fitted policy and a run that has not started its first iteration".into(),
            });
        }
        if problem.num_conditions(Split::Train) != self.run.q.len() {
            return Err(CoreError::DimensionMismatch {
                what: "training conditions".into(),
                expected: self.run.q.len().to_string(),
                got: problem.num_conditions(Split::Train).to_string(),
            });
        }
        self.run.q =
            follow(problem, &self.run.policy, self.run.horizon, &self.run.config.traj_opt)?;
        Ok(())
    }
}

/// The distribution that follows `policy` on each of `problem`'s training conditions.
fn follow(
    problem: &dyn Problem,
    policy: &GaussianMlpPolicy,
    horizon: usize,
    params: &TrajOptParams,
) -> Result<Vec<TrajectoryDistribution>> {
    (0..problem.num_conditions(Split::Train))
        .map(|i| {
            let c = problem.condition(Split::Train, i);
            policy_distribution(c.dynamics, policy, c.initial, horizon, params)
        })
        .collect()
}
