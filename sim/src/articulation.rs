//! A robot model built into a rapier template world with reduced-coordinate (multibody)
//! joints, and the exact state write / force application / state read of one step.
//!
//! Multibody joints make the rapier state exactly the minimal state x = [q; q̇]: impulse joints
//! would add drifting maximal coordinates that x does not capture. Pitfalls handled here (rapier
//! 0.36's behaviour):
//! - multibody joints carry a hidden default damping of 0.1 per angular coordinate: replaced
//!   by the model's documented damping;
//! - the root's rotation is only honoured if written through the generalized coordinates;
//! - link velocities read from the rigid bodies are stale: they are computed as J_link q̇;
//! - user forces accumulate across steps: reset before each step;
//! - sleeping bodies do not move: sleeping is disabled.
//!
//! The template is built with every generalized coordinate at 0 (root at the origin, all
//! joints straight), so writing a state `x` sets each coordinate to `0 + (x − 0) = x` exactly.

use nalgebra::DVector;
use rapier2d_f64::prelude::*;

use crate::convert::{glam, to_glam};
use crate::error::{Result, SimError};
use crate::robots::{LinkAxis, RobotModel};
use crate::terrain::Terrain;
use crate::world::{World, WorldTemplate};

/// Collision group of robot links: they touch the ground only, never each other.
const ROBOT_GROUP: Group = Group::GROUP_1;
/// Collision group of the ground.
const GROUND_GROUP: Group = Group::GROUP_2;

/// Height the robot is parked at for the template's settling step, m: far above any ground.
const PARKING_HEIGHT: f64 = 1.0e4;

/// The most generalized coordinates a robot may have: the per-step displacement buffer lives on
/// the stack, so that a step, which linearization runs thousands of times per time step,
/// allocates nothing for it.
const MAX_DOFS: usize = 32;

/// A robot in a template world, ready to be stepped from any state.
pub(crate) struct Articulation {
    pub model: RobotModel,
    pub template: WorldTemplate,
    /// Rigid body of each model link.
    links: Vec<RigidBodyHandle>,
    /// The multibody joint of each model joint (all in one multibody).
    joints: Vec<MultibodyJointHandle>,
    /// Multibody link id of each model link (index into body Jacobians).
    link_ids: Vec<usize>,
    /// Generalized-coordinate index of each state coordinate (root x, y, angle, joints).
    dof_index: Vec<usize>,
}

fn physics(t: usize, message: impl Into<String>) -> SimError {
    SimError::Physics { t, message: message.into() }
}

