//! A 2-D point mass with quadratic drag that must come to rest at the origin: the analytic
//! task of the CGPS tests and of the iteration benchmark. 4 training and 2 held-out initial
//! positions.

use cgps_core::cgps::CgpsConfig;
use cgps_core::problem::{Condition, Problem, Split};
use cgps_core::sampling;
use cgps_core::trajopt;
use cgps_core::{Cost, CostDerivatives, Dynamics, InitialState, Result, TrajectoryDistribution};
use nalgebra::{DMatrix, DVector};

/// The time step (s).
pub const DT: f64 = 0.05;
/// The drag coefficient c.
pub const DRAG: f64 = 0.5;
/// T: the number of time steps.
pub const HORIZON: usize = 40;

/// p' = p + dt v, v' = v + dt (u − c |v| v): nonlinear through the drag.
pub struct PointMass;

impl Dynamics for PointMass {
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn step(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        let mut next = x.clone();
        for d in 0..2 {
            let v = x[2 + d];
            next[d] = x[d] + DT * v;
            next[2 + d] = v + DT * (u[d] - DRAG * v.abs() * v);
        }
        Ok(next)
    }
}

/// ℓ = w_u‖u‖² + w_p‖p‖² + w_v‖v‖².
pub struct ReachOrigin;

const W_U: f64 = 0.05;
const W_P: f64 = 1.0;
const W_V: f64 = 0.1;

impl Cost for ReachOrigin {
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn value(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        W_U * u.norm_squared()
            + W_P * (x[0] * x[0] + x[1] * x[1])
            + W_V * (x[2] * x[2] + x[3] * x[3])
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let mut d = CostDerivatives::zeros(4, 2);
        d.l = self.value(t, x, u);
        for i in 0..2 {
            d.l_x[i] = 2.0 * W_P * x[i];
            d.l_x[2 + i] = 2.0 * W_V * x[2 + i];
            d.l_xx[(i, i)] = 2.0 * W_P;
            d.l_xx[(2 + i, 2 + i)] = 2.0 * W_V;
            d.l_u[i] = 2.0 * W_U * u[i];
            d.l_uu[(i, i)] = 2.0 * W_U;
        }
        d
    }
}

/// The task: [`PointMass`] under [`ReachOrigin`] from 4 training and 2 held-out states.
pub struct PointMassTask {
    /// The training conditions: at rest at (±1, ±1).
    pub train: Vec<InitialState>,
    /// The held-out conditions.
    pub test: Vec<InitialState>,
}

impl Default for PointMassTask {
    fn default() -> Self {
        Self::new()
    }
}

impl PointMassTask {
    /// The 6 initial states, each with covariance 0.01 I.
    pub fn new() -> Self {
        let at = |x: f64, y: f64| {
            InitialState::new(
                DVector::from_vec(vec![x, y, 0.0, 0.0]),
                DMatrix::identity(4, 4) * 0.01,
            )
            .expect("valid initial state")
        };
        Self {
            train: vec![at(1.0, 1.0), at(-1.0, 1.0), at(-1.0, -1.0), at(1.0, -1.0)],
            test: vec![at(1.2, 0.8), at(-0.8, -1.2)],
        }
    }
}

impl Problem for PointMassTask {
    fn state_dim(&self) -> usize {
        4
    }
    fn action_dim(&self) -> usize {
        2
    }
    fn horizon(&self) -> usize {
        HORIZON
    }
    fn num_conditions(&self, split: Split) -> usize {
        match split {
            Split::Train => self.train.len(),
            Split::Test => self.test.len(),
        }
    }
    fn condition(&self, split: Split, i: usize) -> Condition<'_> {
        let initial = match split {
            Split::Train => &self.train[i],
            Split::Test => &self.test[i],
        };
        Condition { dynamics: &PointMass, cost: &ReachOrigin, initial }
    }
}

/// The initial q_i: a max-entropy distribution around the zero-action rollout, so that the
/// trajectories start far from good and the optimizer must do the work.
pub fn initial_trajectories(
    task: &PointMassTask,
    config: &CgpsConfig,
) -> Vec<TrajectoryDistribution> {
    (0..task.train.len())
        .map(|i| {
            let c = task.condition(Split::Train, i);
            let (xs, us) = sampling::rollout(c.dynamics, c.initial.mean(), HORIZON, &mut |_, _| {
                DVector::zeros(2)
            })
            .expect("rollout");
            trajopt::max_entropy_distribution(
                c.dynamics,
                c.cost,
                c.initial,
                &xs,
                &us,
                &config.traj_opt,
            )
            .expect("initial distribution")
        })
        .collect()
}
