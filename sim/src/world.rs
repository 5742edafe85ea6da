//! The rapier world, its immutable template, and the per-thread scratch worlds that make a step
//! an exact function of (x, u).
//!
//! Why a template: rapier keeps state besides the bodies' poses and velocities (contact
//! manifolds, broad-phase pairs, island lists, solver workspaces). If a step reused a world
//! that had already stepped, the next state would depend on that history and finite
//! differences would lie. So every step starts from a copy of the template — a world that has
//! never stepped — into which the state is written.
//!
//! Why per-thread scratch worlds: linearization calls `step` from several threads at once.
//! Each thread keeps one scratch world (and one `PhysicsPipeline`) per template and overwrites
//! it from the template at each step, which reuses its allocations instead of building a new
//! world every time. A `RefCell` in a `thread_local!` is enough: a scratch world is never
//! shared between threads, and no step re-enters another step.

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};

use rapier2d_f64::prelude::*;

/// Everything rapier steps, except the `PhysicsPipeline` (a workspace, kept per thread).
#[derive(Clone)]
pub(crate) struct World {
    pub params: IntegrationParameters,
    pub gravity: Vector,
    pub islands: IslandManager,
    pub broad_phase: DefaultBroadPhase,
    pub narrow_phase: NarrowPhase,
    pub bodies: RigidBodySet,
    pub colliders: ColliderSet,
    pub impulse_joints: ImpulseJointSet,
    pub multibody_joints: MultibodyJointSet,
    pub soft_bodies: SoftBodySet,
    pub ccd: CCDSolver,
}

impl World {
    /// An empty world with the integration parameters that make a step Markov.
    pub fn new(gravity: Vector, dt: f64, solver_iterations: usize) -> Self {
        let params = IntegrationParameters {
            dt,
            num_solver_iterations: solver_iterations,
            // Contact recycling and warm starting carry contact impulses from the previous step
            // into the next one: hidden state that changed next states by up to 1.1 in a
            // prototype. Off, the next state depends only on the written state.
            contact_recycling: false,
            warmstart_coefficient: 0.0,
            ..IntegrationParameters::default()
        };
        Self {
            params,
            gravity,
            islands: IslandManager::new(),
            broad_phase: DefaultBroadPhase::default(),
            narrow_phase: NarrowPhase::new(),
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            ccd: CCDSolver::new(),
        }
    }

    /// One rapier step of `params.dt`.
    pub fn step(&mut self, pipeline: &mut PhysicsPipeline) {
        pipeline.step(
            self.gravity,
            &self.params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd,
            &(),
            &(),
        );
    }
}

impl World {
    /// Makes this world (a scratch copy of `template` that may have stepped since) equal to
    /// `template` again, for everything a step can read.
    ///
    /// Every part is cloned anew except the multibody `multibody` (the robot), whose joints
    /// alone are copied back in place. A multibody's state is its joints' coordinates and
    /// rotations and its generalized velocities; everything else in it (link poses and
    /// shifts, Jacobians, mass matrices and their factorizations, accelerations, solver ids)
    /// is recomputed from those by the forward kinematics of the state write and by each
    /// step before it is read, and the velocities are all overwritten by the state write. So
    /// the step that follows sees the template's multibody exactly, while the dozens of
    /// matrices it owns keep their allocations (its clone and drop were the largest part of
    /// the template copy). The Markov tests compare this path bitwise with a brand-new copy.
    fn reset_from(&mut self, template: &World, multibody: Option<MultibodyJointHandle>) {
        let in_place = multibody.and_then(|h| {
            let (from, _) = template.multibody_joints.get(h)?;
            let (to, _) = self.multibody_joints.get_mut(h)?;
            if from.num_links() != to.num_links() {
                return None;
            }
            for (l, link) in from.links().enumerate() {
                to.link_mut(l)?.joint = link.joint;
            }
            to.generalized_velocity_mut().copy_from(&from.generalized_velocity());
            Some(())
        });
        if in_place.is_none() {
            self.multibody_joints = template.multibody_joints.clone();
        }
        self.params = template.params;
        self.gravity = template.gravity;
        self.islands = template.islands.clone();
        self.broad_phase = template.broad_phase.clone();
        self.narrow_phase = template.narrow_phase.clone();
        self.bodies = template.bodies.clone();
        self.colliders = template.colliders.clone();
        self.impulse_joints = template.impulse_joints.clone();
        self.soft_bodies = template.soft_bodies.clone();
        self.ccd = template.ccd.clone();
    }
}

/// A world that has never stepped, from which every step starts.
pub(crate) struct WorldTemplate {
    /// Identifies this template in the per-thread caches.
    id: u64,
    world: World,
    /// The robot's multibody, reset in place by [`World::reset_from`].
    multibody: Option<MultibodyJointHandle>,
}

static NEXT_TEMPLATE_ID: AtomicU64 = AtomicU64::new(1);

/// How many templates each thread keeps a scratch world for. A task has a few conditions
/// (terrains); beyond this the least recently used scratch world is dropped.
const SCRATCH_WORLDS_PER_THREAD: usize = 16;

struct Scratch {
    id: u64,
    world: World,
    pipeline: PhysicsPipeline,
}

thread_local! {
    static SCRATCH: RefCell<Vec<Scratch>> = const { RefCell::new(Vec::new()) };
}

impl WorldTemplate {
    /// Freezes `world` as a template; `multibody` is the robot's multibody in it, if any.
    pub fn new(world: World, multibody: Option<MultibodyJointHandle>) -> Self {
        Self { id: NEXT_TEMPLATE_ID.fetch_add(1, Ordering::Relaxed), world, multibody }
    }

    /// Runs `f` on this thread's scratch world after resetting it to the template.
    pub fn with_fresh_world<R>(&self, f: impl FnOnce(&mut World, &mut PhysicsPipeline) -> R) -> R {
        SCRATCH.with(|cell| {
            let mut cache = cell.borrow_mut();
            let pos = match cache.iter().position(|s| s.id == self.id) {
                Some(pos) => {
                    cache[pos].world.reset_from(&self.world, self.multibody);
                    pos
                }
                None => {
                    if cache.len() >= SCRATCH_WORLDS_PER_THREAD {
                        cache.remove(0);
                    }
                    cache.push(Scratch {
                        id: self.id,
                        world: self.world.clone(),
                        pipeline: PhysicsPipeline::new(),
                    });
                    cache.len() - 1
                }
            };
            // Most recently used last, so eviction drops the least recently used (a rotation
            // only when this template was not already the last one used: a Scratch is large).
            let last = cache.len() - 1;
            if pos != last {
                cache[pos..].rotate_left(1);
            }
            let scratch = &mut cache[last];
            f(&mut scratch.world, &mut scratch.pipeline)
        })
    }

    /// Runs `f` on a brand-new copy of the template and a brand-new pipeline, bypassing the
    /// per-thread cache (the reference the Markov tests compare the cached path against).
    pub fn with_new_world<R>(&self, f: impl FnOnce(&mut World, &mut PhysicsPipeline) -> R) -> R {
        let mut world = self.world.clone();
        let mut pipeline = PhysicsPipeline::new();
        f(&mut world, &mut pipeline)
    }
}
