//! The kinematic tree of a planar robot: links, hinge joints, and forward kinematics.
//!
//! This is the physics-engine-free description of a robot. The rapier world is built from
//! it (`articulation.rs`), and the demonstration controller, the success test and the renderer
//! use its forward kinematics, so all of them agree on where every link is for a state x.
//!
//! State layout (n = 2 (3 + J) for J joints): `x = [q; q̇]` with
//! `q = [root x, root y, root angle, joint angle 0, …, joint angle J−1]`. The root pose is the
//! pose of link 0's centre; a joint angle is the child link's angle minus the parent's
//! (counter-clockwise positive), so every coordinate is a rapier multibody coordinate.

use nalgebra::{DVector, Rotation2, Vector2};
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};

/// Indices of the root's coordinates in every robot's state x = [q; q̇].
pub mod root {
    /// Root x, m.
    pub const X: usize = 0;
    /// Root y, m.
    pub const Y: usize = 1;
    /// Root angle, rad.
    pub const ANGLE: usize = 2;
    /// How many root coordinates come before the joint angles.
    pub const DOFS: usize = 3;
}

/// Along which local axis a link's capsule lies.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LinkAxis {
    /// The capsule's segment is along the link's local x axis (swimmer links, feet).
    X,
    /// The capsule's segment is along the link's local y axis (torso, thighs, shins).
    Y,
}

/// One rigid link: a capsule centred on the link frame's origin (its centre of mass).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LinkModel {
    /// Name used in renders and error messages.
    pub name: String,
    /// Length of the capsule's inner segment, m (the joint-to-joint distance for chains).
    pub length: f64,
    /// Capsule radius, m.
    pub radius: f64,
    /// Mass, kg. The rotational inertia is that of the uniform capsule.
    pub mass: f64,
    /// Which local axis the capsule lies along.
    pub axis: LinkAxis,
}

/// One hinge joint between a parent and a child link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct JointModel {
    /// Name, e.g. `"hip_left"`.
    pub name: String,
    /// Index of the parent link; parents come before children in `RobotModel::links`.
    pub parent: usize,
    /// Index of the child link.
    pub child: usize,
    /// Joint position in the parent frame, m.
    pub anchor_parent: [f64; 2],
    /// Joint position in the child frame, m.
    pub anchor_child: [f64; 2],
    /// Angle limits `[lower, upper]`, rad.
    pub limits: [f64; 2],
    /// Torque limit, N·m: actions are clamped to `±torque_limit`.
    pub torque_limit: f64,
    /// Reflected rotor inertia added to this coordinate's mass matrix entry, kg·m².
    pub armature: f64,
    /// Viscous joint damping, N·m·s/rad (rapier's hidden default of 0.1 is replaced by this).
    pub damping: f64,
}

/// Anisotropic viscous drag of a link moving through a fluid (swimmer).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DragModel {
    /// Drag coefficient across the link, N·s/m per metre of link length.
    pub normal: f64,
    /// Drag coefficient along the link, N·s/m per metre of link length.
    pub tangential: f64,
}

/// A planar robot: a tree of links rooted at link 0 (free-floating), with hinge joints.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RobotModel {
    /// Name of the robot (`"swimmer"`, `"walker"`).
    pub name: String,
    /// The links; link 0 is the root.
    pub links: Vec<LinkModel>,
    /// The joints, each child appearing after its parent.
    pub joints: Vec<JointModel>,
    /// Gravity, m/s².
    pub gravity: [f64; 2],
    /// Fluid drag on every link, if the robot swims.
    pub drag: Option<DragModel>,
    /// Whether the links collide with the ground.
    pub ground_contact: bool,
    /// Friction coefficient of link–ground contacts.
    pub friction: f64,
    /// Physics sub-steps per time step (rapier's `num_solver_iterations`).
    pub solver_iterations: usize,
}

/// Pose of one link's centre in the world.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkPose {
    /// Centre position, m.
    pub position: Vector2<f64>,
    /// Angle, rad (counter-clockwise from the world x axis).
    pub angle: f64,
}

