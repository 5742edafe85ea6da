//! The supervised policy optimization of Section 3.2.
//!
//! | file | what it holds |
//! |---|---|
//! | `params.rs` | [`FitParams`], [`FitReport`] |
//! | `data.rs` | [`FitData`], [`FitGroup`]: samples, targets K_t x_ti + k_t, weights λ_t A_t⁻¹ |
//! | `mirror.rs` | the training set in the network's frame for a mirrored policy |
//! | `objective.rs` | the chunked weighted least-squares loss and gradient (rayon, deterministic) |
//! | `output.rs` | the output layer fused with the weighted residuals and their backward pass |
//! | `sigma.rs` | [`closed_form_sigma`], the optimal diagonal Σπ |
//!
//! [`fit_policy`] fits the mean by L-BFGS (argmin's `LBFGS` with a Moré–Thuente line search
//! on `Vec<f64>`; docs/perf/fit.md records why and how fast), then sets Σπ in closed form.

mod data;
mod mirror;
mod objective;
mod output;
mod params;
mod sigma;

use std::time::Instant;

use argmin::core::{Executor, State, TerminationReason, TerminationStatus};
use argmin::solver::linesearch::MoreThuenteLineSearch;
use argmin::solver::quasinewton::LBFGS;

pub use data::{FitData, FitGroup};
pub use params::{FitParams, FitReport};
pub use sigma::closed_form_sigma;

use crate::error::{CoreError, Result};
use crate::policy::GaussianMlpPolicy;
use crate::policy_linearization::PolicyLinearization;
use crate::rng::{StreamPurpose, stream};
use objective::{Borrowed, Objective};

/// Fits `policy` to `data` (see [`FitData`] for the objective) and returns what happened.
///
/// In order: optionally a fresh θ (`warm_start = false`), optionally the input normalization
/// refitted to the training states (μπ unchanged by it), L-BFGS on the mean, then the
/// closed-form Σπ. The policy is changed only if everything succeeds. The gradient is computed
/// in parallel on the current rayon pool with a bitwise-identical result for any thread count.
pub fn fit_policy(
    policy: &mut GaussianMlpPolicy,
    data: &FitData,
    params: &FitParams,
) -> Result<FitReport> {
    let start = Instant::now();
    params.validate()?;
    check_shapes(policy, data)?;
    let mut work = policy.clone();
    if !params.warm_start {
        let mut rng = stream(params.cold_start_seed, 0, 0, StreamPurpose::PolicyInit);
        work.reinitialize(&mut rng);
    }
    if params.refit_normalization {
        work.refit_normalization(&data.states)?;
    }
    let mirrored = in_network_frame(&work, data)?;
    let network = mirrored.as_ref().unwrap_or(data);
    let (lambdas, unweighted_fallback) = network.effective_lambdas();
    let objective = Objective::new(&work, network, &lambdas, params.l2);
    let theta0 = work.params().as_slice().to_vec();
    let (loss_before, _) = objective.evaluate(&theta0);
    if !loss_before.is_finite() {
        return Err(CoreError::NonFinite { what: "policy fit loss at the starting θ".into() });
    }

    let linesearch = MoreThuenteLineSearch::new();
    let solver = LBFGS::new(linesearch, params.lbfgs_memory)
        .with_tolerance_grad(params.tolerance)
        .map_err(solver_error)?;
    let (theta, iterations, termination, converged) = if params.max_iterations == 0 {
        (theta0, 0, "no iterations requested".to_string(), false)
    } else {
        let result = Executor::new(Borrowed(&objective), solver)
            .configure(|s| s.param(theta0.clone()).max_iters(params.max_iterations))
            .timer(false)
            .run()
            .map_err(solver_error)?;
        let state = result.state();
        let theta = state.get_best_param().cloned().unwrap_or(theta0);
        let (text, converged) = match state.get_termination_status() {
            TerminationStatus::Terminated(reason) => {
                (reason.text().to_string(), matches!(reason, TerminationReason::SolverConverged))
            }
            TerminationStatus::NotTerminated => ("not terminated".to_string(), false),
        };
        (theta, state.get_iter(), text, converged)
    };
    let (loss_after, _) = objective.evaluate(&theta);
    if !loss_after.is_finite() || theta.iter().any(|v| !v.is_finite()) {
        return Err(CoreError::NonFinite { what: "policy fit result θ".into() });
    }
    work.set_params_slice(&theta);
    let sigma = closed_form_sigma(data, work.min_std());
    work.set_sigma_diag(sigma)?;
    *policy = work;
    Ok(FitReport {
        loss_before,
        loss_after,
        iterations,
        converged,
        termination,
        evaluations: objective.evaluations(),
        samples: data.len(),
        unweighted_fallback,
        seconds: start.elapsed().as_secs_f64(),
    })
}

/// The objective L(θ) of `data` (see [`FitData`]) for `policy` as it is, with L2 weight `l2`:
/// the quantity [`FitReport::loss_after`] reports. For tests and diagnostics.
pub fn fit_loss(policy: &GaussianMlpPolicy, data: &FitData, l2: f64) -> Result<f64> {
    check_shapes(policy, data)?;
    let mirrored = in_network_frame(policy, data)?;
    let data = mirrored.as_ref().unwrap_or(data);
    let (lambdas, _) = data.effective_lambdas();
    let objective = Objective::new(policy, data, &lambdas, l2);
    Ok(objective.evaluate(policy.params().as_slice()).0)
}

/// The gradient ∂L/∂θ (layout of [`GaussianMlpPolicy::params`]) of [`fit_loss`].
pub fn fit_gradient(policy: &GaussianMlpPolicy, data: &FitData, l2: f64) -> Result<Vec<f64>> {
    check_shapes(policy, data)?;
    let mirrored = in_network_frame(policy, data)?;
    let data = mirrored.as_ref().unwrap_or(data);
    let (lambdas, _) = data.effective_lambdas();
    let objective = Objective::new(policy, data, &lambdas, l2);
    Ok(objective.evaluate(policy.params().as_slice()).1)
}

/// The data in the network's frame when the policy has a mirror (see `policy/mirror.rs`); the
/// objective and its gradient are then computed on it.
fn in_network_frame(policy: &GaussianMlpPolicy, data: &FitData) -> Result<Option<FitData>> {
    policy.mirror().map(|m| mirror::network_data(m, data)).transpose()
}

fn check_shapes(policy: &GaussianMlpPolicy, data: &FitData) -> Result<()> {
    let (n, m) = (policy.state_dim(), policy.action_dim());
    if data.state_dim() != n || data.action_dim() != m {
        return Err(CoreError::DimensionMismatch {
            what: "policy fit data (states x targets columns)".into(),
            expected: format!("{n} x {m}"),
            got: format!("{} x {}", data.state_dim(), data.action_dim()),
        });
    }
    Ok(())
}

fn solver_error(e: argmin::core::Error) -> CoreError {
    if crate::cancel::requested() {
        return CoreError::Cancelled;
    }
    CoreError::NoConvergence { solver: "policy fit L-BFGS".into(), reason: e.to_string() }
}
