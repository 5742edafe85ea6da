//! Variational guided policy search (Levine & Koltun, NIPS 2013), the paper's comparison for
//! an M-projection in place of CGPS's I-projection.
//!
//! - **E-step**, one job per condition: maximum-entropy iLQG on ℓ − log π_θ(u|x)
//!   ([`Objective::PolicyLikelihood`]), which maximizes the variational bound
//!   L(q, θ) = E_q[−ℓ + Σ_t log π_θ] + H(q) over linear-Gaussian q_i. There are no dual
//!   variables: the policy term has weight one.
//! - **M-step**, on the coordinator: maximum likelihood of the policy on q's samples,
//!   max_θ Σ_i E_{q_i}[Σ_t log π_θ(u_t|x_t)]. For q(u|x) = N(K x + k, A) this is
//!   E_x[½ (K x + k − μπ(x))ᵀ Σπ⁻¹ (K x + k − μπ(x))] + ½ tr(Σπ⁻¹ A) + ½ log|Σπ| per step: the
//!   mean is fitted to the targets K x + k with the metric Σπ⁻¹, and then Σπ (diagonal) is
//!   the mean squared residual plus the mean of A's diagonal, the covariance of the
//!   M-projection, which covers all of q's spread.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use super::Method;
use super::trajectory_set::{self, Weights};
use crate::cgps::job::{JobWork, Objective, TrajectoryResult};
use crate::cgps::state::RunState;
use crate::error::Result;
use crate::fit::{FitData, FitGroup};
use crate::policy::GaussianMlpPolicy;

/// Variational GPS.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct VariationalGps {
    /// The mean of diag(A_t) over the current training set's samples, for Σπ; set with the
    /// training set and used right after it, so never checkpointed.
    #[serde(skip)]
    mean_a_diag: Option<DVector<f64>>,
}

impl Method for VariationalGps {
    /// The E-step against the policy once one has been fitted; before the first fit (the
    /// initial M-step comes first), the cost alone.
    fn work(&self, run: &RunState, _i: usize) -> JobWork {
        let objective = match run.fitted_policy() {
            Some(policy) => Objective::PolicyLikelihood(Box::new(policy.clone())),
            None => Objective::Cost,
        };
        trajectory_set::optimize_work(run, objective)
    }

    /// q's samples with the targets K_t x + k_t, every group with the metric Σπ⁻¹ of the
    /// current policy.
    fn training_set(&mut self, run: &RunState, results: &[TrajectoryResult]) -> Result<FitData> {
        let mut data = trajectory_set::training_set(run, results, Weights::Uniform)?;
        let precision = DMatrix::from_diagonal(&run.policy.sigma_diag().map(|s| 1.0 / (s * s)));
        for group in &mut data.groups {
            *group = FitGroup { lambda: 1.0, a_inv: precision.clone() };
        }
        let m = run.action_dim;
        let mut sum = DVector::zeros(m);
        let mut count = 0usize;
        for r in results {
            for (t, xs) in r.samples.iter().enumerate() {
                sum += r.q.a_cov()[t].diagonal() * xs.ncols() as f64;
                count += xs.ncols();
            }
        }
        self.mean_a_diag = Some(sum / count.max(1) as f64);
        Ok(data)
    }

    /// Σπ_jj = mean over the samples of (K x + k − μπ(x))_j² + (A_t)_jj, floored at the
    /// policy's minimum σ.
    fn sigma(&self, policy: &GaussianMlpPolicy, data: &FitData) -> Option<DVector<f64>> {
        let a_diag = self.mean_a_diag.as_ref()?;
        let means = policy.mean_batch(data.states());
        let count = data.len() as f64;
        let floor = policy.min_std();
        Some(DVector::from_fn(data.action_dim(), |j, _| {
            let residual: f64 =
                (0..data.len()).map(|i| (data.targets()[(i, j)] - means[(i, j)]).powi(2)).sum();
            (residual / count + a_diag[j]).sqrt().max(floor)
        }))
    }
}
