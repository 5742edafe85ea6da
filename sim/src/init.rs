//! Initial trajectory distributions q_i(τ) for the training conditions (Section 4 of the
//! paper), started as the robot asks ([`crate::robots::Robot::initialization`]); the settings
//! are [`crate::spec::InitParams`].
//!
//! - Travelling wave (the swimmer): unconstrained iLQG from rest on the task cost finds a
//!   swimming gait; its nominal trajectory becomes q(τ) through the maximum-entropy (λ = 0)
//!   solution. The initial actions are a travelling wave of torques, not zero: a straight
//!   chain at rest is a stationary point of the cost (torques change its forward velocity
//!   only to second order), so iLQG started at zero torques never leaves it. The wave runs
//!   from head to tail, which swims forward, and is a cosine: the joints integrate torque
//!   against drag, and a sine's nonzero running mean would drive them into their limits
//!   (where the dynamics are not smooth).
//! - Demonstration (the walker): a rollout of the SIMBICON controller is a walking
//!   demonstration; DDP on the task cost plus a tracking term ‖x − x_demo‖² and
//!   ‖u − u_demo‖², started from the demo actions, turns it into a locally optimal trajectory
//!   near the demonstration, and the maximum-entropy solution of that same cost gives q(τ)
//!   (so the gains K_t are the DDP tracking gains, which keep samples of q near the walking
//!   gait).

use cgps_core::ilqg::{self, IlqgSolution};
use cgps_core::trajopt;
use cgps_core::{Cost, CostDerivatives, Split, TrajectoryDistribution};
use nalgebra::DVector;
use rayon::prelude::*;

use crate::demo::demo_rollout;
use crate::error::Result;
use crate::robots::Initialization;
use crate::task::Task;

/// The task cost plus w_x ‖x − x_ref,t‖² + w_u ‖u − u_ref,t‖²: the cost DDP tracks a
/// demonstration with. Exact derivatives.
pub struct TrackingCost<'a> {
    /// The task cost ℓ_t.
    pub base: &'a dyn Cost,
    /// Reference states, one per time step.
    pub x_ref: &'a [DVector<f64>],
    /// Reference actions, one per time step.
    pub u_ref: &'a [DVector<f64>],
    /// w_x.
    pub w_x: f64,
    /// w_u.
    pub w_u: f64,
}

impl TrackingCost<'_> {
    fn refs(&self, t: usize) -> (&DVector<f64>, &DVector<f64>) {
        // Beyond the reference (never within the horizon it was built for) the last entry holds.
        let tx = t.min(self.x_ref.len() - 1);
        let tu = t.min(self.u_ref.len() - 1);
        (&self.x_ref[tx], &self.u_ref[tu])
    }
}

impl Cost for TrackingCost<'_> {
    fn state_dim(&self) -> usize {
        self.base.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.base.action_dim()
    }

    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let (xr, ur) = self.refs(t);
        self.base.value(t, x, u)
            + self.w_x * (x - xr).norm_squared()
            + self.w_u * (u - ur).norm_squared()
    }

    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let (xr, ur) = self.refs(t);
        let mut d = self.base.derivatives(t, x, u);
        d.l = self.value(t, x, u);
        d.l_x += (x - xr) * (2.0 * self.w_x);
        d.l_u += (u - ur) * (2.0 * self.w_u);
        for i in 0..x.len() {
            d.l_xx[(i, i)] += 2.0 * self.w_x;
        }
        for i in 0..u.len() {
            d.l_uu[(i, i)] += 2.0 * self.w_u;
        }
        d
    }
}

/// One training condition's initialization: q(τ) and the optimizer's record.
#[derive(Debug, Clone)]
pub struct InitialTrajectory {
    /// The initial trajectory distribution.
    pub q: TrajectoryDistribution,
    /// The iLQG / DDP solution q was built around.
    pub solution: IlqgSolution,
    /// Walker: the demonstration's states (empty for the swimmer).
    pub demo_x: Vec<DVector<f64>>,
}

impl Task {
    /// q_i(τ) for every training condition, in order, calling `done(i, init, seconds)` as each
    /// condition finishes (from the thread that optimized it, in no fixed order): the walker's
    /// tracking takes minutes, and this lets the caller show progress. The conditions are
    /// optimized in parallel; each is independent of the others, so the result does not depend
    /// on the number of threads.
    pub fn initial_trajectories(
        &self,
        done: impl Fn(usize, &InitialTrajectory, f64) + Sync,
    ) -> Result<Vec<TrajectoryDistribution>> {
        (0..self.spec().train.len())
            .into_par_iter()
            .map(|i| {
                let start = std::time::Instant::now();
                let init = self.initial_trajectory(i)?;
                done(i, &init, start.elapsed().as_secs_f64());
                Ok(init.q)
            })
            .collect()
    }

    /// The initialization of training condition `i` (see the module documentation).
    pub fn initial_trajectory(&self, i: usize) -> Result<InitialTrajectory> {
        let params = &self.spec().init;
        let horizon = self.spec().horizon();
        let dynamics = self.dynamics(Split::Train, i)?;
        let cost = self.cost(Split::Train, i)?;
        let initial = self.initial(Split::Train, i)?;
        let x0 = initial.mean();
        match self.robot().initialization() {
            Initialization::TravellingWave => {
                let m = self.model().action_dim();
                let omega = 2.0 * std::f64::consts::PI / params.wave_period;
                // Joint k lags joint k − 1 by a quarter period: a wave running from head to tail.
                // A cosine torque bends each joint as a sine around 0 (no drift to the limits).
                let u0: Vec<DVector<f64>> = (0..horizon)
                    .map(|t| {
                        let time = t as f64 * self.dt();
                        DVector::from_fn(m, |k, _| {
                            params.wave_amplitude
                                * (omega * time - k as f64 * std::f64::consts::FRAC_PI_2).cos()
                        })
                    })
                    .collect();
                let solution = ilqg::optimize(dynamics, cost, x0, &u0, &params.ilqg)?;
                let q = trajopt::max_entropy_distribution(
                    dynamics,
                    cost,
                    initial,
                    &solution.x,
                    &solution.u,
                    &params.traj_opt,
                )?;
                Ok(InitialTrajectory { q, solution, demo_x: vec![] })
            }
            Initialization::Demonstration => {
                let demo = demo_rollout(self, Split::Train, i, horizon)?;
                let tracking = TrackingCost {
                    base: cost,
                    x_ref: &demo.x,
                    u_ref: &demo.u,
                    w_x: params.tracking_state_weight,
                    w_u: params.tracking_action_weight,
                };
                let solution = ilqg::optimize(dynamics, &tracking, x0, &demo.u, &params.ilqg)?;
                let q = trajopt::max_entropy_distribution(
                    dynamics,
                    &tracking,
                    initial,
                    &solution.x,
                    &solution.u,
                    &params.traj_opt,
                )?;
                Ok(InitialTrajectory { q, solution, demo_x: demo.x })
            }
        }
    }
}
