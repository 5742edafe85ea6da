//! A training set for fitting the policy to the demonstration before the first iteration
//! (`[task.init.demo_policy]`): the controller's own actions on its noisy rollouts.
//!
//! A controller rolled out without noise visits one state per time step, and a policy fitted
//! there drifts off the gait in closed loop. With torque noise the rollouts spread around the
//! gait, and every visited state is labelled with the controller's noise-free action
//! u = g(x), so the fit sees how the controller corrects a deviation.

use cgps_core::fit::{FitData, FitGroup};
use cgps_core::{Problem, Split};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use super::Simbicon;
use crate::error::{Result, SimError, invalid};
use crate::task::Task;

/// Settings of the demonstration fit.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DemoPolicyParams {
    /// Standard deviation of the torque noise added to every joint during the rollouts, N·m.
    /// Default 30: with 10 N·m the rollouts stay so close to the gait that a 10-unit policy
    /// (with the gait features) fitted to them still falls on the four starts of
    /// `configs/walker-10.toml`; with 30 it walks on all four.
    pub noise_std: f64,
    /// Noisy rollouts per training condition (each as long as the horizon). Default 10.
    pub rollouts: usize,
    /// Seed of the noise. Default 0.
    pub seed: u64,
    /// L-BFGS iterations of the fit. Default 300.
    pub fit_iterations: u64,
    /// The standard deviation σπ of the fitted policy's actions, N·m: the fit's single group
    /// has A = σπ²·I, so the closed-form Σπ after the fit is σπ²·I. Default 30, the
    /// rollouts' noise. A q_i that follows the policy (`follow_policy`) draws its samples with
    /// this noise. On the walker the policy's KL from such a q_i, at q_i's own samples, is
    /// 209 nats per step with σπ = 30 and 14,916 with σπ = 3 (condition 0 of
    /// `configs/walker-10.toml` with gait features): over the samples' spread the policy is
    /// far from its own linearization.
    pub policy_std: f64,
    /// Replace the tracked initial q_i by distributions that follow the fitted policy (its
    /// own linearization along its rollout, `cgps_core::trajopt::policy_distribution`), so
    /// that q and π agree from the start. Default false: the q_i track the demonstration.
    pub follow_policy: bool,
}

impl Default for DemoPolicyParams {
    fn default() -> Self {
        Self {
            noise_std: 30.0,
            policy_std: 30.0,
            rollouts: 10,
            seed: 0,
            fit_iterations: 300,
            follow_policy: false,
        }
    }
}

impl DemoPolicyParams {
    /// Checks: noise finite and ≥ 0, at least one rollout and one fit iteration.
    pub fn validate(&self) -> Result<()> {
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(invalid(
                "init.demo_policy.noise_std",
                format!("must be finite and >= 0, got {}", self.noise_std),
            ));
        }
        if !(self.policy_std.is_finite() && self.policy_std > 0.0) {
            return Err(invalid(
                "init.demo_policy.policy_std",
                format!("must be finite and > 0, got {}", self.policy_std),
            ));
        }
        if self.rollouts == 0 {
            return Err(invalid("init.demo_policy.rollouts", "must be at least 1"));
        }
        if self.fit_iterations == 0 {
            return Err(invalid("init.demo_policy.fit_iterations", "must be at least 1"));
        }
        Ok(())
    }
}

/// The training set: on every training condition, `params.rollouts` rollouts of the
/// demonstration controller from the mean of p(x_1) with N(0, noise_std²) added to every
/// torque; each state the robot visits while still upright (the success test's height and
/// angle bounds) is labelled with the controller's noise-free action. One weight group,
/// λ = 1 and A = policy_std²·I.
pub fn demo_policy_data(task: &Task, params: &DemoPolicyParams) -> Result<FitData> {
    params.validate()?;
    let model = task.model();
    let horizon = task.spec().horizon();
    let bounds = &task.spec().success;
    let (mut states, mut labels) = (Vec::new(), Vec::new());
    for i in 0..task.spec().train.len() {
        let dynamics = task.dynamics(Split::Train, i)?;
        let cost = task.cost(Split::Train, i)?;
        let x0 = task.initial(Split::Train, i)?.mean().clone();
        for r in 0..params.rollouts {
            let stream = params.seed ^ ((i as u64) << 32 | r as u64).wrapping_mul(0x9E37_79B9);
            let mut rng = ChaCha12Rng::seed_from_u64(stream);
            let mut controller =
                Simbicon::new(task.spec().demo.clone(), model.clone(), dynamics.terrain().clone())?;
            let mut x = x0.clone();
            for t in 0..horizon {
                let upright = cost.height_above_ground(&x) >= bounds.min_height
                    && x[2].abs() <= bounds.max_torso_angle;
                if !upright {
                    break;
                }
                let u = controller.action(&x);
                let noisy = DVector::from_fn(u.len(), |j, _| {
                    let z: f64 = StandardNormal.sample(&mut rng);
                    u[j] + params.noise_std * z
                });
                states.push(x.clone());
                labels.push(u);
                if t + 1 < horizon {
                    x = dynamics.try_step(t, &x, &noisy)?;
                }
            }
        }
    }
    if states.is_empty() {
        return Err(SimError::InvalidParameter {
            name: "init.demo_policy".into(),
            reason: "no condition starts upright, so there is nothing to fit".into(),
        });
    }
    let (n, m) = (Problem::state_dim(task), model.action_dim());
    let xs = DMatrix::from_fn(states.len(), n, |r, c| states[r][c]);
    let ys = DMatrix::from_fn(labels.len(), m, |r, c| labels[r][c]);
    let a_inv = DMatrix::identity(m, m) / (params.policy_std * params.policy_std);
    Ok(FitData::new(xs, ys, vec![0; labels.len()], vec![FitGroup { lambda: 1.0, a_inv }])?)
}
