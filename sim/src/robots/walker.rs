//! The planar 7-link biped: torso, two thighs, two shins, two feet, about 24 kg.
//!
//! The torso is the root link, so the state is x = [torso x, torso height, torso angle,
//! hip_l, knee_l, ankle_l, hip_r, knee_r, ankle_r, and the 9 velocities] (n = 18, m = 6).
//! Angles are counter-clockwise positive with the walker facing +x: hip flexion (thigh
//! forward) is positive, knee flexion negative, ankle dorsiflexion (toes up) positive.
//! "Left" and "right" only name the two legs (index 0 and 1); in the plane they coincide.

use cgps_core::policy::Mirror;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::cost::CostParams;
use crate::error::{Result, invalid};
use crate::robots::{
    Initialization, JointModel, LinkAxis, LinkModel, LinkPose, Robot, RobotModel, TaskPart,
};
use crate::success::SuccessParams;
use crate::terrain::Terrain;

/// Parameters of the walker. Lengths are joint-to-joint, masses per link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WalkerParams {
    /// Torso length (hip to top), m. Default 0.5.
    pub torso_length: f64,
    /// Torso mass, kg. Default 10.
    pub torso_mass: f64,
    /// Thigh length, m. Default 0.45.
    pub thigh_length: f64,
    /// Thigh mass, kg. Default 4.
    pub thigh_mass: f64,
    /// Shin length, m. Default 0.45.
    pub shin_length: f64,
    /// Shin mass, kg. Default 2.5.
    pub shin_mass: f64,
    /// Foot length, m. Default 0.22.
    pub foot_length: f64,
    /// Foot mass, kg. Default 0.5.
    pub foot_mass: f64,
    /// How far the foot's centre is ahead of the ankle, m. Default 0.05.
    pub foot_offset: f64,
    /// Height of the ankle above the foot's axis, m. Default 0.04.
    pub ankle_height: f64,
    /// Hip angle limits `[extension, flexion]`, rad. Default [−1.0, 2.0].
    pub hip_limits: [f64; 2],
    /// Knee angle limits, rad (flexion negative). Default [−2.6, 0.0].
    pub knee_limits: [f64; 2],
    /// Ankle angle limits, rad. Default [−0.8, 0.8].
    pub ankle_limits: [f64; 2],
    /// Hip torque limit, N·m. Default 150.
    pub hip_torque: f64,
    /// Knee torque limit, N·m. Default 150.
    pub knee_torque: f64,
    /// Ankle torque limit, N·m. Default 60.
    pub ankle_torque: f64,
    /// Reflected rotor inertia of every joint, kg·m². Default 0.05: geared motors have it, and
    /// it keeps stiff PD feedback on the light feet stable at a 10 ms control period.
    pub armature: f64,
    /// Viscous damping of every joint, N·m·s/rad. Default 0.5.
    pub joint_damping: f64,
    /// Foot–ground friction coefficient. Default 1.0.
    pub friction: f64,
    /// Physics sub-steps per time step. Default 2.
    pub solver_iterations: usize,
}

impl Default for WalkerParams {
    fn default() -> Self {
        Self {
            torso_length: 0.5,
            torso_mass: 10.0,
            thigh_length: 0.45,
            thigh_mass: 4.0,
            shin_length: 0.45,
            shin_mass: 2.5,
            foot_length: 0.22,
            foot_mass: 0.5,
            foot_offset: 0.05,
            ankle_height: 0.04,
            hip_limits: [-1.0, 2.0],
            knee_limits: [-2.6, 0.0],
            ankle_limits: [-0.8, 0.8],
            hip_torque: 150.0,
            knee_torque: 150.0,
            ankle_torque: 60.0,
            armature: 0.05,
            joint_damping: 0.5,
            friction: 1.0,
            solver_iterations: 2,
        }
    }
}

/// Capsule radii, m: fixed, they only shape contacts.
const TORSO_RADIUS: f64 = 0.08;
const THIGH_RADIUS: f64 = 0.06;
const SHIN_RADIUS: f64 = 0.05;
/// Foot capsule radius, m.
pub const FOOT_RADIUS: f64 = 0.04;

/// Link indices in the model.
pub mod link {
    /// The torso (root).
    pub const TORSO: usize = 0;
    /// Thigh of leg `i` (0 or 1).
    pub const fn thigh(i: usize) -> usize {
        1 + 3 * i
    }
    /// Shin of leg `i`.
    pub const fn shin(i: usize) -> usize {
        2 + 3 * i
    }
    /// Foot of leg `i`.
    pub const fn foot(i: usize) -> usize {
        3 + 3 * i
    }
}

/// Height of foot `leg`'s lowest point above the terrain below it, m (negative when it is in
/// the ground), for the link poses `poses` of the walker `model`.
pub fn foot_clearance(
    model: &RobotModel,
    terrain: &Terrain,
    poses: &[LinkPose],
    leg: usize,
) -> f64 {
    let f = link::foot(leg);
    let (a, b) = model.link_segment(f, &poses[f]);
    let r = model.links[f].radius;
    (a.y - terrain.height(a.x)).min(b.y - terrain.height(b.x)) - r
}