impl Articulation {
    /// Builds the template world: links at the zero pose, hinge joints, and the ground.
    pub fn build(model: RobotModel, terrain: Option<&Terrain>, dt: f64) -> Result<Self> {
        model.validate()?;
        if model.joints.is_empty() {
            return Err(crate::error::invalid("robot.joints", "a robot needs at least one joint"));
        }
        if model.num_dofs() > MAX_DOFS {
            return Err(crate::error::invalid(
                "robot.joints",
                format!("at most {} joints", MAX_DOFS - 3),
            ));
        }
        let gravity = glam(model.gravity);
        let mut world = World::new(gravity, dt, model.solver_iterations);
        let zero = vec![0.0; model.num_dofs()];
        let poses = model.link_poses(&zero);
        let robot_groups = if model.ground_contact {
            InteractionGroups::new(ROBOT_GROUP, GROUND_GROUP, InteractionTestMode::And)
        } else {
            InteractionGroups::none()
        };
        let mut links = Vec::with_capacity(model.links.len());
        for (link, pose) in model.links.iter().zip(&poses) {
            let shape = match link.axis {
                LinkAxis::X => ColliderBuilder::capsule_x(link.length / 2.0, link.radius),
                LinkAxis::Y => ColliderBuilder::capsule_y(link.length / 2.0, link.radius),
            };
            let collider =
                shape.mass(link.mass).friction(model.friction).collision_groups(robot_groups);
            let body = RigidBodyBuilder::dynamic()
                .translation(to_glam(pose.position))
                .rotation(pose.angle)
                .can_sleep(false);
            if model.ground_contact {
                let h = world.bodies.insert(body.build());
                world.colliders.insert_with_parent(collider, h, &mut world.bodies);
                links.push(h);
            } else {
                // A robot that touches nothing needs no collider: the capsule's mass properties
                // go straight onto the body, and the broad and narrow phases have nothing to do.
                let mass = collider.build().mass_properties();
                links.push(world.bodies.insert(body.additional_mass_properties(mass).build()));
            }
        }
        if let Some(terrain) = terrain.filter(|_| model.ground_contact) {
            let ground = world.bodies.insert(RigidBodyBuilder::fixed());
            let collider = terrain.collider().friction(model.friction).collision_groups(
                InteractionGroups::new(GROUND_GROUP, ROBOT_GROUP, InteractionTestMode::And),
            );
            world.colliders.insert_with_parent(collider, ground, &mut world.bodies);
        }
        let mut joints = Vec::with_capacity(model.joints.len());
        for (k, j) in model.joints.iter().enumerate() {
            let joint = RevoluteJointBuilder::new()
                .local_anchor1(glam(j.anchor_parent))
                .local_anchor2(glam(j.anchor_child))
                .limits(j.limits)
                .contacts_enabled(false);
            let h = world
                .multibody_joints
                .insert(links[j.parent], links[j.child], joint, true)
                .ok_or_else(|| {
                    physics(0, format!("rapier refused multibody joint {k} ({})", j.name))
                })?;
            joints.push(h);
        }
        let nd = model.num_dofs();
        let (mb, _) = world
            .multibody_joints
            .get_mut(joints[0])
            .ok_or_else(|| physics(0, "multibody missing"))?;
        // Settles the free root joint (and its 3 coordinates) before damping is overwritten.
        mb.forward_kinematics(&world.bodies, true);
        if mb.ndofs() != nd || mb.num_links() != model.links.len() || mb.damping().len() != nd {
            return Err(physics(
                0,
                format!(
                    "multibody has {} dofs and {} links, expected {nd} and {}",
                    mb.ndofs(),
                    mb.num_links(),
                    model.links.len()
                ),
            ));
        }
        let mut link_ids = vec![usize::MAX; model.links.len()];
        for l in 0..mb.num_links() {
            let Some(link) = mb.link(l) else { continue };
            if let Some(i) = links.iter().position(|h| *h == link.rigid_body_handle()) {
                link_ids[i] = l;
            }
        }
        if link_ids[0] != 0 || link_ids.contains(&usize::MAX) {
            return Err(physics(
                0,
                "link 0 must be the multibody root and every link a multibody link",
            ));
        }
        let mut dof_index = vec![0, 1, 2];
        for j in &model.joints {
            let link =
                mb.link(link_ids[j.child]).ok_or_else(|| physics(0, "multibody link missing"))?;
            dof_index.push(link.assembly_id());
        }
        mb.damping_mut().fill(0.0);
        for (k, j) in model.joints.iter().enumerate() {
            mb.damping_mut()[dof_index[3 + k]] = j.damping;
            mb.armature_mut()[dof_index[3 + k]] = j.armature;
        }
        mb.armature_mut().rows_mut(0, 3).fill(0.0);
        let mut this = Self {
            model,
            template: WorldTemplate::new(World::new(gravity, dt, 1), None),
            links,
            joints,
            link_ids,
            dof_index,
        };
        this.settle(&mut world)?;
        this.template = WorldTemplate::new(world, this.joints.first().copied());
        Ok(this)
    }

