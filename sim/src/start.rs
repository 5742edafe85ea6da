//! Starting a run on a task: line 1 of Algorithm 1 with the task's own choices, the library
//! call that every driver (the coordinator, tests, benches) starts a run with.
//!
//! The task decides how a run starts (`[task.init]`): from initial trajectory distributions
//! optimized by iLQG or tracking a demonstration, or from a policy fitted to the
//! demonstration first, with the q_i either optimized as above or following that policy. A
//! task in the stance frame (`[task] stance_frame`) also sets the policy's mirror.

use std::time::Instant;

use cgps_core::cgps::{Cgps, CgpsConfig};
use cgps_core::fit::{FitParams, FitReport};
use cgps_core::{Problem, Split};

use crate::demo;
use crate::error::Result;
use crate::init::InitialTrajectory;
use crate::task::Task;

/// What starting a run reports as it goes, for progress lines.
#[derive(Debug)]
pub enum StartEvent<'a> {
    /// Condition `condition`'s initial trajectory distribution is optimized.
    InitialTrajectory {
        /// The training condition.
        condition: usize,
        /// How many training conditions there are.
        of: usize,
        /// Its optimization.
        init: &'a InitialTrajectory,
        /// Wall-clock seconds it took.
        seconds: f64,
    },
    /// The policy is fitted to the demonstration.
    DemoFit {
        /// The fit's samples.
        samples: usize,
        /// The fit.
        report: &'a FitReport,
        /// The fitted policy's cost on each training condition.
        train_cost: &'a [f64],
        /// Whether the q_i follow the fitted policy.
        follow_policy: bool,
        /// Wall-clock seconds since the start began.
        seconds: f64,
    },
}

/// Starts a run of `config` on `task`: the run state at iteration 0, ready for its first jobs.
pub fn start_run(
    task: &Task,
    mut config: CgpsConfig,
    on_event: &(dyn Fn(StartEvent<'_>) + Sync),
) -> Result<Cgps> {
    let started = Instant::now();
    if let Some(mirror) = task.policy_mirror() {
        config.policy.mirror = Some(mirror);
    }
    let (n, m, inputs) = (task.state_dim(), task.action_dim(), task.policy_inputs());
    let initial_trajectories = || {
        let of = task.num_conditions(Split::Train);
        task.initial_trajectories(|condition, init, seconds| {
            on_event(StartEvent::InitialTrajectory { condition, of, init, seconds })
        })
    };
    let Some(p) = &task.spec().init.demo_policy else {
        return Ok(Cgps::new(config, initial_trajectories()?, n, m, inputs)?);
    };
    let data = demo::demo_policy_data(task, p)?;
    let params = FitParams { max_iterations: p.fit_iterations, ..config.fit.clone() };
    let (cgps, report) = if p.follow_policy {
        // The q_i follow the fitted policy, so the demonstration's tracked q_i are not needed.
        Cgps::from_fitted_policy(config, task, inputs, &data, &params)?
    } else {
        let mut cgps = Cgps::new(config, initial_trajectories()?, n, m, inputs)?;
        let report = cgps.pretrain_policy(&data, &params)?;
        (cgps, report)
    };
    let evaluation = cgps.evaluate(task)?;
    on_event(StartEvent::DemoFit {
        samples: data.len(),
        report: &report,
        train_cost: &evaluation.train_cost,
        follow_policy: p.follow_policy,
        seconds: started.elapsed().as_secs_f64(),
    });
    Ok(cgps)
}
