//! [`RobotDynamics`]: a robot on its ground (and push) as a `cgps_core::Dynamics`.
//!
//! With gait features (a walker option, [`RobotDynamics::with_gait_features`]) the state is
//! the physical state followed by [`GAIT_FEATURES`] entries read from it after every step: the
//! stance leg (−1 for leg 0, +1 for leg 1), the Strike weight α and the distance d from the
//! stance ankle to the centre of mass, as the demonstration controller reads them
//! ([`Simbicon::gait`]). The step ignores the incoming feature entries and recomputes them from
//! the new physical state, so the dynamics stay a Markov function of the physical state; the
//! policy sees the features as inputs like any other state entry.

use std::sync::Arc;

use cgps_core::Dynamics;
use nalgebra::DVector;

use crate::articulation::Articulation;
use crate::error::{Result, SimError};
use crate::push::PushSpec;
use crate::robots::RobotModel;
use crate::simbicon::{Simbicon, SimbiconParams};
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
    gait: Option<Arc<Simbicon>>,
}

/// How many entries gait features append to the walker's state: stance leg, Strike weight, d.
pub const GAIT_FEATURES: usize = 3;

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
        Ok(Self { robot, terrain, push, dt, gait: None })
    }

    /// The same dynamics with the state extended by the gait features (see the module
    /// documentation), read with the demonstration controller's `params`. Walker only.
    pub fn with_gait_features(mut self, params: SimbiconParams) -> Result<Self> {
        let reader = Simbicon::new(params, self.robot.model.clone(), self.terrain.clone())?;
        self.gait = Some(Arc::new(reader));
        Ok(self)
    }

    /// The physical state dimension: 2 × dofs, without gait features.
    pub fn physical_state_dim(&self) -> usize {
        self.robot.model.state_dim()
    }

    /// The full state for the physical state `physical` (its first
    /// [`Self::physical_state_dim`] entries; any others are ignored): the physical state, then
    /// the gait features if this dynamics has them.
    pub fn observe(&self, physical: &[f64]) -> DVector<f64> {
        let n = self.physical_state_dim();
        let x = DVector::from_column_slice(&physical[..n]);
        match &self.gait {
            None => x,
            Some(reader) => {
                let features = reader.gait(&x).features();
                DVector::from_iterator(n + GAIT_FEATURES, x.iter().copied().chain(features))
            }
        }
    }

    /// The robot's kinematic description.
    pub fn model(&self) -> &RobotModel {
        &self.robot.model
    }

    /// The ground profile.
    pub fn terrain(&self) -> &Terrain {
        &self.terrain
    }

    /// The same robot on the same ground with no push: the walking the push interrupts.
    /// Cheap: the template world is shared.
    pub fn without_push(&self) -> Self {
        Self { push: None, ..self.clone() }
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
        let (n, m) = (Dynamics::state_dim(self), self.robot.model.action_dim());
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
        let next = self.robot.step(t, self.physical(x), u.as_slice(), self.push_force(t), false)?;
        Ok(self.extend(next))
    }

    /// The physical part of a full state.
    fn physical<'a>(&self, x: &'a DVector<f64>) -> &'a [f64] {
        &x.as_slice()[..self.physical_state_dim()]
    }

    /// A physical state read from the world, with the gait features appended if configured.
    fn extend(&self, physical: DVector<f64>) -> DVector<f64> {
        if self.gait.is_some() { self.observe(physical.as_slice()) } else { physical }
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
        let next = self.robot.step(t, self.physical(x), u.as_slice(), self.push_force(t), true)?;
        Ok(self.extend(next))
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
        let xs = self.robot.rollout_persistent(self.physical(x0), us, |t| self.push_force(t))?;
        Ok(xs.into_iter().map(|x| self.extend(x)).collect())
    }

    /// Writes `x` into a new world and reads it back without stepping.
    pub fn write_read(&self, x: &DVector<f64>) -> Result<DVector<f64>> {
        let u = DVector::zeros(self.robot.model.action_dim());
        self.check(0, x, &u)?;
        self.robot.write_read(self.physical(x)).map(|x| self.extend(x))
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
        self.physical_state_dim() + if self.gait.is_some() { GAIT_FEATURES } else { 0 }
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