impl LinkPose {
    /// A point given in the link frame, in world coordinates.
    pub fn point(&self, local: [f64; 2]) -> Vector2<f64> {
        self.position + Rotation2::new(self.angle) * Vector2::new(local[0], local[1])
    }
}

impl RobotModel {
    /// Number of generalized coordinates: 3 root coordinates plus one per joint.
    pub fn num_dofs(&self) -> usize {
        root::DOFS + self.joints.len()
    }

    /// State dimension n = 2 × dofs.
    pub fn state_dim(&self) -> usize {
        2 * self.num_dofs()
    }

    /// Action dimension m: one torque per joint.
    pub fn action_dim(&self) -> usize {
        self.joints.len()
    }

    /// The joints' torque limits, N·m, in action order.
    pub fn torque_limits(&self) -> DVector<f64> {
        DVector::from_iterator(self.action_dim(), self.joints.iter().map(|j| j.torque_limit))
    }

    /// Total mass, kg.
    pub fn total_mass(&self) -> f64 {
        self.links.iter().map(|l| l.mass).sum()
    }

    /// Checks the tree is well formed and every number is physical.
    pub fn validate(&self) -> Result<()> {
        if self.links.is_empty() {
            return Err(invalid("robot.links", "a robot needs at least one link"));
        }
        for (i, l) in self.links.iter().enumerate() {
            let ok = l.length.is_finite() && l.length >= 0.0 && l.radius > 0.0 && l.mass > 0.0;
            if !ok || !l.radius.is_finite() || !l.mass.is_finite() {
                return Err(invalid(
                    format!("robot.links[{i}]"),
                    "length must be >= 0, radius and mass > 0, all finite",
                ));
            }
        }
        for (k, j) in self.joints.iter().enumerate() {
            let name = format!("robot.joints[{k}]");
            if j.child == 0 || j.child >= self.links.len() || j.parent >= j.child {
                return Err(invalid(name, "needs parent < child < number of links, child != root"));
            }
            if self.joints[..k].iter().any(|o| o.child == j.child) {
                return Err(invalid(name, "link has two parent joints"));
            }
            let finite = j
                .anchor_parent
                .iter()
                .chain(&j.anchor_child)
                .chain(&j.limits)
                .all(|v| v.is_finite());
            if !finite || j.limits[0] >= j.limits[1] {
                return Err(invalid(name, "limits must be finite with lower < upper"));
            }
            if !(j.torque_limit > 0.0 && j.torque_limit.is_finite()) {
                return Err(invalid(name, "torque_limit must be > 0 and finite"));
            }
            if !(j.armature >= 0.0
                && j.damping >= 0.0
                && j.armature.is_finite()
                && j.damping.is_finite())
            {
                return Err(invalid(name, "armature and damping must be >= 0 and finite"));
            }
        }
        if self.solver_iterations == 0 {
            return Err(invalid("robot.solver_iterations", "must be at least 1"));
        }
        Ok(())
    }

    /// Forward kinematics: the pose of every link for the coordinates `q` (the first
    /// `num_dofs()` entries of a state).
    pub fn link_poses(&self, q: &[f64]) -> Vec<LinkPose> {
        let mut poses =
            vec![LinkPose { position: Vector2::new(q[0], q[1]), angle: q[2] }; self.links.len()];
        for (k, j) in self.joints.iter().enumerate() {
            let p = poses[j.parent];
            let angle = p.angle + q[3 + k];
            let joint = p.point(j.anchor_parent);
            let a2 = Rotation2::new(angle) * Vector2::new(j.anchor_child[0], j.anchor_child[1]);
            poses[j.child] = LinkPose { position: joint - a2, angle };
        }
        poses
    }

