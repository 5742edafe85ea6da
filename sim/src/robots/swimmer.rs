//! The swimmer: a planar chain of capsule links in a viscous fluid, actuated at its joints.
//!
//! No gravity, no ground. Each link feels anisotropic viscous drag (large across the link,
//! small along it), applied as an external force and torque every step; that asymmetry is
//! what lets an undulating chain swim. The root (link 0) is the head; the chain trails behind
//! it along −x at the zero pose, so swimming forward (+x, the cost's direction) is head first,
//! driven by a bending wave that runs from head to tail (the thrust points against the wave).

use cgps_core::policy::Mirror;
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::cost::CostParams;
use crate::error::{Result, invalid};
use crate::robots::{
    DragModel, Initialization, JointModel, LinkAxis, LinkModel, Robot, RobotModel, TaskPart,
};
use crate::success::SuccessParams;
use crate::terrain::Terrain;

/// Parameters of the swimmer.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SwimmerParams {
    /// Number of links, 2..=10. Default 3 (n = 2 (2 + links) = 10, m = links − 1 = 2).
    pub links: usize,
    /// Length of each link, m. Default 1.
    pub link_length: f64,
    /// Capsule radius of each link, m. Default 0.05.
    pub link_radius: f64,
    /// Mass of each link, kg. Default 1.
    pub link_mass: f64,
    /// Joint angle limits ±, rad. Default 1.7 (about 100°).
    pub joint_limit: f64,
    /// Torque limit of every joint, N·m. Default 40: above the peak torque of the optimized
    /// gait's start, so the clamp (where ∂f/∂u = 0 and iLQG loses its gradient) never binds
    /// near the optimum; w_u keeps the torques moderate instead.
    pub torque_limit: f64,
    /// Drag coefficient across a link, N·s/m per metre of length. Default 10.
    pub drag_normal: f64,
    /// Drag coefficient along a link, N·s/m per metre of length. Default 0.5.
    pub drag_tangential: f64,
    /// Reflected rotor inertia per joint, kg·m². Default 0.
    pub armature: f64,
    /// Physics sub-steps per time step. Default 2.
    pub solver_iterations: usize,
}

impl Default for SwimmerParams {
    fn default() -> Self {
        Self {
            links: 3,
            link_length: 1.0,
            link_radius: 0.05,
            link_mass: 1.0,
            joint_limit: 1.7,
            torque_limit: 40.0,
            drag_normal: 10.0,
            drag_tangential: 0.5,
            armature: 0.0,
            solver_iterations: 2,
        }
    }
}

impl Robot for SwimmerParams {
    /// Checks every documented range; errors name the field under `robot`.
    fn validate(&self) -> Result<()> {
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !(2..=10).contains(&self.links) {
            return Err(invalid("robot.links", format!("must be in 2..=10, got {}", self.links)));
        }
        for (name, v) in [
            ("robot.link_length", self.link_length),
            ("robot.link_radius", self.link_radius),
            ("robot.link_mass", self.link_mass),
            ("robot.joint_limit", self.joint_limit),
            ("robot.torque_limit", self.torque_limit),
            ("robot.drag_normal", self.drag_normal),
        ] {
            if !pos(v) {
                return Err(invalid(name, format!("must be finite and > 0, got {v}")));
            }
        }
        if !(self.drag_tangential.is_finite() && self.drag_tangential >= 0.0) {
            return Err(invalid("robot.drag_tangential", "must be finite and >= 0"));
        }
        if !(self.armature.is_finite() && self.armature >= 0.0) {
            return Err(invalid("robot.armature", "must be finite and >= 0"));
        }
        if self.joint_limit >= std::f64::consts::PI {
            return Err(invalid("robot.joint_limit", "must be below π"));
        }
        if !(1..=16).contains(&self.solver_iterations) {
            return Err(invalid("robot.solver_iterations", "must be in 1..=16"));
        }
        Ok(())
    }

    fn model(&self) -> RobotModel {
        let half = self.link_length / 2.0;
        let links = (0..self.links)
            .map(|i| LinkModel {
                name: format!("link{i}"),
                length: self.link_length,
                radius: self.link_radius,
                mass: self.link_mass,
                axis: LinkAxis::X,
            })
            .collect();
        let joints = (1..self.links)
            .map(|i| JointModel {
                name: format!("joint{}", i - 1),
                parent: i - 1,
                child: i,
                anchor_parent: [-half, 0.0],
                anchor_child: [half, 0.0],
                limits: [-self.joint_limit, self.joint_limit],
                torque_limit: self.torque_limit,
                armature: self.armature,
                damping: 0.0,
            })
            .collect();
        RobotModel {
            name: "swimmer".into(),
            links,
            joints,
            gravity: [0.0, 0.0],
            drag: Some(DragModel { normal: self.drag_normal, tangential: self.drag_tangential }),
            ground_contact: false,
            friction: 0.0,
            solver_iterations: self.solver_iterations,
        }
    }

    /// 0.05 s.
    fn default_dt(&self) -> f64 {
        0.05
    }

    /// 200 (10 s at the default dt).
    fn default_horizon(&self) -> usize {
        200
    }

    fn default_cost(&self) -> CostParams {
        CostParams::swimmer_default()
    }

    fn supports(&self, part: TaskPart) -> std::result::Result<(), &'static str> {
        Err(match part {
            TaskPart::GaitFeatures => "only the walker has a gait",
            TaskPart::StanceFrame => "only the walker has legs",
            TaskPart::DemoPolicy => "the swimmer has no demonstration",
            TaskPart::Push => "the swimmer cannot be pushed",
            TaskPart::Terrain => "the swimmer has no ground: use flat",
        })
    }

    /// Straight and at rest.
    fn nominal_state(&self) -> DVector<f64> {
        DVector::zeros(2 * (self.links + 2))
    }

    /// The swimmer floats: any pose is where it would be.
    fn stand(&self, _x: &mut DVector<f64>, _model: &RobotModel, _terrain: &Terrain) {}

    /// Root x and y: with no gravity and no ground, swimming is the same anywhere.
    fn invariant_coordinates(&self) -> usize {
        2
    }

    /// A swimmer cannot fall.
    fn fell(&self, _min_height: f64, _max_abs_angle: f64, _bounds: &SuccessParams) -> bool {
        false
    }

    fn fall_criterion(&self, _bounds: &SuccessParams) -> Option<String> {
        None
    }

    fn stance_mirror(&self, _switch: usize, _state_dim: usize) -> Option<Mirror> {
        None
    }

    fn initialization(&self) -> Initialization {
        Initialization::TravellingWave
    }
}
