//! One iteration of Algorithm 2 ([`optimize_iteration`]) and the λ = 0 distribution around a
//! given nominal ([`max_entropy_distribution`]).

use std::time::Instant;

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::cost::Cost;
use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::linearize::{check_trajectory, expand_cost, linearize};
use crate::policy_linearization::PolicyLinearization;
use crate::rng::Rng;
use crate::trajectory::{InitialState, TrajectoryDistribution, TrajectoryParts};

use super::backward::{MeanPass, MeanPassWorkspace, PolicyPull, mean_pass};
use super::covariance::{CovarianceInput, covariance_pass};
use super::lagrangian::{CovarianceFactors, LagrangianParts, lagrangian_with};
use super::line_search::{Merit, line_search};
use super::params::{PolicyTermsMode, TrajOptParams};
use super::policy_terms::{MonteCarloDraws, PolicySource};

/// Wall-clock seconds spent in each phase of one iteration.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct TrajOptTimings {
    /// Both linearizations (dynamics, cost and policy terms) and the Lagrangians, seconds.
    pub linearization: f64,
    /// The finite-difference (or analytic) dynamics part of `linearization`, seconds.
    pub dynamics_linearization: f64,
    /// The policy terms μπ_t, μπ_x,t evaluated along a nominal, outside the line search,
    /// seconds (part of `linearization`).
    pub policy_terms: f64,
    /// The mean backward pass, including Levenberg–Marquardt retries, seconds.
    pub mean_pass: f64,
    /// The line search: rollouts and their merits, seconds.
    pub line_search: f64,
    /// The merits of the line search's candidates (cost, policy terms and KL along each
    /// rollout), seconds (part of `line_search`).
    pub line_search_merit: f64,
    /// The covariance pass, seconds.
    pub covariance_pass: f64,
}

/// How many times the work behind each of [`TrajOptTimings`] ran in one iteration.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct TrajOptCounts {
    /// Dynamics linearizations along a whole nominal: 1, or 2 when the line search moved it.
    pub linearizations: usize,
    /// Mean backward passes, counting those stopped by an H that was not positive definite.
    pub mean_passes: usize,
    /// Physics steps of the line-search rollouts (a failed or rejected rollout counts those it
    /// ran).
    pub line_search_rollout_steps: usize,
    /// Line-search candidates rejected before the end of their rollout (see
    /// [`super::line_search::line_search`]).
    pub line_search_rejected_early: usize,
    /// Evaluations of the policy terms along a whole nominal, the line search's included.
    pub policy_evaluations: usize,
}

/// What one iteration did.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajOptReport {
    /// L(q) before the iteration (at the old nominal).
    pub lagrangian_before: LagrangianParts,
    /// L(q) after the iteration (at the new nominal, with the new K_t, A_t, S_t).
    pub lagrangian_after: LagrangianParts,
    /// The accepted line-search step α (0 when no step improved the merit).
    pub alpha: f64,
    /// How many line-search rollouts were tried.
    pub line_search_trials: usize,
    /// The line-search merit before and after the mean update.
    pub merit_before: f64,
    /// See `merit_before`.
    pub merit_after: f64,
    /// The Levenberg–Marquardt ν the mean pass finally used (0 when none was needed).
    pub mean_pass_damping: f64,
    /// Whole covariance passes run.
    pub covariance_outer_iterations: usize,
    /// The most K/A iterations any time step used in the last covariance pass.
    pub covariance_max_inner_iterations: usize,
    /// The max-abs change of S_t and A_t in the last covariance pass.
    pub covariance_last_change: f64,
    /// Seconds per phase.
    pub timings: TrajOptTimings,
    /// How often each phase ran.
    pub counts: TrajOptCounts,
}

