//! Rollouts on the real dynamics and their cost: the stochastic rollouts that rollout work
//! draws, and the deterministic policy's rollout by which every method's policy is judged.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::cost::trajectory_cost;
use crate::error::Result;
use crate::policy::GaussianMlpPolicy;
use crate::policy_linearization::PolicyLinearization;
use crate::problem::{Condition, Problem, Split};
use crate::rng::Rng;
use crate::sampling;
use crate::trajectory::TrajectoryDistribution;

/// The cost reported for a policy rollout that failed (the simulator diverged or produced
/// non-finite states): the "clamped to the maximum cost" of the paper's Figure 1. Finite, so
/// that records survive JSON round trips.
pub const FAILED_ROLLOUT_COST: f64 = 1e12;

/// Σ_t ℓ_t of the deterministic policy's rollout on one condition, or
/// [`FAILED_ROLLOUT_COST`] when the rollout fails or leaves the finite numbers.
pub fn policy_cost(
    problem: &dyn Problem,
    split: Split,
    i: usize,
    policy: &dyn PolicyLinearization,
) -> f64 {
    rollout_cost(problem, split, i, &policy_rollout(problem, split, i, policy))
}

/// The deterministic policy's rollout (μπ, noise removed) from condition `i`'s mean initial
/// state over the horizon: the states and actions.
pub fn policy_rollout(
    problem: &dyn Problem,
    split: Split,
    i: usize,
    policy: &dyn PolicyLinearization,
) -> Result<sampling::StatesAndActions> {
    let c = problem.condition(split, i);
    sampling::rollout(c.dynamics, c.initial.mean(), problem.horizon(), &mut |_, x| policy.mean(x))
}

/// [`policy_cost`] of a rollout already made with [`policy_rollout`].
pub fn rollout_cost(
    problem: &dyn Problem,
    split: Split,
    i: usize,
    rollout: &Result<sampling::StatesAndActions>,
) -> f64 {
    let c = problem.condition(split, i);
    match rollout {
        Ok((xs, us)) => {
            let total = trajectory_cost(c.cost, xs, us);
            if total.is_finite() { total.min(FAILED_ROLLOUT_COST) } else { FAILED_ROLLOUT_COST }
        }
        Err(_) => FAILED_ROLLOUT_COST,
    }
}

/// One rollout: T states, the T actions taken, and its total (unscaled) cost.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Rollout {
    /// x_0..x_{T−1}.
    pub states: Vec<DVector<f64>>,
    /// u_0..u_{T−1}, noise included.
    pub actions: Vec<DVector<f64>>,
    /// ℓ_t(x_t, u_t) of every step, t = 0..T−1 (unscaled).
    pub costs: Vec<f64>,
    /// Σ_t ℓ_t(x_t, u_t).
    pub cost: f64,
}

impl Rollout {
    /// The rollout of `states` and `actions` with their costs, if its total is finite.
    fn costed(
        cost: &dyn crate::cost::Cost,
        states: Vec<DVector<f64>>,
        actions: Vec<DVector<f64>>,
    ) -> Option<Self> {
        let costs: Vec<f64> = states
            .iter()
            .zip(&actions)
            .enumerate()
            .map(|(t, (x, u))| cost.value(t, x, u))
            .collect();
        // Summed in time order, as `trajectory_cost` does.
        let total: f64 = costs.iter().sum();
        total.is_finite().then_some(Self { states, actions, costs, cost: total })
    }
}

/// `count` rollouts of the stochastic policy u = μπ(x) + N(0, Σπ) on the real dynamics,
/// from x_0 ~ p(x_0). Rollouts whose simulation fails are dropped.
pub fn policy_rollouts(
    policy: &GaussianMlpPolicy,
    condition: Condition<'_>,
    horizon: usize,
    count: usize,
    rng: &mut Rng,
) -> Vec<Rollout> {
    let sigma = policy.sigma_diag().clone();
    let x0_factor = sampling::gaussian_factor(condition.initial.cov());
    (0..count)
        .filter_map(|_| {
            let x0 = condition.initial.mean()
                + &x0_factor * sampling::standard_normal(x0_factor.ncols(), rng);
            let mut controller = |_: usize, x: &DVector<f64>| {
                policy.mean(x) + sigma.component_mul(&sampling::standard_normal(sigma.len(), rng))
            };
            let (states, actions) =
                sampling::rollout(condition.dynamics, &x0, horizon, &mut controller).ok()?;
            Rollout::costed(condition.cost, states, actions)
        })
        .collect()
}

/// `count` rollouts of q's stochastic controller u = û + K(x − x̂) + N(0, A_t), from
/// x_0 ~ p(x_0). Rollouts whose simulation fails are dropped.
pub fn controller_rollouts(
    q: &TrajectoryDistribution,
    condition: Condition<'_>,
    count: usize,
    rng: &mut Rng,
) -> Vec<Rollout> {
    let x0_factor = sampling::gaussian_factor(condition.initial.cov());
    let a_factors: Vec<DMatrix<f64>> = q.a_cov().iter().map(sampling::gaussian_factor).collect();
    (0..count)
        .filter_map(|_| {
            let x0 = condition.initial.mean()
                + &x0_factor * sampling::standard_normal(x0_factor.ncols(), rng);
            let mut controller = |t: usize, x: &DVector<f64>| {
                q.action_mean(t, x)
                    + &a_factors[t] * sampling::standard_normal(a_factors[t].ncols(), rng)
            };
            let (states, actions) =
                sampling::rollout(condition.dynamics, &x0, q.horizon(), &mut controller).ok()?;
            Rollout::costed(condition.cost, states, actions)
        })
        .collect()
}
