//! The CGPS trajectory optimization iteration (Algorithm 2 of Section 3.1).
//!
//! | file | what it holds |
//! |---|---|
//! | [`params`] | [`TrajOptParams`] and the Laplace / Monte-Carlo choice |
//! | [`iteration`] | [`optimize_iteration`] (one Algorithm 2 iteration) and [`max_entropy_distribution`] |
//! | [`from_policy`] | [`policy_distribution`]: the q(τ) of a policy's own linearization along its rollout |
//! | [`q_expansion`] | Q_t from ℓ_t and V_{t+1}, shared by both passes |
//! | [`backward`] | the mean backward pass, Eq. 3–5, in perturbation coordinates |
//! | [`line_search`] | the line search on the Lagrangian with real-dynamics rollouts |
//! | [`covariance`] | the covariance pass: S_t forward, K_t (Eq. 7) and A_t (Eq. 8) backward |
//! | [`eq8`] | the closed-form solution of Eq. 8 |
//! | [`lagrangian`] | L(q), its parts, and the Eq. 6 derivatives |
//! | [`policy_terms`] | μπ_t, μπ_x,t and Σπ by Laplace or Monte Carlo |

pub mod backward;
pub mod covariance;
pub mod eq8;
pub mod from_policy;
pub mod iteration;
pub mod lagrangian;
pub mod line_search;
pub mod params;
pub mod policy_terms;
pub mod q_expansion;

pub use from_policy::policy_distribution;
pub use iteration::{
    TrajOptCounts, TrajOptReport, TrajOptTimings, max_entropy_distribution, optimize_iteration,
};
pub use lagrangian::{CovarianceGradients, LagrangianParts, gradients, lagrangian};
pub use params::{PolicyTermsMode, TrajOptParams};
pub use policy_terms::{MonteCarloDraws, PolicyTerms};