/// One iteration of Algorithm 2 on q: linearize at q's nominal, mean backward pass with the
/// λ_t A_t⁻¹ policy terms (Eq. 3–5), line search on the Lagrangian with rollouts on the real
/// dynamics, relinearization at the new nominal, covariance pass (Eq. 6–8).
///
/// `policy == None` is the unconstrained maximum-entropy problem (λ is then ignored and may be
/// empty); otherwise `lambda` has T finite entries ≥ 0. `rng` is used only for Monte-Carlo
/// policy terms.
pub fn optimize_iteration(
    q: &TrajectoryDistribution,
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    policy: Option<&dyn PolicyLinearization>,
    lambda: &[f64],
    params: &TrajOptParams,
    rng: &mut Rng,
) -> Result<(TrajectoryDistribution, TrajOptReport)> {
    params.validate()?;
    let (n, m, horizon) = (q.state_dim(), q.action_dim(), q.horizon());
    check_dims(n, m, dynamics, cost)?;
    if let Some(p) = policy {
        check_policy(p, n, m, lambda, horizon)?;
    }
    let mut timings = TrajOptTimings::default();
    let mut counts = TrajOptCounts { linearizations: 1, ..TrajOptCounts::default() };
    let clock = Instant::now();
    let noise = DMatrix::identity(n, n) * params.noise_variance;
    let lin = linearize(dynamics, q.x_hat(), q.u_hat(), &params.fd, &noise)?;
    timings.dynamics_linearization += clock.elapsed().as_secs_f64();
    let quad = expand_cost(cost, q.x_hat(), q.u_hat())?;
    let draws = match params.policy_terms {
        PolicyTermsMode::MonteCarlo { samples } if policy.is_some() => {
            Some(MonteCarloDraws::new(n, horizon, samples, rng))
        }
        _ => None,
    };
    let source = policy.map(|p| PolicySource {
        policy: p,
        draws: draws.as_ref(),
        sigma_floor: params.sigma_floor,
    });
    let policy_clock = Instant::now();
    let terms = source.as_ref().map(|s| s.evaluate(q.x_hat(), q.s_cov())).transpose()?;
    counts.policy_evaluations += usize::from(terms.is_some());
    timings.policy_terms += policy_clock.elapsed().as_secs_f64();
    let factors = CovarianceFactors::new(q.a_cov())?;
    let lagrangian_before = lagrangian_with(q, &quad, terms.as_ref(), lambda, &factors);
    timings.linearization += clock.elapsed().as_secs_f64();

    let pull = terms.as_ref().map(|t| PolicyPull {
        lambda,
        a_inv: &factors.a_inv,
        mu: &t.mu,
        mu_x: &t.mu_x,
    });
    let merit = Merit { cost, q, factors: &factors, policy: source.map(|s| (s, lambda)) };
    // When no α improves the Lagrangian, the local model's step is too long or its feedback
    // too stiff: the mean pass is retried with a growing Levenberg–Marquardt ν, as iLQG does.
    let mut retry_damping = 1e-3 * mean_control_curvature(&quad);
    let (mut damping_start, mut retries, mut trials) = (0.0, 0, 0);
    let (pass, mean_pass_damping, mut step) = loop {
        let clock = Instant::now();
        let (pass, damping, passes) =
            regularized_mean_pass(&lin, &quad, q, pull.as_ref(), params, damping_start)?;
        timings.mean_pass += clock.elapsed().as_secs_f64();
        counts.mean_passes += passes;
        let clock = Instant::now();
        let step = line_search(dynamics, &merit, &pass, &params.alphas, terms.as_ref())?;
        timings.line_search += clock.elapsed().as_secs_f64();
        timings.line_search_merit += step.merit_seconds;
        counts.line_search_rollout_steps += step.rollout_steps;
        counts.line_search_rejected_early += step.rejected_early;
        counts.policy_evaluations += step.policy_evaluations;
        trials += step.trials;
        retry_damping = retry_damping.max(10.0 * damping);
        let exhausted = retries == params.line_search_retries
            || !(retry_damping > 0.0 && retry_damping <= params.damping_max);
        if step.alpha > 0.0 || exhausted {
            break (pass, damping, step);
        }
        damping_start = retry_damping;
        retry_damping *= 10.0;
        retries += 1;
    };
    step.trials = trials;

    let clock = Instant::now();
    let moved = step.alpha > 0.0;
    let (lin, quad, terms) = if moved {
        let lin = linearize(dynamics, &step.x, &step.u, &params.fd, &noise)?;
        timings.dynamics_linearization += clock.elapsed().as_secs_f64();
        counts.linearizations += 1;
        let quad = expand_cost(cost, &step.x, &step.u)?;
        let policy_clock = Instant::now();
        let terms = source.as_ref().map(|s| s.evaluate(&step.x, q.s_cov())).transpose()?;
        counts.policy_evaluations += usize::from(terms.is_some());
        timings.policy_terms += policy_clock.elapsed().as_secs_f64();
        (lin, quad, terms)
    } else {
        (lin, quad, terms)
    };
    timings.linearization += clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let input = CovarianceInput {
        lin: &lin,
        quad: &quad,
        u_hat: &step.u,
        initial_cov: q.initial().cov(),
        policy: terms.as_ref().map(|t| (t, lambda)),
    };
    let cov = covariance_pass(&input, pass.big_k, q.a_cov().to_vec(), params)?;
    timings.covariance_pass = clock.elapsed().as_secs_f64();

    let clock = Instant::now();
    let q_new = TrajectoryDistribution::new(TrajectoryParts {
        x_hat: step.x,
        u_hat: step.u,
        big_k: cov.big_k,
        a_cov: cov.a_cov,
        s_cov: cov.s_cov,
        initial: q.initial().clone(),
    })?;
    // Monte-Carlo terms depend on S_t, so the reported L uses the terms at the new S_t.
    let policy_clock = Instant::now();
    let terms_after = match (&source, &draws) {
        (Some(s), Some(_)) => {
            counts.policy_evaluations += 1;
            Some(s.evaluate(q_new.x_hat(), q_new.s_cov())?)
        }
        _ => terms,
    };
    timings.policy_terms += policy_clock.elapsed().as_secs_f64();
    let factors_after = CovarianceFactors::new(q_new.a_cov())?;
    let lagrangian_after =
        lagrangian_with(&q_new, &quad, terms_after.as_ref(), lambda, &factors_after);
    timings.linearization += clock.elapsed().as_secs_f64();

    let report = TrajOptReport {
        lagrangian_before,
        lagrangian_after,
        alpha: step.alpha,
        line_search_trials: step.trials,
        merit_before: step.merit_before,
        merit_after: step.merit_after,
        mean_pass_damping,
        covariance_outer_iterations: cov.outer_iterations,
        covariance_max_inner_iterations: cov.max_inner_iterations,
        covariance_last_change: cov.last_change,
        timings,
        counts,
    };
    Ok((q_new, report))
}

