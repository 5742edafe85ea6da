//! The policy terms of the Lagrangian: μπ_t, μπ_x,t and Σπ, by Laplace (linearization at
//! x̂_t) or by Monte-Carlo averages over x_ti ~ N(x̂_t, S_t) (Section 3.1).
//!
//! Monte Carlo fits the affine model μπ(x) ≈ μ̄ + μ̄_x (x − x̄) to the samples, with μ̄ and μ̄_x
//! the sample averages of μπ(x_ti) and μπ_x(x_ti) and x̄ the sample mean, and evaluates it at
//! the nominal: μπ_t = μ̄ + μ̄_x (x̂_t − x̄). The correction by (x̂_t − x̄) removes the sampling
//! noise of x̄ for the part of the policy that is linear, so a linear policy gives exactly the
//! Laplace terms, and only the policy's curvature over q(x_t) changes the result.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::check;
use crate::error::{CoreError, Result};
use crate::policy_linearization::PolicyLinearization;
use crate::rng::Rng;
use crate::sampling::{gaussian_factor, standard_normal};

/// μπ_t (absolute, to compare with û_t), μπ_x,t and the floored Σπ, for every time step.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyTerms {
    /// μπ at x̂_t (Laplace) or its Monte-Carlo counterpart, T of length m.
    pub mu: Vec<DVector<f64>>,
    /// μπ_x at x̂_t (Laplace) or its Monte-Carlo average, T of m×n.
    pub mu_x: Vec<DMatrix<f64>>,
    /// Σπ with its eigenvalues floored (m×m SPD).
    pub sigma: DMatrix<f64>,
    /// log|Σπ| of the floored Σπ.
    pub log_det_sigma: f64,
}

/// Standard normal draws z_ti (n×N per time step) for Monte-Carlo terms, drawn once per
/// iteration so that the line search compares candidates with common random numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct MonteCarloDraws {
    z: Vec<DMatrix<f64>>,
}

impl MonteCarloDraws {
    /// Draws `samples` standard normal n-vectors per time step, time step by time step.
    pub fn new(n: usize, horizon: usize, samples: usize, rng: &mut Rng) -> Self {
        let z = (0..horizon)
            .map(|_| {
                let mut z = DMatrix::zeros(n, samples);
                for i in 0..samples {
                    z.set_column(i, &standard_normal(n, rng));
                }
                z
            })
            .collect();
        Self { z }
    }
}

impl PolicyTerms {
    /// Laplace terms: μπ(x̂_t) and μπ_x(x̂_t).
    pub fn laplace(
        policy: &dyn PolicyLinearization,
        x_hat: &[DVector<f64>],
        sigma_floor: f64,
    ) -> Result<Self> {
        let (sigma, log_det_sigma) = floored_covariance(policy, sigma_floor)?;
        let n = check_dims(policy, x_hat)?;
        let m = policy.action_dim();
        let terms: Vec<Result<(DVector<f64>, DMatrix<f64>)>> = (0..x_hat.len())
            .into_par_iter()
            .map(|t| checked_linearize(policy, &x_hat[t], t, n, m))
            .collect();
        let (mu, mu_x) = unzip(terms)?;
        Ok(Self { mu, mu_x, sigma, log_det_sigma })
    }

    /// Monte-Carlo terms from x_ti = x̂_t + R_t z_ti with R_t R_tᵀ = S_t (see the module
    /// documentation for how the averages are combined).
    pub fn monte_carlo(
        policy: &dyn PolicyLinearization,
        x_hat: &[DVector<f64>],
        s_cov: &[DMatrix<f64>],
        draws: &MonteCarloDraws,
        sigma_floor: f64,
    ) -> Result<Self> {
        let (sigma, log_det_sigma) = floored_covariance(policy, sigma_floor)?;
        let n = check_dims(policy, x_hat)?;
        let m = policy.action_dim();
        check::count("s_cov", s_cov, x_hat.len())?;
        check::count("Monte-Carlo draws", &draws.z, x_hat.len())?;
        let terms: Vec<Result<(DVector<f64>, DMatrix<f64>)>> = (0..x_hat.len())
            .into_par_iter()
            .map(|t| {
                let root = gaussian_factor(&s_cov[t]);
                let z = &draws.z[t];
                let samples = z.ncols().max(1);
                let mut mu_bar = DVector::zeros(m);
                let mut mu_x_bar = DMatrix::zeros(m, n);
                let mut x_bar = DVector::zeros(n);
                for i in 0..z.ncols() {
                    let x = &x_hat[t] + &root * z.column(i);
                    let (mu, mu_x) = checked_linearize(policy, &x, t, n, m)?;
                    mu_bar += mu;
                    mu_x_bar += mu_x;
                    x_bar += x;
                }
                let inv = 1.0 / samples as f64;
                mu_bar *= inv;
                mu_x_bar *= inv;
                x_bar *= inv;
                let mu = mu_bar + &mu_x_bar * (&x_hat[t] - x_bar);
                Ok((mu, mu_x_bar))
            })
            .collect();
        let (mu, mu_x) = unzip(terms)?;
        Ok(Self { mu, mu_x, sigma, log_det_sigma })
    }
}

