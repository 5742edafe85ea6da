//! A rollout of the demonstration controller on one condition of a task.

use cgps_core::Split;
use nalgebra::DVector;

use crate::error::Result;
use crate::simbicon::Simbicon;
use crate::task::Task;

/// States x_0..x_{T−1} and actions u_0..u_{T−1} of a controller rollout.
#[derive(Debug, Clone)]
pub struct DemoRollout {
    /// The states (T of them).
    pub x: Vec<DVector<f64>>,
    /// The actions (T of them).
    pub u: Vec<DVector<f64>>,
    /// How many steps the controller took.
    pub steps: usize,
}

/// Rolls out the task's SIMBICON controller for `horizon` steps on condition `i` of `split`,
/// from the mean of p(x_1), on the condition's ground with no push: the demonstration is a
/// walk, and a pushed condition's initialization tracks that walk through the push (the
/// paper's "tracking a walking demonstration with DDP"), rather than whatever the controller
/// does when pushed.
pub fn demo_rollout(task: &Task, split: Split, i: usize, horizon: usize) -> Result<DemoRollout> {
    let dynamics = task.dynamics(split, i)?.without_push();
    let mut controller =
        Simbicon::new(task.spec().demo.clone(), task.model().clone(), dynamics.terrain().clone())?;
    let mut x = vec![task.initial(split, i)?.mean().clone()];
    let mut u = Vec::with_capacity(horizon);
    for t in 0..horizon {
        cgps_core::cancel::check()?;
        let ut = controller.action(&x[t]);
        if t + 1 < horizon {
            let next = dynamics.try_step(t, &x[t], &ut)?;
            x.push(next);
        }
        u.push(ut);
    }
    Ok(DemoRollout { x, u, steps: controller.steps() })
}