/// Number of joints, and of torques (the action dimension m).
pub const JOINTS: usize = 6;

/// Indices into the walker's state x = [q; q̇] (the [`RobotModel`] layout: torso x, height
/// and angle, then the joint angles in [`joint`] order, then the velocities in the same order).
pub mod state {
    use super::JOINTS;
    use crate::robots::root;

    /// Generalized coordinates: the torso's three, then one per joint.
    pub const DOFS: usize = root::DOFS + JOINTS;
    /// The state dimension n.
    pub const DIM: usize = 2 * DOFS;
    /// Torso angle in the world, rad (counter-clockwise positive).
    pub const TORSO_ANGLE: usize = root::ANGLE;
    /// Torso angular velocity, rad/s.
    pub const TORSO_ANGULAR_VELOCITY: usize = DOFS + root::ANGLE;
    /// Torso centre height, m.
    pub const TORSO_HEIGHT: usize = root::Y;

    /// Angle of joint `j` (a [`super::joint`] index), rad.
    pub const fn angle(j: usize) -> usize {
        root::DOFS + j
    }

    /// Angular velocity of joint `j`, rad/s.
    pub const fn velocity(j: usize) -> usize {
        DOFS + root::DOFS + j
    }
}

/// Hip angle of each leg in the nominal double stance, rad.
const STANCE_HIP: f64 = 0.25;

/// Joint indices (and action indices): hip, knee, ankle of leg `i`.
pub mod joint {
    /// Hip of leg `i`.
    pub const fn hip(i: usize) -> usize {
        3 * i
    }
    /// Knee of leg `i`.
    pub const fn knee(i: usize) -> usize {
        1 + 3 * i
    }
    /// Ankle of leg `i`.
    pub const fn ankle(i: usize) -> usize {
        2 + 3 * i
    }
}

