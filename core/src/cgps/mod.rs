//! Algorithm 1 (constrained guided policy search) as a state machine.
//!
//! | file | what it holds |
//! |---|---|
//! | [`algorithm`] | [`Algorithm`]: CGPS and its ablations and baselines |
//! | [`baselines`] | cost-weighted regression and DAGGER (the paper's baselines) |
//! | [`config`] | [`CgpsConfig`], every parameter of a run |
//! | [`job`] | [`TrajectoryJob`] / [`TrajectoryResult`] and [`run_job`], a worker's compute |
//! | [`state`] | [`Cgps`], the run state and its steps |
//! | [`record`] | [`IterationRecord`] and [`Evaluation`], what an iteration reports |
//! | [`driver`] | [`run_in_process`], the rayon driver |

pub mod algorithm;
pub mod baselines;
pub mod config;
pub mod driver;
pub mod job;
pub mod record;
pub mod rollout;
pub mod state;
pub mod tube;

pub use algorithm::Algorithm;
pub use config::CgpsConfig;
pub use driver::{run_in_process, run_iteration};
pub use job::{JobTimings, TrajectoryJob, TrajectoryResult, nominal_cost, run_job};
pub use record::{Evaluation, IterationRecord, IterationTimings};
pub use rollout::{FAILED_ROLLOUT_COST, policy_cost, policy_rollout, rollout_cost};
pub use state::Cgps;
