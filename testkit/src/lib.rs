//! What the cgps tests share, so that each is written once: closed-form reference solutions,
//! analytic test systems and tasks, valid trajectory distributions to start from, and helpers
//! for real `cgps` processes. A dev-dependency only: no library crate depends on it.
//!
//! | module | what it holds |
//! |---|---|
//! | [`reference`] | the finite-horizon LQR Riccati recursion, closed-loop covariance propagation, a trajectory's cost |
//! | [`systems`] | pendulum, coupled nonlinear, linear, stiff and failing dynamics |
//! | [`costs`] | a quadratic cost with cross term and targets, the pendulum swing-up cost |
//! | [`random`] | seeded pseudo-random matrices, SPD matrices and linear systems |
//! | [`trajectories`] | valid q(τ): around an open-loop rollout, or of any size with every entry set |
//! | [`point_mass`] | the 2-D point-mass task of the CGPS tests and the iteration benchmark |
//! | [`procs`] | the `cgps` binary, free loopback ports, children killed on drop, HTTP GET |
//! | [`services`] | `cgps coordinator` / `cgps worker` processes and `cgps` runs to the end |
//! | [`assert_err!`] | asserts that a result is an error of a given pattern |

pub mod costs;
mod macros;
pub mod point_mass;
pub mod procs;
pub mod random;
pub mod reference;
pub mod services;
pub mod systems;
pub mod trajectories;
