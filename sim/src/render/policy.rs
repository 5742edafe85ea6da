//! A policy's renders on a task: its mean rollout (noise removed) from every condition's mean
//! initial state, drawn as one filmstrip still and one animation per split, a row per
//! condition with its name, cost, speed and push. `cgps render` writes them to files; the
//! coordinator's dashboard serves them.

use cgps_core::cgps::{policy_rollout, rollout_cost};
use cgps_core::policy::GaussianMlpPolicy;
use cgps_core::{Problem, Split};
use nalgebra::DVector;

use crate::error::Result;
use crate::task::Task;

use super::animation::filmstrip_animated;
use super::filmstrip::filmstrip;
use super::options::RenderOptions;
use super::strip::Strip;

/// One split's renders.
#[derive(Debug, Clone)]
pub struct SplitRender {
    /// Training or held-out conditions.
    pub split: Split,
    /// The filmstrip still (SVG).
    pub still: String,
    /// The animation (SVG with SMIL key frames).
    pub animated: String,
}

/// One condition's rollout and what its row says.
struct Drawn {
    name: String,
    states: Vec<DVector<f64>>,
    cost: f64,
    warning: Option<String>,
}

/// The renders of `policy` on every split of `task` that has conditions, training first. A
/// condition whose rollout fails is drawn at its initial state, marked "rollout failed".
/// Blocking (simulates every rollout).
pub fn render_policy(task: &Task, policy: &GaussianMlpPolicy) -> Result<Vec<SplitRender>> {
    let options = RenderOptions { seconds_per_state: task.dt(), ..RenderOptions::default() };
    let mut renders = Vec::new();
    for (split, row_name) in [(Split::Train, "train"), (Split::Test, "held-out")] {
        let n = task.num_conditions(split);
        if n == 0 {
            continue;
        }
        let drawn: Vec<Drawn> =
            (0..n).map(|i| roll_out(task, policy, split, i, row_name)).collect();
        let dynamics: Vec<_> = (0..n).map(|i| task.dynamics(split, i)).collect::<Result<_>>()?;
        let strips: Vec<Strip<'_>> = drawn
            .iter()
            .zip(&dynamics)
            .map(|(d, dynamics)| Strip {
                name: d.name.clone(),
                states: &d.states,
                terrain: dynamics.terrain(),
                push: dynamics.push().copied(),
                cost: Some(d.cost),
                warning: d.warning.clone(),
            })
            .collect();
        renders.push(SplitRender {
            split,
            still: filmstrip(task.model(), &strips, &options)?,
            animated: filmstrip_animated(task.model(), &strips, &options)?,
        });
    }
    Ok(renders)
}

/// The policy's mean rollout on condition `i`, its cost (as `cgps eval` reports it) and, if
/// it fell or failed, the warning its row shows.
fn roll_out(
    task: &Task,
    policy: &GaussianMlpPolicy,
    split: Split,
    i: usize,
    row_name: &str,
) -> Drawn {
    let rollout = policy_rollout(task, split, i, policy);
    let cost = rollout_cost(task, split, i, &rollout);
    let name = format!("{row_name} {i}");
    match rollout {
        Ok((states, actions)) => {
            let fell = task.success(split, i, &states, &actions).is_ok_and(|r| r.fell);
            Drawn { name, states, cost, warning: fell.then(|| "fell".to_string()) }
        }
        Err(e) => Drawn {
            name,
            states: vec![task.condition(split, i).initial.mean().clone()],
            cost,
            warning: Some(format!("rollout failed: {e}")),
        },
    }
}
