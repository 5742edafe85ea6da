//! The DAGGER baseline (Section 4.1): the oracle is each condition's initial trajectory
//! distribution; the policy's on-policy states are labelled with the oracle's action,
//! weighted by their probability under the oracle's state distribution, and aggregated over
//! iterations.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::Method;
use super::cost_weighted_regression::build;
use crate::cgps::job::{JobWork, RolloutWork, TrajectoryResult};
use crate::cgps::rollout::Rollout;
use crate::cgps::state::RunState;
use crate::check;
use crate::error::{CoreError, Result};
use crate::fit::{FitData, FitGroup};
use crate::trajectory::TrajectoryDistribution;

/// DAGGER, with its aggregated dataset.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct Dagger {
    /// Every labelled sample so far.
    data: Vec<DaggerSample>,
}

impl Method for Dagger {
    /// Rollouts of the current policy; before the first fit, of the oracle's own controller.
    fn work(&self, run: &RunState, _i: usize) -> JobWork {
        JobWork::Rollouts(RolloutWork {
            policy: run.fitted_policy().cloned(),
            count: run.config.baselines.dagger_rollouts,
        })
    }

    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData> {
        let ridge = run.config.baselines.dagger_state_ridge;
        for r in results {
            let labelled = dagger_label(&run.q[r.condition], r.condition, &r.rollouts, ridge)?;
            self.data.extend(labelled);
        }
        dagger_training_set(&self.data, &run.q)
    }
}

/// DAGGER's weight of a state: its probability density under q(x_t) relative to the density
/// at the mean, exp(−½ (x − x̂_t)ᵀ (S_t + εI)⁻¹ (x − x̂_t)).
pub fn dagger_weight(
    q: &TrajectoryDistribution,
    t: usize,
    x: &DVector<f64>,
    ridge: f64,
) -> Result<f64> {
    let n = q.state_dim();
    check::vector(|| format!("dagger state at t = {t}"), x, n)?;
    let s = &q.s_cov()[t] + DMatrix::identity(n, n) * ridge;
    let d = x - &q.x_hat()[t];
    let squared = match s.clone().cholesky() {
        Some(chol) => d.dot(&chol.solve(&d)),
        // S_t can grow by many orders of magnitude late in a long horizon (a q_i that follows
        // an unstable policy linearization), and the ridge is then lost to round-off; the same
        // quadratic form through S_t's eigenvalues, each floored at the ridge, is what the
        // ridge means.
        None => {
            let eigen = s.symmetric_eigen();
            if eigen.eigenvalues.iter().any(|v| !v.is_finite()) {
                return Err(CoreError::NotPositiveDefinite { what: "s_cov + ridge".into(), t });
            }
            let along = eigen.eigenvectors.transpose() * &d;
            along.iter().zip(eigen.eigenvalues.iter()).map(|(a, v)| a * a / v.max(ridge)).sum()
        }
    };
    Ok((-0.5 * squared).exp())
}

/// One labelled DAGGER sample: a visited state, the oracle's action there, its weight.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DaggerSample {
    /// The condition whose oracle labelled it.
    pub condition: usize,
    /// The time step.
    pub t: usize,
    /// The visited state.
    pub state: DVector<f64>,
    /// The oracle's mean action û_t + K_t (x − x̂_t).
    pub target: DVector<f64>,
    /// [`dagger_weight`].
    pub weight: f64,
}

/// Labels the states of `rollouts` with the oracle `q` of their condition.
pub fn dagger_label(
    q: &TrajectoryDistribution,
    condition: usize,
    rollouts: &[Rollout],
    ridge: f64,
) -> Result<Vec<DaggerSample>> {
    let mut out = Vec::new();
    for r in rollouts {
        for (t, x) in r.states.iter().enumerate() {
            out.push(DaggerSample {
                condition,
                t,
                state: x.clone(),
                target: q.action_mean(t, x),
                weight: dagger_weight(q, t, x, ridge)?,
            });
        }
    }
    Ok(out)
}

/// DAGGER's training set: the aggregated samples, each weighted by its probability under its
/// condition's trajectory distribution, with the oracle's metric A_t⁻¹.
pub fn dagger_training_set(
    samples: &[DaggerSample],
    oracles: &[TrajectoryDistribution],
) -> Result<FitData> {
    let mut a_inv: Vec<Vec<Option<DMatrix<f64>>>> =
        oracles.iter().map(|q| vec![None; q.horizon()]).collect();
    let mut rows = Vec::with_capacity(samples.len());
    let mut groups = Vec::with_capacity(samples.len());
    for s in samples {
        let q = oracles.get(s.condition).ok_or_else(|| CoreError::InvalidParameter {
            name: "dagger sample condition".into(),
            reason: format!("{} has no oracle", s.condition),
        })?;
        let slot = &mut a_inv[s.condition][s.t];
        if slot.is_none() {
            let inv = q.a_cov()[s.t].clone().cholesky().map(|c| c.inverse());
            *slot =
                Some(inv.ok_or(CoreError::NotPositiveDefinite {
                    what: "oracle a_cov".into(),
                    t: s.t,
                })?);
        }
        let metric = slot.clone().expect("filled just above");
        groups.push(FitGroup { lambda: s.weight, a_inv: metric });
        rows.push((&s.state, &s.target, groups.len() - 1));
    }
    build(rows, groups)
}
