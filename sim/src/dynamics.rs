//! [`RobotDynamics`]: a robot on its ground (and push) as a `cgps_core::Dynamics`.

use std::sync::Arc;

use cgps_core::Dynamics;
use nalgebra::DVector;

use crate::articulation::Articulation;
use crate::error::{Result, SimError};
use crate::push::PushSpec;
use crate::robots::RobotModel;
use crate::terrain::Terrain;

/// One condition's real dynamics x_{t+1} = f_t(x_t, u_t): a rapier step from a fresh copy of
/// the template world, so f is an exact, deterministic function of (t, x, u) (`t` only
/// matters through the push). Actions beyond the torque limits are clamped.
///
/// Cloning is cheap: the template is shared.
#[derive(Clone)]
pub struct RobotDynamics {
    robot: Arc<Articulation>,
    terrain: Terrain,
    push: Option<PushSpec>,
    dt: f64,
}

impl RobotDynamics {
    /// Builds the template world of `model` on `terrain` (ignored by robots without ground
    /// contact) with time step `dt`, s.
    pub fn new(
        model: RobotModel,
        terrain: Terrain,
        push: Option<PushSpec>,
        dt: f64,
    ) -> Result<Self> {
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.1) {
            return Err(crate::error::invalid("dt", format!("must be in (0, 0.1] s, got {dt}")));
        }
        let robot = Arc::new(Articulation::build(model, Some(&terrain), dt)?);
        Ok(Self { robot, terrain, push, dt })
    }

    /// The robot's kinematic description.
    pub fn model(&self) -> &RobotModel {
        &self.robot.model
    }

    /// The ground profile.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// The push, if this condition has one.
    pub fn push(&self) -> Option<&PushSpec> {
        self.push.as_ref()
    }

    /// The time step, s.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The push force at step `t`, N.
    pub fn push_force(&self, t: usize) -> f64 {
        self.push.map_or(0.0, |p| p.force_at(t, self.dt))
    }

    fn check(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<()> {
        let (n, m) = (self.robot.model.state_dim(), self.robot.model.action_dim());
        if x.len() != n {
            return Err(SimError::DimensionMismatch {
                what: "x".into(),
                expected: n,
                got: x.len(),
            });
        }
        if u.len() != m {
            return Err(SimError::DimensionMismatch {
                what: "u".into(),
                expected: m,
                got: u.len(),
            });
        }
        if x.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite { what: "x".into(), t });
        }
        if u.iter().any(|v| !v.is_finite()) {
            return Err(SimError::NonFinite { what: "u".into(), t });
        }
        Ok(())
    }

    /// One step through this thread's cached scratch world (what [`Dynamics::step`] does).
    pub fn try_step(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        self.check(t, x, u)?;
        self.robot.step(t, x.as_slice(), u.as_slice(), self.push_force(t), false)
    }

    /// The same step in a brand-new world and pipeline, bypassing every cache: the reference
    /// the Markov tests compare [`Self::try_step`] against.
    pub fn step_in_new_world(
        &self,
        t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Result<DVector<f64>> {
        self.check(t, x, u)?;
        self.robot.step(t, x.as_slice(), u.as_slice(), self.push_force(t), true)
    }

    /// Rolls out `us` from `x0` in one continuously stepped world, as a plain rapier
    /// simulation would: not Markov in x (contact and island state carry over), but the raw
    /// physics cost the benchmarks measure the Markov step's overhead against.
    pub fn rollout_persistent(
        &self,
        x0: &DVector<f64>,
        us: &[DVector<f64>],
    ) -> Result<Vec<DVector<f64>>> {
        for (t, u) in us.iter().enumerate() {
            self.check(t, x0, u)?;
        }
        self.robot.rollout_persistent(x0.as_slice(), us, |t| self.push_force(t))
    }

    /// Writes `x` into a new world and reads it back without stepping.
    pub fn write_read(&self, x: &DVector<f64>) -> Result<DVector<f64>> {
        let u = DVector::zeros(self.robot.model.action_dim());
        self.check(0, x, &u)?;
        self.robot.write_read(x.as_slice())
    }

    /// Rolls out `us` from `x0`: returns x_0..x_T (one more state than actions).
    pub fn rollout(&self, x0: &DVector<f64>, us: &[DVector<f64>]) -> Result<Vec<DVector<f64>>> {
        let mut xs = Vec::with_capacity(us.len() + 1);
        xs.push(x0.clone());
        for (t, u) in us.iter().enumerate() {
            let next = self.try_step(t, &xs[t], u)?;
            xs.push(next);
        }
        Ok(xs)
    }
}

impl Dynamics for RobotDynamics {
    fn state_dim(&self) -> usize {
        self.robot.model.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.robot.model.action_dim()
    }

    fn step(
        &self,
        t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> cgps_core::Result<DVector<f64>> {
        self.try_step(t, x, u).map_err(Into::into)
    }
}
