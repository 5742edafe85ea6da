//! The deterministic policy's rollouts and their cost: how every method's policy is judged.

use crate::error::Result;
use crate::policy_linearization::PolicyLinearization;
use crate::problem::{Problem, Split};
use crate::sampling;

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
            let total: f64 =
                xs.iter().zip(us).enumerate().map(|(t, (x, u))| c.cost.value(t, x, u)).sum();
            if total.is_finite() { total.min(FAILED_ROLLOUT_COST) } else { FAILED_ROLLOUT_COST }
        }
        Err(_) => FAILED_ROLLOUT_COST,
    }
}
