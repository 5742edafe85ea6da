//! # cgps-core
//!
//! Constrained guided policy search (Levine & Koltun, ICML 2014) as synchronous, pure math:
//! no networking, no async runtime, no physics engine.
//!
//! | module | what it holds |
//! |---|---|
//! | [`dynamics`], [`cost`], [`policy_linearization`], [`problem`] | the traits the algorithm is written against |
//! | [`likelihood_cost`] | ℓ − log π_θ, the cost of variational GPS's E-step |
//! | [`trajectory`], [`linear_dynamics`], [`quadratic_cost`] | the checked data types of Section 3.1 |
//! | [`linearize`] | finite-difference linearization of any [`Dynamics`] along a trajectory |
//! | [`linalg`] | allocation-free dense kernels: Cholesky, small products, Jacobi eigendecomposition |
//! | [`ilqg`] | unconstrained iLQG/DDP, used to initialize trajectories |
//! | [`trajopt`] | the CGPS trajectory optimization iteration (Algorithm 2) |
//! | [`sampling`] | samples of q(x_t): rollouts and Gaussian marginals |
//! | [`policy`] | the Gaussian MLP policy |
//! | [`fit`] | the supervised policy optimization of Section 3.2 |
//! | [`kl`] | KL estimates between the policy and q |
//! | [`duals`] | the dual variables λ and their update (Eq. 2) |
//! | [`schedule`] | the cost-scale schedule |
//! | [`cgps`] | Algorithm 1 as a state machine, and the in-process driver |
//! | [`rng`] | deterministic random streams |
//! | [`verdict`] | whether a trained policy solves its task, condition by condition |
//! | [`error`] | [`CoreError`] |

pub mod cancel;
pub mod cgps;
pub mod check;
pub mod cost;
pub mod duals;
pub mod dynamics;
pub mod error;
pub mod fit;
pub mod ilqg;
pub mod kl;
pub mod likelihood_cost;
pub mod linalg;
pub mod linear_dynamics;
pub mod linearize;
pub mod policy;
pub mod policy_linearization;
pub mod problem;
pub mod quadratic_cost;
pub mod rng;
pub mod sampling;
pub mod schedule;
pub mod trajectory;
pub mod trajopt;
pub mod verdict;

pub use cost::{Cost, CostDerivatives, ScaledCost, trajectory_cost};
pub use dynamics::Dynamics;
pub use error::{CoreError, Result};
pub use linear_dynamics::{LinearDynamics, LinearDynamicsParts};
pub use policy_linearization::{LinearGaussianPolicy, PolicyLinearization};
pub use problem::{Condition, Problem, Split};
pub use quadratic_cost::QuadraticCost;
pub use trajectory::{ExactSymmetry, InitialState, TrajectoryDistribution, TrajectoryParts};
