//! The algorithms a run can name in its config. The name is all this enum is: each method's
//! behaviour lives in its own module under [`super::methods`].

use serde::{Deserialize, Serialize};

/// Which policy-search algorithm drives a run.
///
/// Every variant runs in the same state machine ([`super::Cgps`]), which hands the per-method
/// steps (the jobs an iteration sends, the training set, Σπ, whether the duals rise) to the
/// variant's module in [`super::methods`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Algorithm {
    /// Constrained guided policy search (Algorithm 1): trajectories optimized against the
    /// Lagrangian with the policy KL terms, the policy fitted with weights λ_t A_t⁻¹, and the
    /// duals raised by Eq. 2.
    #[default]
    Cgps,
    /// Ablation: λ held at 0. Trajectories are optimized without the policy constraint and the
    /// policy is fitted to them by behaviour cloning (weights A_t⁻¹).
    NoConstraint,
    /// Baseline: cost-weighted regression. The policy is fitted to its own on-policy rollouts,
    /// each weighted by exp(−cost/τ); no trajectory optimization.
    CostWeightedRegression,
    /// Baseline: DAGGER. The oracle is each condition's initial trajectory distribution; the
    /// policy's on-policy states are labelled with the oracle's action, weighted by their
    /// probability under the trajectory distribution, and aggregated over iterations.
    Dagger,
}

impl Algorithm {
    /// Whether trajectory jobs run Algorithm 2 (CGPS and its ablation) rather than rollouts.
    pub fn optimizes_trajectories(self) -> bool {
        matches!(self, Algorithm::Cgps | Algorithm::NoConstraint)
    }

    /// The stable name used in configs, metrics and file names.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Cgps => "cgps",
            Algorithm::NoConstraint => "no_constraint",
            Algorithm::CostWeightedRegression => "cost_weighted_regression",
            Algorithm::Dagger => "dagger",
        }
    }
}
