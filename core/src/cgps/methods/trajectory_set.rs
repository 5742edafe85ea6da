//! What CGPS and its unconstrained ablation share: jobs that run Algorithm 2, and the policy's
//! training set made of q_i's samples (Section 3.2).

use nalgebra::{DMatrix, DVector};

use super::tube;
use crate::cgps::job::{JobWork, Objective, OptimizeWork, TrajectoryResult};
use crate::cgps::state::RunState;
use crate::error::{CoreError, Result};
use crate::fit::{FitData, FitGroup};

/// How the (condition, t) groups of the training set are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Weights {
    /// λ_t divided by the mean λ over every condition and step: the minimizer is that of the
    /// weights λ_t A_t⁻¹, and the fit's tolerances then do not depend on the duals' magnitude.
    Duals,
    /// Every group weighs A_t⁻¹ (behaviour cloning).
    Uniform,
}

/// Algorithm 2 for this iteration, with the run's parameters, against `objective`.
pub(crate) fn optimize_work(run: &RunState, objective: Objective) -> JobWork {
    let config = &run.config;
    JobWork::Optimize(OptimizeWork {
        objective,
        cost_scale: run.cost_scale(),
        iterations: config.inner_iterations,
        samples: config.samples_per_condition,
        sample_source: config.sample_source,
        traj_opt: config.traj_opt.clone(),
        rollouts: Vec::new(),
    })
}

/// Keeps every result's samples to q's tube when the run has one (`[cgps.tube]`).
pub(crate) fn keep_in_tube(run: &RunState, results: &mut [TrajectoryResult]) -> Result<()> {
    if let Some(params) = &run.config.tube {
        for r in results {
            r.samples = tube::in_tube(&r.q, &r.samples, run.config.sample_source, params)?.0;
        }
    }
    Ok(())
}

/// The training set: each (condition, t) is one group of samples x_ti with targets
/// K_t x_ti + k_t and metric A_t⁻¹, weighted by `weights`.
pub(crate) fn training_set(
    run: &RunState,
    results: &[TrajectoryResult],
    weights: Weights,
) -> Result<FitData> {
    let mean_lambda = run.duals.stats().mean;
    let (n, m) = (run.state_dim, run.action_dim);
    let total: usize =
        results.iter().map(|r| r.samples.iter().map(DMatrix::ncols).sum::<usize>()).sum();
    let mut states = DMatrix::zeros(total, n);
    let mut targets = DMatrix::zeros(total, m);
    let mut group_of_sample = Vec::with_capacity(total);
    let mut groups = Vec::with_capacity(results.len() * run.horizon);
    let mut row = 0;
    // One sample at a time through `action_mean`, as a vector: the targets are then the
    // same bits as for samples held one vector each.
    let mut x = DVector::zeros(n);
    for r in results {
        let lambda = run.duals.lambda(r.condition);
        for (t, xs) in r.samples.iter().enumerate() {
            let a_inv =
                r.q.a_cov()[t].clone().cholesky().map(|c| c.inverse()).ok_or_else(|| {
                    CoreError::NotPositiveDefinite { what: format!("q[{}].a_cov", r.condition), t }
                })?;
            let weight = match weights {
                Weights::Duals if mean_lambda > 0.0 => lambda[t] / mean_lambda,
                _ => 1.0,
            };
            groups.push(FitGroup { lambda: weight, a_inv });
            for x_j in xs.column_iter() {
                x.copy_from(&x_j);
                states.row_mut(row).tr_copy_from(&x);
                targets.row_mut(row).tr_copy_from(&r.q.action_mean(t, &x));
                group_of_sample.push(groups.len() - 1);
                row += 1;
            }
        }
    }
    FitData::new(states, targets, group_of_sample, groups)
}