/// The λ = 0 (maximum-entropy) distribution around the nominal (x, u): the DDP gains
/// K_t = −Q_uu⁻¹ Q_ux, A_t = Q_uu,t⁻¹, and S_t propagated forward from the initial
/// covariance. Turns an iLQG solution or a tracked demonstration into q(τ).
pub fn max_entropy_distribution(
    dynamics: &dyn Dynamics,
    cost: &dyn Cost,
    initial: &InitialState,
    x: &[DVector<f64>],
    u: &[DVector<f64>],
    params: &TrajOptParams,
) -> Result<TrajectoryDistribution> {
    params.validate()?;
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    check_dims(n, m, dynamics, cost)?;
    check_trajectory(x, u, n, m)?;
    if initial.mean().len() != n {
        return Err(CoreError::DimensionMismatch {
            what: "initial state".into(),
            expected: n.to_string(),
            got: initial.mean().len().to_string(),
        });
    }
    let noise = DMatrix::identity(n, n) * params.noise_variance;
    let lin = linearize(dynamics, x, u, &params.fd, &noise)?;
    let quad = expand_cost(cost, x, u)?;
    let input = CovarianceInput {
        lin: &lin,
        quad: &quad,
        u_hat: u,
        initial_cov: initial.cov(),
        policy: None,
    };
    let horizon = x.len();
    let cov = covariance_pass(
        &input,
        vec![DMatrix::zeros(m, n); horizon],
        vec![DMatrix::identity(m, m); horizon],
        params,
    )?;
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat: x.to_vec(),
        u_hat: u.to_vec(),
        big_k: cov.big_k,
        a_cov: cov.a_cov,
        s_cov: cov.s_cov,
        initial: initial.clone(),
    })
}

/// The mean pass with the damping ν = `damping_start`, grown along
/// [`TrajOptParams::next_damping`]'s schedule until H + νI is positive definite; with the
/// number of passes run.
fn regularized_mean_pass(
    lin: &crate::linear_dynamics::LinearDynamics,
    quad: &crate::quadratic_cost::QuadraticCost,
    q: &TrajectoryDistribution,
    pull: Option<&PolicyPull<'_>>,
    params: &TrajOptParams,
    damping_start: f64,
) -> Result<(MeanPass, f64, usize)> {
    let mut ws = MeanPassWorkspace::new(q.state_dim(), q.action_dim());
    let mut damping = damping_start;
    let mut passes = 0;
    loop {
        passes += 1;
        match mean_pass(lin, quad, q.x_hat(), q.u_hat(), pull, damping, &mut ws) {
            Ok(pass) => return Ok((pass, damping, passes)),
            Err(failure) => {
                damping = params
                    .next_damping(damping)
                    .ok_or(CoreError::IndefiniteQuu { t: failure.t, mu_max: params.damping_max })?;
            }
        }
    }
}

/// The mean of the diagonal of ℓ_uu over every time step: the scale of the retry ν.
fn mean_control_curvature(quad: &crate::quadratic_cost::QuadraticCost) -> f64 {
    let terms = quad.terms();
    let (sum, count) = terms.iter().fold((0.0, 0usize), |(s, c), d| {
        (s + d.l_uu.diagonal().iter().map(|v| v.abs()).sum::<f64>(), c + d.l_uu.nrows())
    });
    if count == 0 { 0.0 } else { sum / count as f64 }
}

fn check_dims(n: usize, m: usize, dynamics: &dyn Dynamics, cost: &dyn Cost) -> Result<()> {
    for (what, (n2, m2)) in [
        ("dynamics", (dynamics.state_dim(), dynamics.action_dim())),
        ("cost", (cost.state_dim(), cost.action_dim())),
    ] {
        if (n2, m2) != (n, m) {
            return Err(CoreError::DimensionMismatch {
                what: format!("{what} vs trajectory distribution"),
                expected: format!("n = {n}, m = {m}"),
                got: format!("n = {n2}, m = {m2}"),
            });
        }
    }
    Ok(())
}

fn check_policy(
    policy: &dyn PolicyLinearization,
    n: usize,
    m: usize,
    lambda: &[f64],
    horizon: usize,
) -> Result<()> {
    if (policy.state_dim(), policy.action_dim()) != (n, m) {
        return Err(CoreError::DimensionMismatch {
            what: "policy vs trajectory distribution".into(),
            expected: format!("n = {n}, m = {m}"),
            got: format!("n = {}, m = {}", policy.state_dim(), policy.action_dim()),
        });
    }
    crate::check::count("lambda", lambda, horizon)?;
    for (t, &l) in lambda.iter().enumerate() {
        crate::check::non_negative(|| format!("lambda[{t}]"), l)?;
    }
    Ok(())
}
