//! `Problem`: a task with several initial conditions, as the algorithm sees it.

use crate::cost::Cost;
use crate::dynamics::Dynamics;
use crate::trajectory::InitialState;

/// Which set of conditions: those the policy is trained on, or held-out ones it is tested on.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    /// Conditions with a trajectory distribution q_i, used for training.
    Train,
    /// Held-out conditions, only used to evaluate the policy.
    Test,
}

/// One initial condition: its dynamics (a push or a terrain makes them differ between
/// conditions), its cost and its initial-state distribution.
#[derive(Clone, Copy)]
pub struct Condition<'a> {
    /// The real dynamics of this condition.
    pub dynamics: &'a dyn Dynamics,
    /// The (unscaled) cost of this condition.
    pub cost: &'a dyn Cost,
    /// p(x_1) of this condition.
    pub initial: &'a InitialState,
}

/// A task: robot, cost and conditions, with horizon T.
pub trait Problem: Send + Sync {
    /// The state dimension n.
    fn state_dim(&self) -> usize;

    /// The action dimension m.
    fn action_dim(&self) -> usize;

    /// The horizon T (number of time steps).
    fn horizon(&self) -> usize;

    /// How many conditions the split has.
    fn num_conditions(&self, split: Split) -> usize;

    /// Condition `i` of `split`; `i < num_conditions(split)`.
    fn condition(&self, split: Split, i: usize) -> Condition<'_>;
}
