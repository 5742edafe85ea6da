//! [`Robot`]: what the generic task code asks of a robot. The task's validation, its initial
//! states, the policy's inputs and mirror, the success test and the initialization are written
//! once for every robot; each robot file answers the questions on which they differ, and
//! `RobotSpec::as_robot` is the one place that picks the robot a config names.

use cgps_core::policy::Mirror;
use nalgebra::DVector;

use crate::cost::CostParams;
use crate::error::Result;
use crate::robots::RobotModel;
use crate::success::SuccessParams;
use crate::terrain::Terrain;

/// A part of a task that not every robot has: a task that asks a robot for one it lacks is an
/// error ([`Robot::supports`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TaskPart {
    /// `[task] gait_features`: the gait read from the state, as policy inputs.
    GaitFeatures,
    /// `[task] stance_frame`: the policy mirrored by the stance leg.
    StanceFrame,
    /// `[task.init.demo_policy]`: a fit to a demonstration controller.
    DemoPolicy,
    /// A condition's `push` on the torso.
    Push,
    /// A condition's ground other than flat.
    Terrain,
}

/// How a robot's initial trajectory distributions start (`Task::initial_trajectory`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Initialization {
    /// iLQG on the task cost from a travelling wave of torques (`[task.init] wave_amplitude`,
    /// `wave_period`): at rest with zero torques the robot sits at a stationary point of the
    /// cost, which iLQG never leaves.
    TravellingWave,
    /// DDP on the task cost plus a tracking term, from the demonstration controller's rollout
    /// (`[task.demo]`, `[task.init] tracking_*_weight`).
    Demonstration,
}

/// One robot's answers to the task code. The state layout is [`RobotModel`]'s.
pub trait Robot {
    /// Checks every parameter; errors name the field under `robot`.
    fn validate(&self) -> Result<()>;

    /// The kinematic tree.
    fn model(&self) -> RobotModel;

    /// The time step when `[task] dt` is left out, s.
    fn default_dt(&self) -> f64;

    /// The horizon T when `[task] horizon` is left out.
    fn default_horizon(&self) -> usize;

    /// The cost when `[task.cost]` is left out.
    fn default_cost(&self) -> CostParams;

    /// Whether the robot has what `part` of a task needs; the error is the reason it does not.
    fn supports(&self, part: TaskPart) -> std::result::Result<(), &'static str>;

    /// The nominal initial state x_1 (physical state, n = 2 × dofs), at rest.
    fn nominal_state(&self) -> DVector<f64>;

    /// Moves a perturbed initial state `x` to where the robot would stand on `terrain` (for
    /// the robot's own `model`), or leaves it as it is.
    fn stand(&self, x: &mut DVector<f64>, model: &RobotModel, terrain: &Terrain);

    /// How many leading state coordinates (the root's position) the task does not depend on,
    /// so that the policy need not see them.
    fn invariant_coordinates(&self) -> usize;

    /// Whether a rollout fell, from the lowest height of the root above the ground (m) and
    /// the largest |root angle| (rad) it reached, against `bounds`.
    fn fell(&self, min_height: f64, max_abs_angle: f64, bounds: &SuccessParams) -> bool;

    /// The fall test of [`Robot::fell`] in words, or None for a robot that cannot fall.
    fn fall_criterion(&self, bounds: &SuccessParams) -> Option<String>;

    /// The stance frame's mirror for a state of dimension `state_dim` whose entry `switch` is
    /// the stance-leg feature (+1 where the second leg stands), or None for a robot without
    /// legs.
    fn stance_mirror(&self, switch: usize, state_dim: usize) -> Option<Mirror>;

    /// How the initial trajectory distributions start.
    fn initialization(&self) -> Initialization;
}
