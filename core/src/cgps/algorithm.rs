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
    /// Baseline: importance-sampled guided policy search (Levine & Koltun 2013). Guiding
    /// samples from each condition's initial trajectory distribution and on-policy samples
    /// form a pool; the policy minimizes the regularized importance-sampled cost Φ(θ), and a
    /// new policy is kept only if its sampled cost improves.
    Isgps,
    /// Baseline: adapted ISGPS. As ISGPS, with the guiding distributions re-optimized every
    /// iteration toward the current policy (iLQG on ℓ − log π_θ) and sampled again.
    IsgpsAdapted,
    /// Baseline: variational GPS (Levine & Koltun 2013). The E-step optimizes each q_i by
    /// maximum-entropy iLQG on ℓ − log π_θ; the M-step fits the policy, mean and covariance,
    /// by maximum likelihood on q's samples.
    Vgps,
}

impl Algorithm {
    /// Whether the method's jobs optimize q_i (by Algorithm 2) rather than only roll out.
    pub fn optimizes_trajectories(self) -> bool {
        matches!(
            self,
            Algorithm::Cgps | Algorithm::NoConstraint | Algorithm::IsgpsAdapted | Algorithm::Vgps
        )
    }

    /// The stable name used in configs, metrics and file names.
    pub fn name(self) -> &'static str {
        match self {
            Algorithm::Cgps => "cgps",
            Algorithm::NoConstraint => "no_constraint",
            Algorithm::CostWeightedRegression => "cost_weighted_regression",
            Algorithm::Dagger => "dagger",
            Algorithm::Isgps => "isgps",
            Algorithm::IsgpsAdapted => "isgps_adapted",
            Algorithm::Vgps => "vgps",
        }
    }
}
