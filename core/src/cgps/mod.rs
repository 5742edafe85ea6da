//! Algorithm 1 (constrained guided policy search) as a state machine.
//!
//! | file | what it holds |
//! |---|---|
//! | [`algorithm`] | [`Algorithm`]: the name of a run's method in configs and on the wire |
//! | [`methods`] | one module per method: CGPS, its ablation, and the paper's baselines |
//! | [`config`] | [`CgpsConfig`], every parameter of a run |
//! | [`job`] | [`TrajectoryJob`] / [`TrajectoryResult`] and [`run_job`], a worker's compute |
//! | [`rollout`] | rollouts and their cost |
//! | [`state`] | [`Cgps`], the run state and its steps |
//! | [`record`] | [`IterationRecord`] and [`Evaluation`], what an iteration reports |
//! | [`driver`] | [`run_in_process`], the rayon driver |

pub mod algorithm;
pub mod config;
pub mod driver;
pub mod job;
pub mod methods;
pub mod record;
pub mod rollout;
pub mod state;

pub use algorithm::Algorithm;
pub use config::{BaselineParams, CgpsConfig};
pub use driver::{run_in_process, run_iteration};
pub use job::{
    JobTimings, JobWork, Objective, OptimizeWork, PolicyConstraint, RolloutWork, TrajectoryJob,
    TrajectoryResult, ValidJob, nominal_cost, run_job,
};
pub use record::{Evaluation, IterationRecord, IterationTimings};
pub use rollout::{FAILED_ROLLOUT_COST, Rollout, policy_cost, policy_rollout, rollout_cost};
pub use state::Cgps;