impl Robot for WalkerParams {
    /// Checks every documented range; errors name the field under `robot`.
    fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("robot.torso_length", self.torso_length),
            ("robot.torso_mass", self.torso_mass),
            ("robot.thigh_length", self.thigh_length),
            ("robot.thigh_mass", self.thigh_mass),
            ("robot.shin_length", self.shin_length),
            ("robot.shin_mass", self.shin_mass),
            ("robot.foot_length", self.foot_length),
            ("robot.foot_mass", self.foot_mass),
            ("robot.hip_torque", self.hip_torque),
            ("robot.knee_torque", self.knee_torque),
            ("robot.ankle_torque", self.ankle_torque),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(invalid(name, format!("must be finite and > 0, got {v}")));
            }
        }
        for (name, v) in [
            ("robot.foot_offset", self.foot_offset),
            ("robot.ankle_height", self.ankle_height),
            ("robot.armature", self.armature),
            ("robot.joint_damping", self.joint_damping),
            ("robot.friction", self.friction),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        for (name, l) in [
            ("robot.hip_limits", self.hip_limits),
            ("robot.knee_limits", self.knee_limits),
            ("robot.ankle_limits", self.ankle_limits),
        ] {
            if !(l[0].is_finite() && l[1].is_finite() && l[0] < l[1]) {
                return Err(invalid(name, "must be finite with lower < upper"));
            }
            if !(l[0] <= 0.0 && l[1] >= 0.0) {
                return Err(invalid(name, "must contain 0 (the standing pose)"));
            }
        }
        if !(1..=16).contains(&self.solver_iterations) {
            return Err(invalid("robot.solver_iterations", "must be in 1..=16"));
        }
        Ok(())
    }

    /// Torso (root), then thigh, shin, foot of leg 0, then of leg 1.
    fn model(&self) -> RobotModel {
        let capsule = |name: &str, length: f64, radius: f64, mass: f64, axis| LinkModel {
            name: name.into(),
            length,
            radius,
            mass,
            axis,
        };
        let mut links =
            vec![capsule("torso", self.torso_length, TORSO_RADIUS, self.torso_mass, LinkAxis::Y)];
        let mut joints = vec![];
        let joint =
            |name: String, parent, child, a1: [f64; 2], a2: [f64; 2], limits, torque_limit| {
                JointModel {
                    name,
                    parent,
                    child,
                    anchor_parent: a1,
                    anchor_child: a2,
                    limits,
                    torque_limit,
                    armature: self.armature,
                    damping: self.joint_damping,
                }
            };
        for (i, side) in ["left", "right"].into_iter().enumerate() {
            links.push(capsule(
                &format!("thigh_{side}"),
                self.thigh_length,
                THIGH_RADIUS,
                self.thigh_mass,
                LinkAxis::Y,
            ));
            links.push(capsule(
                &format!("shin_{side}"),
                self.shin_length,
                SHIN_RADIUS,
                self.shin_mass,
                LinkAxis::Y,
            ));
            links.push(capsule(
                &format!("foot_{side}"),
                self.foot_length,
                FOOT_RADIUS,
                self.foot_mass,
                LinkAxis::X,
            ));
            let (th, sh) = (self.thigh_length / 2.0, self.shin_length / 2.0);
            joints.push(joint(
                format!("hip_{side}"),
                link::TORSO,
                link::thigh(i),
                [0.0, -self.torso_length / 2.0],
                [0.0, th],
                self.hip_limits,
                self.hip_torque,
            ));
            joints.push(joint(
                format!("knee_{side}"),
                link::thigh(i),
                link::shin(i),
                [0.0, -th],
                [0.0, sh],
                self.knee_limits,
                self.knee_torque,
            ));
            joints.push(joint(
                format!("ankle_{side}"),
                link::shin(i),
                link::foot(i),
                [0.0, -sh],
                [-self.foot_offset, self.ankle_height],
                self.ankle_limits,
                self.ankle_torque,
            ));
        }
        RobotModel {
            name: "walker".into(),
            links,
            joints,
            gravity: [0.0, -9.81],
            drag: None,
            ground_contact: true,
            friction: self.friction,
            solver_iterations: self.solver_iterations,
        }
    }

    /// 0.01 s.
    fn default_dt(&self) -> f64 {
        0.01
    }

    /// 500 (5 s at the default dt).
    fn default_horizon(&self) -> usize {
        500
    }

    fn default_cost(&self) -> CostParams {
        CostParams::walker_default()
    }

    /// The walker has all of them.
    fn supports(&self, _part: TaskPart) -> std::result::Result<(), &'static str> {
        Ok(())
    }

    /// At rest in a double stance: leg 0 ahead, leg 1 behind, feet flat on flat ground.
    fn nominal_state(&self) -> DVector<f64> {
        let mut x = DVector::zeros(state::DIM);
        let leg = self.thigh_length + self.shin_length;
        x[state::TORSO_HEIGHT] =
            self.torso_length / 2.0 + leg * STANCE_HIP.cos() + self.ankle_height + FOOT_RADIUS;
        for (i, hip) in [(0, STANCE_HIP), (1, -STANCE_HIP)] {
            x[state::angle(joint::hip(i))] = hip;
            // feet flat: torso (0) + hip + knee (0) + ankle = 0
            x[state::angle(joint::ankle(i))] = -hip;
        }
        x
    }

    /// Raises or lowers the walker so that its lower foot touches the ground, as it would
    /// stand. A perturbation moves the feet off the ground (or into it); left in the air, the
    /// walker drops onto whichever foot the perturbation made lower, and which foot that is
    /// changes the whole gait that follows.
    fn stand(&self, x: &mut DVector<f64>, model: &RobotModel, terrain: &Terrain) {
        let poses = model.link_poses(&x.as_slice()[..model.state_dim() / 2]);
        let lowest = (0..2)
            .map(|leg| foot_clearance(model, terrain, &poses, leg))
            .fold(f64::INFINITY, f64::min);
        x[state::TORSO_HEIGHT] -= lowest;
    }

    /// Torso x. Its height is not invariant: gravity and the ground make it matter.
    fn invariant_coordinates(&self) -> usize {
        1
    }

    /// The torso centre went below `min_height` above the ground or tilted beyond
    /// `max_torso_angle`.
    fn fell(&self, min_height: f64, max_abs_angle: f64, bounds: &SuccessParams) -> bool {
        min_height < bounds.min_height || max_abs_angle > bounds.max_torso_angle
    }

    fn fall_criterion(&self, bounds: &SuccessParams) -> Option<String> {
        Some(format!(
            "no fall (torso ≥ {} m above the ground, |torso angle| ≤ {} rad)",
            bounds.min_height, bounds.max_torso_angle
        ))
    }

    /// Where leg 1 stands, the two legs' joint angles and velocities are swapped and so are
    /// their torques, so that the network always sees the stance leg first.
    fn stance_mirror(&self, switch: usize, state_dim: usize) -> Option<Mirror> {
        let mut state: Vec<usize> = (0..state_dim).collect();
        let mut action: Vec<usize> = (0..JOINTS).collect();
        for leg_joint in 0..3 {
            let (a, b) = (joint::hip(0) + leg_joint, joint::hip(1) + leg_joint);
            action.swap(a, b);
            state.swap(state::angle(a), state::angle(b));
            state.swap(state::velocity(a), state::velocity(b));
        }
        Some(Mirror { switch, state, action })
    }

    fn initialization(&self) -> Initialization {
        Initialization::Demonstration
    }
}

impl WalkerParams {
    /// Height of the torso centre above flat ground when standing straight with flat feet, m.
    pub fn standing_height(&self) -> f64 {
        self.torso_length / 2.0
            + self.thigh_length
            + self.shin_length
            + self.ankle_height
            + FOOT_RADIUS
    }
}