    /// Steps the new world once with the robot parked far from everything, then puts every
    /// coordinate back to exactly 0 (c + (−c) = 0 in floating point).
    ///
    /// Why: a world's first step builds its islands and registers every collider in the broad
    /// phase, which cost as much as the step itself. A template that has already stepped
    /// once (with no contact, so no contact state) skips that work at every later step, and
    /// is still one fixed world, so stepping from it stays Markov.
    fn settle(&self, world: &mut World) -> Result<()> {
        let nd = self.model.num_dofs();
        let mut parked = vec![0.0; 2 * nd];
        parked[1] = PARKING_HEIGHT;
        self.write_state(world, &parked, 0)?;
        let mut pipeline = PhysicsPipeline::new();
        world.step(&mut pipeline);
        let (mb, _) = world
            .multibody_joints
            .get_mut(self.joints[0])
            .ok_or_else(|| physics(0, "multibody missing"))?;
        let mut disp = vec![0.0; nd];
        let root = mb.root().joint().coords();
        for i in 0..3 {
            disp[i] = -root[i];
        }
        for (k, j) in self.model.joints.iter().enumerate() {
            let link = mb
                .link(self.link_ids[j.child])
                .ok_or_else(|| physics(0, "multibody link missing"))?;
            disp[self.dof_index[3 + k]] = -link.joint().coords()[2];
        }
        mb.apply_displacements(&disp);
        mb.forward_kinematics(&world.bodies, false);
        self.place_bodies(mb, &mut world.bodies);
        mb.generalized_velocity_mut().fill(0.0);
        for &h in &self.links {
            let body = &mut world.bodies[h];
            body.set_linvel(Vector::ZERO, true);
            body.set_angvel(0.0, true);
            body.reset_forces(true);
            body.reset_torques(true);
        }
        Ok(())
    }

    /// Moves every link body to its multibody link pose. `Multibody::update_rigid_bodies`
    /// would move them without flagging a position change, leaving the colliders (and the
    /// broad phase) where the template had them; `set_position` flags the change.
    fn place_bodies(&self, mb: &Multibody, bodies: &mut RigidBodySet) {
        for (i, &h) in self.links.iter().enumerate() {
            if let Some(link) = mb.link(self.link_ids[i]) {
                bodies[h].set_position(*link.local_to_world(), true);
            }
        }
    }

    /// Writes the state `x = [q; q̇]` into `world` (which must be a copy of the template).
    fn write_state(&self, world: &mut World, x: &[f64], t: usize) -> Result<()> {
        let nd = self.model.num_dofs();
        let (mb, _) = world
            .multibody_joints
            .get_mut(self.joints[0])
            .ok_or_else(|| physics(t, "multibody missing"))?;
        let mut buf = [0.0; MAX_DOFS];
        let disp = &mut buf[..nd];
        let root = mb.root().joint().coords();
        for i in 0..3 {
            disp[i] = x[i] - root[i];
        }
        for (k, j) in self.model.joints.iter().enumerate() {
            let link = mb
                .link(self.link_ids[j.child])
                .ok_or_else(|| physics(t, "multibody link missing"))?;
            disp[self.dof_index[3 + k]] = x[3 + k] - link.joint().coords()[2];
        }
        mb.apply_displacements(disp);
        mb.forward_kinematics(&world.bodies, false);
        self.place_bodies(mb, &mut world.bodies);
        {
            let mut qdot = mb.generalized_velocity_mut();
            for (i, &d) in self.dof_index.iter().enumerate() {
                qdot[d] = x[nd + i];
            }
        }
        // Rigid-body velocities are only refreshed inside step(); the drag below reads them
        // before stepping, so set them now from the body Jacobians (J q̇ summed in place, in
        // the same order as the matrix product, without a heap vector per link).
        let qdot = mb.generalized_velocity();
        for (i, &h) in self.links.iter().enumerate() {
            let jac = mb.body_jacobian(self.link_ids[i]);
            let mut v = [0.0; 3];
            for (r, vr) in v.iter_mut().enumerate() {
                for c in 0..nd {
                    *vr += jac[(r, c)] * qdot[c];
                }
            }
            let body = &mut world.bodies[h];
            body.set_linvel(Vector::new(v[0], v[1]), true);
            body.set_angvel(v[2], true);
        }
        Ok(())
    }