    /// Centre-of-mass velocities `(v, ω)` of every link for the state `x = [q; q̇]`.
    pub fn link_velocities(&self, x: &[f64]) -> Vec<(Vector2<f64>, f64)> {
        let nd = self.num_dofs();
        let poses = self.link_poses(&x[..nd]);
        let mut vels = vec![(Vector2::new(x[nd], x[nd + 1]), x[nd + 2]); self.links.len()];
        for (k, j) in self.joints.iter().enumerate() {
            let (vp, wp) = vels[j.parent];
            let wc = wp + x[nd + 3 + k];
            let r1 = Rotation2::new(poses[j.parent].angle)
                * Vector2::new(j.anchor_parent[0], j.anchor_parent[1]);
            let r2 = Rotation2::new(poses[j.child].angle)
                * Vector2::new(j.anchor_child[0], j.anchor_child[1]);
            vels[j.child] = (vp + cross(wp, r1) - cross(wc, r2), wc);
        }
        vels
    }

    /// Centre of mass of the whole robot, m.
    pub fn center_of_mass(&self, q: &[f64]) -> Vector2<f64> {
        let poses = self.link_poses(q);
        let weighted =
            self.links.iter().zip(&poses).map(|(l, p)| p.position * l.mass).sum::<Vector2<f64>>();
        weighted / self.total_mass()
    }

    /// Velocity of the centre of mass, m/s (the total linear momentum over the total mass).
    pub fn center_of_mass_velocity(&self, x: &[f64]) -> Vector2<f64> {
        self.linear_momentum(x) / self.total_mass()
    }

    /// Total linear momentum Σ m_i v_i, N·s.
    pub fn linear_momentum(&self, x: &[f64]) -> Vector2<f64> {
        let vels = self.link_velocities(x);
        self.links.iter().zip(&vels).map(|(l, (v, _))| v * l.mass).sum()
    }

    /// End points of a link's capsule segment in the world (for rendering and contact tests).
    pub fn link_segment(&self, link: usize, pose: &LinkPose) -> (Vector2<f64>, Vector2<f64>) {
        let h = self.links[link].length / 2.0;
        let (a, b) = match self.links[link].axis {
            LinkAxis::X => ([-h, 0.0], [h, 0.0]),
            LinkAxis::Y => ([0.0, -h], [0.0, h]),
        };
        (pose.point(a), pose.point(b))
    }

    /// Rotational inertia of link `i` about its centre, kg·m² (a uniform capsule, as rapier
    /// computes it: rectangle plus two half discs, scaled to the link's mass).
    pub fn link_inertia(&self, i: usize) -> f64 {
        let l = &self.links[i];
        let (len, r) = (l.length, l.radius);
        let pi = std::f64::consts::PI;
        // areas (2D densities cancel when scaled to the mass)
        let a_rect = 2.0 * r * len;
        let a_disc = pi * r * r;
        let i_rect = a_rect * (len * len + 4.0 * r * r) / 12.0;
        // two half discs = one disc, centres shifted by ±len/2 (parallel axis on each half,
        // with the half-disc centroid offset 4r/(3π) outward)
        let d = 4.0 * r / (3.0 * pi);
        let half = a_disc / 2.0;
        let i_half_about_centroid = half * r * r / 2.0 - half * d * d;
        let shift = len / 2.0 + d;
        let i_discs = 2.0 * (i_half_about_centroid + half * shift * shift);
        (i_rect + i_discs) * l.mass / (a_rect + a_disc)
    }

    /// Kinetic energy ½ Σ (m_i |v_i|² + I_i ω_i²) + ½ Σ armature_k q̇_k², J.
    pub fn kinetic_energy(&self, x: &[f64]) -> f64 {
        let nd = self.num_dofs();
        let vels = self.link_velocities(x);
        let links: f64 = (0..self.links.len())
            .map(|i| {
                0.5 * (self.links[i].mass * vels[i].0.norm_squared()
                    + self.link_inertia(i) * vels[i].1 * vels[i].1)
            })
            .sum();
        let rotors: f64 = self
            .joints
            .iter()
            .enumerate()
            .map(|(k, j)| 0.5 * j.armature * x[nd + 3 + k].powi(2))
            .sum();
        links + rotors
    }
}

/// ω × r in the plane.
fn cross(w: f64, r: Vector2<f64>) -> Vector2<f64> {
    Vector2::new(-w * r.y, w * r.x)
}