fn check_dims(policy: &dyn PolicyLinearization, x_hat: &[DVector<f64>]) -> Result<usize> {
    let n = policy.state_dim();
    if let Some(x) = x_hat.first().filter(|x| x.len() != n) {
        return Err(CoreError::DimensionMismatch {
            what: "policy state dimension vs x_hat".into(),
            expected: x.len().to_string(),
            got: n.to_string(),
        });
    }
    Ok(n)
}

fn checked_linearize(
    policy: &dyn PolicyLinearization,
    x: &DVector<f64>,
    t: usize,
    n: usize,
    m: usize,
) -> Result<(DVector<f64>, DMatrix<f64>)> {
    let (mu, mu_x) = policy.linearize(x);
    check::vector(|| format!("policy mean at t = {t}"), &mu, m)?;
    check::matrix(|| format!("policy mean Jacobian at t = {t}"), &mu_x, m, n)?;
    Ok((mu, mu_x))
}

type Columns = (Vec<DVector<f64>>, Vec<DMatrix<f64>>);

/// Splits per-time-step results, reporting the first error in time order.
fn unzip(terms: Vec<Result<(DVector<f64>, DMatrix<f64>)>>) -> Result<Columns> {
    let mut mu = Vec::with_capacity(terms.len());
    let mut mu_x = Vec::with_capacity(terms.len());
    for term in terms {
        let (a, b) = term?;
        mu.push(a);
        mu_x.push(b);
    }
    Ok((mu, mu_x))
}

/// Σπ with eigenvalues floored at `floor`, and its log-determinant.
fn floored_covariance(policy: &dyn PolicyLinearization, floor: f64) -> Result<(DMatrix<f64>, f64)> {
    let m = policy.action_dim();
    let sigma = policy.covariance();
    check::matrix(|| "policy covariance".into(), &sigma, m, m)?;
    let sym = (&sigma + sigma.transpose()) * 0.5;
    if (&sym - &sigma).amax() > 1e-8 * sigma.amax().max(1.0) {
        return Err(CoreError::NotPositiveDefinite {
            what: "policy covariance (asymmetric)".into(),
            t: 0,
        });
    }
    let eigen = sym.symmetric_eigen();
    let values = eigen.eigenvalues.map(|v| v.max(floor));
    let log_det = values.iter().map(|v| v.ln()).sum();
    let floored =
        &eigen.eigenvectors * DMatrix::from_diagonal(&values) * eigen.eigenvectors.transpose();
    Ok(((&floored + floored.transpose()) * 0.5, log_det))
}

/// Where the policy terms come from during one iteration: the policy, and the Monte-Carlo
/// draws when that mode is on (fixed for the whole iteration).
#[derive(Clone, Copy)]
pub struct PolicySource<'a> {
    /// The policy.
    pub policy: &'a dyn PolicyLinearization,
    /// `Some` for Monte-Carlo terms, `None` for Laplace.
    pub draws: Option<&'a MonteCarloDraws>,
    /// The eigenvalue floor of Σπ.
    pub sigma_floor: f64,
}

impl PolicySource<'_> {
    /// The terms around the nominal states `x_hat` with state covariances `s_cov`.
    pub fn evaluate(&self, x_hat: &[DVector<f64>], s_cov: &[DMatrix<f64>]) -> Result<PolicyTerms> {
        match self.draws {
            None => PolicyTerms::laplace(self.policy, x_hat, self.sigma_floor),
            Some(draws) => {
                PolicyTerms::monte_carlo(self.policy, x_hat, s_cov, draws, self.sigma_floor)
            }
        }
    }
}
