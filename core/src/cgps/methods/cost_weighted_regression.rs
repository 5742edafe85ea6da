//! The cost-weighted regression baseline (Section 4.1): no trajectory optimization; the
//! policy is fitted to its own on-policy rollouts, each weighted by exp(−cost/τ), and Σπ is
//! the weighted residual of the actions.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::Method;
use crate::cgps::job::{JobWork, RolloutWork, TrajectoryResult};
use crate::cgps::rollout::Rollout;
use crate::cgps::state::RunState;
use crate::check;
use crate::error::Result;
use crate::fit::{FitData, FitGroup};
use crate::policy::GaussianMlpPolicy;

/// Cost-weighted regression. Stateless beyond the run.
#[derive(Debug, Clone, Copy, Default, Serialize, Deserialize)]
pub struct CostWeightedRegression;

impl Method for CostWeightedRegression {
    /// Rollouts of the current policy, from the random initial one on: `cwr_rollouts` per
    /// iteration, split over the conditions.
    fn work(&self, run: &RunState, _i: usize) -> JobWork {
        let per_condition = run.config.baselines.cwr_rollouts.div_ceil(run.q.len());
        JobWork::Rollouts(RolloutWork { policy: Some(run.policy.clone()), count: per_condition })
    }

    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData> {
        let rollouts: Vec<_> = results.iter().map(|r| r.rollouts.clone()).collect();
        cwr_training_set(&rollouts, run.config.baselines.cwr_temperature)
    }

    fn sigma(&self, policy: &GaussianMlpPolicy, data: &FitData) -> Option<DVector<f64>> {
        Some(cwr_sigma(policy, data))
    }
}

/// The cost-weighted regression weights exp(−(c_r − c_min)/τ) with τ = temperature ·
/// (mean(c) − c_min); all 1 when the costs do not spread.
pub fn cwr_weights(costs: &[f64], temperature: f64) -> Vec<f64> {
    let min = costs.iter().copied().fold(f64::INFINITY, f64::min);
    let mean = costs.iter().sum::<f64>() / costs.len().max(1) as f64;
    let tau = temperature * (mean - min);
    if !(tau > 0.0 && tau.is_finite()) {
        return vec![1.0; costs.len()];
    }
    costs.iter().map(|c| (-(c - min) / tau).exp()).collect()
}

/// Cost-weighted regression's training set: every (x_t, u_t) of every rollout, the target
/// being the action taken, weighted by its rollout's [`cwr_weights`] (per condition) and an
/// identity metric.
pub fn cwr_training_set(
    rollouts_per_condition: &[Vec<Rollout>],
    temperature: f64,
) -> Result<FitData> {
    let mut rows: Vec<(&DVector<f64>, &DVector<f64>, usize)> = Vec::new();
    let mut groups = Vec::new();
    for rollouts in rollouts_per_condition {
        let costs: Vec<f64> = rollouts.iter().map(|r| r.cost).collect();
        for (r, w) in rollouts.iter().zip(cwr_weights(&costs, temperature)) {
            let m = r.actions.first().map(|u| u.len()).unwrap_or(0);
            groups.push(FitGroup { lambda: w, a_inv: DMatrix::identity(m, m) });
            rows.extend(r.states.iter().zip(&r.actions).map(|(x, u)| (x, u, groups.len() - 1)));
        }
    }
    build(rows, groups)
}

/// After the mean is fitted, Σπ for cost-weighted regression: the weighted mean squared
/// residual of the actions per dimension (the maximum-likelihood diagonal Gaussian), floored
/// by the policy's minimum σ.
pub fn cwr_sigma(policy: &GaussianMlpPolicy, data: &FitData) -> DVector<f64> {
    let means = policy.mean_batch(data.states());
    let m = data.action_dim();
    let mut num: DVector<f64> = DVector::zeros(m);
    let mut den = 0.0;
    for (i, &g) in data.group_of_sample().iter().enumerate() {
        let w = data.groups()[g].lambda;
        for j in 0..m {
            let r = data.targets()[(i, j)] - means[(i, j)];
            num[j] += w * r * r;
        }
        den += w;
    }
    let floor = policy.min_std();
    num.map(|v| if den > 0.0 { (v / den).sqrt().max(floor) } else { floor })
}

/// A training set of (state, target, group) rows.
pub(super) fn build(
    rows: Vec<(&DVector<f64>, &DVector<f64>, usize)>,
    groups: Vec<FitGroup>,
) -> Result<FitData> {
    let (n, m) = rows.first().map(|(x, u, _)| (x.len(), u.len())).unwrap_or((0, 0));
    let mut states = DMatrix::zeros(rows.len(), n);
    let mut targets = DMatrix::zeros(rows.len(), m);
    let mut group_of_sample = Vec::with_capacity(rows.len());
    for (i, (x, u, g)) in rows.into_iter().enumerate() {
        check::vector(|| format!("training state {i}"), x, n)?;
        check::vector(|| format!("training target {i}"), u, m)?;
        states.row_mut(i).tr_copy_from(x);
        targets.row_mut(i).tr_copy_from(u);
        group_of_sample.push(g);
    }
    FitData::new(states, targets, group_of_sample, groups)
}
