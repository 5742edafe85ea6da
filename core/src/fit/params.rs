//! The options and the report of the supervised policy fit.

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// Options of [`fit_policy`](super::fit_policy).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FitParams {
    /// The most L-BFGS iterations per fit. Default 100.
    pub max_iterations: u64,
    /// Stop when the Euclidean norm of the gradient of the per-sample objective (the weighted
    /// squared error divided by N, plus the L2 term) falls below this. 0 disables the test.
    /// Default 1e-6.
    pub tolerance: f64,
    /// L2 regularization ½·l2·‖W‖² on every weight matrix (biases are not penalized), added to
    /// the per-sample objective. Default 1e-6.
    pub l2: f64,
    /// The number of (s, y) pairs L-BFGS keeps. Default 10.
    pub lbfgs_memory: usize,
    /// Start from the policy's current θ (true, the default) or from a fresh draw made with
    /// [`Self::cold_start_seed`].
    pub warm_start: bool,
    /// Before fitting, set the input normalization to the mean and std of the training states
    /// (the function μπ is preserved exactly, see
    /// [`GaussianMlpPolicy::refit_normalization`](crate::policy::GaussianMlpPolicy::refit_normalization)).
    /// Default true.
    pub refit_normalization: bool,
    /// The seed of the fresh θ when `warm_start` is false. Default 0.
    pub cold_start_seed: u64,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            tolerance: 1e-6,
            l2: 1e-6,
            lbfgs_memory: 10,
            warm_start: true,
            refit_normalization: true,
            cold_start_seed: 0,
        }
    }
}

impl FitParams {
    /// Checks: `tolerance` and `l2` finite and ≥ 0, `lbfgs_memory` ≥ 1.
    pub fn validate(&self) -> Result<()> {
        let nonneg = |name: &str, v: f64| {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(CoreError::InvalidParameter {
                    name: name.into(),
                    reason: format!("{v} is not finite and >= 0"),
                })
            }
        };
        nonneg("fit.tolerance", self.tolerance)?;
        nonneg("fit.l2", self.l2)?;
        if self.lbfgs_memory == 0 {
            return Err(CoreError::InvalidParameter {
                name: "fit.lbfgs_memory".into(),
                reason: "must be at least 1".into(),
            });
        }
        Ok(())
    }
}

/// What one fit did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitReport {
    /// The objective (per sample, with the L2 term) at the starting θ.
    pub loss_before: f64,
    /// The objective at the returned θ.
    pub loss_after: f64,
    /// L-BFGS iterations run.
    pub iterations: u64,
    /// Whether L-BFGS stopped on a tolerance rather than the iteration limit or an error.
    pub converged: bool,
    /// Why L-BFGS stopped, in words.
    pub termination: String,
    /// Objective evaluations (each a forward and a backward pass over every sample).
    pub evaluations: u64,
    /// N, the samples fitted.
    pub samples: usize,
    /// True when every λ_g was 0, so the fit used λ_g = 1 (see [`FitData`](super::FitData)).
    pub unweighted_fallback: bool,
    /// Wall time of the whole fit, seconds.
    pub seconds: f64,
}
