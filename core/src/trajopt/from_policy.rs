//! The trajectory distribution that follows a policy: q(τ) of the policy's own linearization
//! along its deterministic rollout.

use nalgebra::DMatrix;

use crate::dynamics::Dynamics;
use crate::error::{CoreError, Result};
use crate::linearize::linearize;
use crate::policy_linearization::PolicyLinearization;
use crate::sampling::rollout;
use crate::trajectory::{InitialState, TrajectoryDistribution, TrajectoryParts};

use super::covariance::{CovarianceWorkspace, forward_s};
use super::params::TrajOptParams;

/// q(τ) with the policy's controller: the nominal (x̂, û) is the deterministic rollout
/// u_t = μπ(x_t) from the mean of p(x_1) on the real dynamics; K_t = μπ_x(x̂_t), A_t = Σπ,
/// and S_t propagated forward through the dynamics linearized along that rollout (with the
/// params' finite differences and dynamics noise).
///
/// Such a q agrees with π to first order: its KL from π is only the policy's curvature off
/// the nominal. A run whose policy was fitted to a demonstration can start its q_i from here,
/// so that the first fit to the q_i reproduces the policy rather than another controller.
pub fn policy_distribution(
    dynamics: &dyn Dynamics,
    policy: &dyn PolicyLinearization,
    initial: &InitialState,
    horizon: usize,
    params: &TrajOptParams,
) -> Result<TrajectoryDistribution> {
    params.validate()?;
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    if policy.state_dim() != n || policy.action_dim() != m || initial.mean().len() != n {
        return Err(CoreError::DimensionMismatch {
            what: "policy / initial state vs dynamics".into(),
            expected: format!("n = {n}, m = {m}"),
            got: format!(
                "policy n = {}, m = {}, initial n = {}",
                policy.state_dim(),
                policy.action_dim(),
                initial.mean().len()
            ),
        });
    }
    let (x_hat, u_hat) = rollout(dynamics, initial.mean(), horizon, &mut |_, x| policy.mean(x))?;
    let noise = DMatrix::identity(n, n) * params.noise_variance;
    let lin = linearize(dynamics, &x_hat, &u_hat, &params.fd, &noise)?;
    let big_k: Vec<DMatrix<f64>> = x_hat.iter().map(|x| policy.mean_jacobian(x)).collect();
    let a_cov = vec![policy.covariance(); horizon];
    let mut s_cov = vec![DMatrix::zeros(n, n); horizon];
    let mut ws = CovarianceWorkspace::new(n, m, horizon);
    forward_s(&lin, initial.cov(), &big_k, &a_cov, &mut s_cov, &mut ws);
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat,
        u_hat,
        big_k,
        a_cov,
        s_cov,
        initial: initial.clone(),
    })
}