    /// Sets this step's external forces: fluid drag, joint torques (clamped to the torque
    /// limits) as equal and opposite body torques, and a horizontal push on the root link.
    fn apply_forces(&self, world: &mut World, u: &[f64], push_force: f64) {
        for &h in &self.links {
            let body = &mut world.bodies[h];
            body.reset_forces(false);
            body.reset_torques(false);
        }
        if let Some(drag) = self.model.drag {
            for (link, &h) in self.model.links.iter().zip(&self.links) {
                let body = &mut world.bodies[h];
                let l = link.length;
                let (sin, cos) = body.rotation().angle().sin_cos();
                let tangent = match link.axis {
                    LinkAxis::X => Vector::new(cos, sin),
                    LinkAxis::Y => Vector::new(-sin, cos),
                };
                let normal = Vector::new(-tangent.y, tangent.x);
                let v = body.linvel();
                let force = (tangent * (drag.tangential * v.dot(tangent))
                    + normal * (drag.normal * v.dot(normal)))
                    * (-l);
                // A rod of length l rotating at ω about its centre: ∫ k_n (s ω) s ds = k_n l³ ω / 12.
                let torque = -drag.normal * l * l * l / 12.0 * body.angvel();
                body.add_force(force, false);
                body.add_torque(torque, false);
            }
        }
        for (k, j) in self.model.joints.iter().enumerate() {
            let tau = u[k].clamp(-j.torque_limit, j.torque_limit);
            world.bodies[self.links[j.child]].add_torque(tau, false);
            world.bodies[self.links[j.parent]].add_torque(-tau, false);
        }
        if push_force != 0.0 {
            world.bodies[self.links[0]].add_force(Vector::new(push_force, 0.0), false);
        }
    }

    /// Reads `x = [q; q̇]` from a world that has just stepped.
    fn read_state(&self, world: &World, t: usize) -> Result<DVector<f64>> {
        let nd = self.model.num_dofs();
        let (mb, _) = world
            .multibody_joints
            .get(self.joints[0])
            .ok_or_else(|| physics(t, "multibody missing"))?;
        let mut x = DVector::zeros(2 * nd);
        // The root position is re-read from the root body at the start of every step, so the
        // body is authoritative for x, y; the root angle is the free joint's accumulated
        // coordinate (never wrapped, unlike the body rotation's angle).
        let root = world.bodies[self.links[0]].translation();
        x[0] = root.x;
        x[1] = root.y;
        x[2] = mb.root().joint().coords()[2];
        for (k, j) in self.model.joints.iter().enumerate() {
            let link = mb
                .link(self.link_ids[j.child])
                .ok_or_else(|| physics(t, "multibody link missing"))?;
            x[3 + k] = link.joint().coords()[2];
        }
        let gv = mb.generalized_velocity();
        for (i, &d) in self.dof_index.iter().enumerate() {
            x[nd + i] = gv[d];
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(physics(t, "the step produced a non-finite state"));
        }
        Ok(x)
    }

    /// One Markov step from `(x, u)` with a horizontal push force on the root: template copy,
    /// write x, apply forces, step, read. `fresh` bypasses the per-thread scratch world.
    pub fn step(
        &self,
        t: usize,
        x: &[f64],
        u: &[f64],
        push_force: f64,
        fresh: bool,
    ) -> Result<DVector<f64>> {
        let run = |world: &mut World, pipeline: &mut PhysicsPipeline| {
            self.write_state(world, x, t)?;
            self.apply_forces(world, u, push_force);
            world.step(pipeline);
            self.read_state(world, t)
        };
        if fresh { self.template.with_new_world(run) } else { self.template.with_fresh_world(run) }
    }

    /// A rollout in one world stepped continuously (x0 written once, never rewritten): the
    /// plain rapier stepping the benchmarks compare the Markov step against. `push_force(t)`
    /// gives the push at each step.
    pub fn rollout_persistent(
        &self,
        x0: &[f64],
        us: &[DVector<f64>],
        push_force: impl Fn(usize) -> f64,
    ) -> Result<Vec<DVector<f64>>> {
        self.template.with_new_world(|world, pipeline| {
            self.write_state(world, x0, 0)?;
            let mut xs = vec![DVector::from_column_slice(x0)];
            for (t, u) in us.iter().enumerate() {
                self.apply_forces(world, u.as_slice(), push_force(t));
                world.step(pipeline);
                xs.push(self.read_state(world, t)?);
            }
            Ok(xs)
        })
    }

    /// Round trip of writing and reading a state without stepping (the read-back of the
    /// written coordinates must be exact).
    pub fn write_read(&self, x: &[f64]) -> Result<DVector<f64>> {
        self.template.with_new_world(|world, _| {
            self.write_state(world, x, 0)?;
            self.read_state(world, 0)
        })
    }
}
