//! A training set for fitting the policy to the demonstration before the first iteration
//! (`[task.init.demo_policy]`): the controller's own actions on its noisy rollouts.
//!
//! A controller rolled out without noise visits one state per time step, and a policy fitted
//! there drifts off the gait in closed loop. With torque noise the rollouts spread around the
//! gait, and every visited state is labelled with the controller's noise-free action
//! u = g(x), so the fit sees how the controller corrects a deviation.

use crate::error::{Result, SimError};
use crate::robots::walker::state;
use crate::simbicon::Simbicon;
use crate::spec::DemoPolicyParams;
use crate::task::Task;
use cgps_core::fit::{FitData, FitGroup};
use cgps_core::{Problem, Split};
use nalgebra::{DMatrix, DVector};
use rand::SeedableRng;
use rand_chacha::ChaCha12Rng;
use rand_distr::{Distribution, StandardNormal};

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
                    && x[state::TORSO_ANGLE].abs() <= bounds.max_torso_angle;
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
