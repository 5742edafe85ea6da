//! The algorithms a run can use, as one enum (never type checks).

use serde::{Deserialize, Serialize};

/// Which policy-search algorithm drives a run.
///
/// Every variant shares the same state machine ([`super::Cgps`]); they differ in what the
/// trajectory jobs optimize and how the policy's training set is weighted.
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
    /// Whether trajectory jobs see the policy terms and the duals are updated.
    pub fn constrained(self) -> bool {
        matches!(self, Algorithm::Cgps)
    }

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
