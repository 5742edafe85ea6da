//! The task cost ℓ(x, u) = w_u ‖u‖² + w_v (v_x − v_x*)² + w_h (p_y − p_y*)² (+ w_a θ²).
//!
//! v_x is the root's horizontal velocity and p_y the root's height. On uneven terrain p_y is
//! measured above the ground directly below the root, p_y = y − h(x): an absolute height
//! target would punish walking uphill. h is piecewise linear, so the derivatives below are
//! exact everywhere except on the break points (where the right-hand slope is used).
//!
//! The walker adds w_a θ² on the torso angle θ: the paper's cost keeps the torso up only
//! through the height term, and a small angle term makes the DDP tracking of the
//! demonstration (and the policy's targets) prefer upright gaits. It is 0 for the swimmer.

use cgps_core::{Cost, CostDerivatives};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::{Result, invalid};
use crate::terrain::Terrain;

/// Weights and targets of the cost. Defaults are per robot:
/// [`CostParams::swimmer_default`], [`CostParams::walker_default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CostParams {
    /// w_u, weight of ‖u‖², 1/(N·m)².
    pub w_u: f64,
    /// w_v, weight of the velocity error, (s/m)².
    pub w_v: f64,
    /// v_x*, target forward velocity of the root, m/s.
    pub target_velocity: f64,
    /// w_h, weight of the height error, 1/m².
    pub w_h: f64,
    /// p_y*, target root height above the ground, m.
    pub target_height: f64,
    /// w_a, weight of the squared root angle, 1/rad².
    pub w_a: f64,
}

impl Default for CostParams {
    fn default() -> Self {
        Self::walker_default()
    }
}

impl CostParams {
    /// Swimmer: w_u = 2e-4, w_v = 1, v_x* = 0.4 m/s (about 40% of a body length per second,
    /// a brisk cruise the default 3-link swimmer reaches with torques well inside its limits),
    /// no height or angle terms (it floats).
    pub fn swimmer_default() -> Self {
        Self { w_u: 2e-4, w_v: 1.0, target_velocity: 0.4, w_h: 0.0, target_height: 0.0, w_a: 0.0 }
    }

    /// Walker: w_u = 1e-4, w_v = 1, v_x* = 1 m/s, w_h = 10, p_y* = 1.15 m (about 8 cm below
    /// the straight-legged standing height of the default walker, as in a walking gait), w_a = 1.
    pub fn walker_default() -> Self {
        Self { w_u: 1e-4, w_v: 1.0, target_velocity: 1.0, w_h: 10.0, target_height: 1.15, w_a: 1.0 }
    }

    /// Checks that weights are >= 0 and everything is finite.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("cost.w_u", self.w_u),
            ("cost.w_v", self.w_v),
            ("cost.w_h", self.w_h),
            ("cost.w_a", self.w_a),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(invalid(name, format!("must be finite and >= 0, got {v}")));
            }
        }
        for (name, v) in [
            ("cost.target_velocity", self.target_velocity),
            ("cost.target_height", self.target_height),
        ] {
            if !v.is_finite() {
                return Err(invalid(name, "must be finite"));
            }
        }
        Ok(())
    }
}

/// The cost of one condition, for a robot with `dofs` generalized coordinates.
#[derive(Debug, Clone)]
pub struct TaskCost {
    params: CostParams,
    n: usize,
    physical_n: usize,
    m: usize,
    terrain: Terrain,
}

impl TaskCost {
    /// State layout as in [`crate::robots::RobotModel`]: x[0] root x, x[1] root y, x[2] root
    /// angle, x[dofs] root x velocity.
    pub fn new(params: CostParams, n: usize, m: usize, terrain: Terrain) -> Self {
        Self { params, n, m, physical_n: n, terrain }
    }

    /// The parameters.
    pub fn params(&self) -> &CostParams {
        &self.params
    }

    /// The same cost on a state extended past the physical state (the walker's gait
    /// features): `n` ≥ the physical dimension; the extra entries carry no cost.
    pub fn with_state_dim(mut self, n: usize) -> Self {
        debug_assert!(n >= self.physical_n);
        self.n = n;
        self
    }

    fn vx_index(&self) -> usize {
        self.physical_n / 2
    }

    /// The root height above the ground below it, p_y = y − h(x).
    pub fn height_above_ground(&self, x: &DVector<f64>) -> f64 {
        x[1] - self.terrain.height(x[0])
    }
}

impl Cost for TaskCost {
    fn state_dim(&self) -> usize {
        self.n
    }

    fn action_dim(&self) -> usize {
        self.m
    }

    fn value(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let p = &self.params;
        let ev = x[self.vx_index()] - p.target_velocity;
        let eh = self.height_above_ground(x) - p.target_height;
        p.w_u * u.norm_squared() + p.w_v * ev * ev + p.w_h * eh * eh + p.w_a * x[2] * x[2]
    }

    /// A sum of squares with weights that [`CostParams::validate`] keeps ≥ 0.
    fn non_negative(&self) -> bool {
        let p = &self.params;
        [p.w_u, p.w_v, p.w_h, p.w_a].iter().all(|w| *w >= 0.0)
    }

    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let p = &self.params;
        let mut d = CostDerivatives::zeros(self.n, self.m);
        d.l = self.value(t, x, u);
        d.l_u = u * (2.0 * p.w_u);
        for i in 0..self.m {
            d.l_uu[(i, i)] = 2.0 * p.w_u;
        }
        let iv = self.vx_index();
        d.l_x[iv] = 2.0 * p.w_v * (x[iv] - p.target_velocity);
        d.l_xx[(iv, iv)] = 2.0 * p.w_v;
        // e_h = y − h(x_0) − p*, ∂e_h/∂x_0 = −s, ∂e_h/∂y = 1, with s = h'(x_0) constant per segment.
        let eh = self.height_above_ground(x) - p.target_height;
        let s = self.terrain.slope(x[0]);
        d.l_x[1] += 2.0 * p.w_h * eh;
        d.l_x[0] += -2.0 * p.w_h * eh * s;
        d.l_xx[(1, 1)] += 2.0 * p.w_h;
        d.l_xx[(0, 0)] += 2.0 * p.w_h * s * s;
        d.l_xx[(0, 1)] += -2.0 * p.w_h * s;
        d.l_xx[(1, 0)] += -2.0 * p.w_h * s;
        d.l_x[2] += 2.0 * p.w_a * x[2];
        d.l_xx[(2, 2)] += 2.0 * p.w_a;
        d
    }
}
