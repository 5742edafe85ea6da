//! [`Strip`]: one row of a drawing — a rollout on one condition with its name, ground, push
//! and cost — and the checks every drawing makes of its rows.

use nalgebra::DVector;

use crate::error::{Result, SimError, invalid};
use crate::push::PushSpec;
use crate::robots::RobotModel;
use crate::terrain::Terrain;

/// One condition's rollout, drawn as its own row.
#[derive(Debug, Clone)]
pub struct Strip<'a> {
    /// The row's name, e.g. "train 0" or "held-out 1".
    pub name: String,
    /// The states x_0..x_{T−1}; only the physical part (the first `model.state_dim()`
    /// entries) is read, so states extended with gait features draw the same.
    pub states: &'a [DVector<f64>],
    /// The condition's ground (drawn only for robots with ground contact).
    pub terrain: &'a Terrain,
    /// The condition's push on the torso (the root link), if any.
    pub push: Option<PushSpec>,
    /// The rollout's cost, written by the name; `None` leaves it out.
    pub cost: Option<f64>,
    /// A warning written in red after the cost, e.g. "fell".
    pub warning: Option<String>,
}

impl<'a> Strip<'a> {
    /// A row with only a name, states and ground.
    pub fn new(name: impl Into<String>, states: &'a [DVector<f64>], terrain: &'a Terrain) -> Self {
        Self { name: name.into(), states, terrain, push: None, cost: None, warning: None }
    }

    /// One row per rollout on the same ground, named "rollout k".
    pub fn numbered(rollouts: &[&'a [DVector<f64>]], terrain: &'a Terrain) -> Vec<Self> {
        rollouts
            .iter()
            .enumerate()
            .map(|(k, xs)| Self::new(format!("rollout {k}"), xs, terrain))
            .collect()
    }

    /// The root's mean forward velocity over the rollout, m/s (0 for a single state).
    pub(super) fn mean_velocity(&self, dt: f64) -> f64 {
        let last = self.states.len() - 1;
        if last == 0 {
            0.0
        } else {
            (self.states[last][0] - self.states[0][0]) / (last as f64 * dt)
        }
    }
}

/// Every row must have at least one state, each at least the robot's physical state long
/// and finite; there must be at least one row.
pub(super) fn check_strips(model: &RobotModel, strips: &[Strip<'_>]) -> Result<()> {
    if strips.is_empty() || strips.iter().any(|s| s.states.is_empty()) {
        return Err(invalid("rollouts", "need at least one non-empty rollout"));
    }
    let n = model.state_dim();
    for (k, s) in strips.iter().enumerate() {
        for (t, x) in s.states.iter().enumerate() {
            if x.len() < n {
                return Err(SimError::DimensionMismatch {
                    what: format!("rollouts[{k}][{t}]"),
                    expected: n,
                    got: x.len(),
                });
            }
            if x.iter().any(|v| !v.is_finite()) {
                return Err(SimError::NonFinite { what: format!("rollouts[{k}]"), t });
            }
        }
        if let Some(p) = &s.push {
            p.validate(&format!("rollouts[{k}].push"))?;
        }
    }
    Ok(())
}

/// World bounds `(x_min, x_max, y_min, y_max)` of every link's capsule over the states, m.
pub(super) fn body_bounds(model: &RobotModel, states: &[DVector<f64>]) -> [f64; 4] {
    let nd = model.num_dofs();
    let mut b = [f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY];
    for x in states {
        for (l, pose) in model.link_poses(&x.as_slice()[..nd]).iter().enumerate() {
            let (p, q) = model.link_segment(l, pose);
            let r = model.links[l].radius;
            b[0] = b[0].min(p.x.min(q.x) - r);
            b[1] = b[1].max(p.x.max(q.x) + r);
            b[2] = b[2].min(p.y.min(q.y) - r);
            b[3] = b[3].max(p.y.max(q.y) + r);
        }
    }
    b
}

/// The horizontal position of the robot's centre of mass in state `x`, m: where a pose's
/// time mark and the distance from the start are measured.
pub(super) fn com_x(model: &RobotModel, x: &DVector<f64>) -> f64 {
    model.center_of_mass(&x.as_slice()[..model.num_dofs()]).x
}
