//! The cost ℓ(x, u) − log π_θ(u | x): what maximum-entropy iLQG minimizes in variational GPS's
//! E-step and when adapted ISGPS re-optimizes a guiding distribution toward the policy.
//!
//! With π_θ(u | x) = N(μπ(x), Σπ),
//!
//!   −log π_θ(u | x) = ½ (u − μπ(x))ᵀ Σπ⁻¹ (u − μπ(x)) + ½ log|2π Σπ|,
//!
//! and its expansion uses μπ linearized at x (μπ(x + δx) ≈ μπ(x) + μπ_x δx, the Gauss–Newton
//! form): the term is then exactly quadratic in (δx, δu), so iLQG on the sum is the E-step on
//! the local model, as the variational GPS paper derives it.

use nalgebra::{DMatrix, DVector};

use crate::cost::{Cost, CostDerivatives};
use crate::error::{CoreError, Result};
use crate::policy_linearization::PolicyLinearization;

/// ℓ(x, u) − log π_θ(u | x), with the policy term at weight one.
pub struct LikelihoodCost<'a, C> {
    cost: C,
    policy: &'a dyn PolicyLinearization,
    /// Σπ⁻¹, m×m.
    precision: DMatrix<f64>,
    /// ½ log|2π Σπ|.
    log_normalizer: f64,
}

impl<'a, C: Cost> LikelihoodCost<'a, C> {
    /// Checks that the policy has the cost's dimensions and an invertible Σπ.
    pub fn new(cost: C, policy: &'a dyn PolicyLinearization) -> Result<Self> {
        let (n, m) = (cost.state_dim(), cost.action_dim());
        if policy.state_dim() != n || policy.action_dim() != m {
            return Err(CoreError::DimensionMismatch {
                what: "likelihood cost policy".into(),
                expected: format!("{n} -> {m}"),
                got: format!("{} -> {}", policy.state_dim(), policy.action_dim()),
            });
        }
        let sigma = policy.covariance();
        let chol = sigma
            .clone()
            .cholesky()
            .ok_or(CoreError::NotPositiveDefinite { what: "policy covariance".into(), t: 0 })?;
        let log_det: f64 = chol.l().diagonal().iter().map(|d| 2.0 * d.ln()).sum();
        let log_normalizer = 0.5 * (m as f64 * (2.0 * std::f64::consts::PI).ln() + log_det);
        Ok(Self { cost, policy, precision: chol.inverse(), log_normalizer })
    }
}

impl<C: Cost> Cost for LikelihoodCost<'_, C> {
    fn state_dim(&self) -> usize {
        self.cost.state_dim()
    }

    fn action_dim(&self) -> usize {
        self.cost.action_dim()
    }

    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        let r = u - self.policy.mean(x);
        self.cost.value(t, x, u) + 0.5 * r.dot(&(&self.precision * &r)) + self.log_normalizer
    }

    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let mut d = self.cost.derivatives(t, x, u);
        let (mu, mu_x) = self.policy.linearize(x);
        let r = u - mu;
        let p_r = &self.precision * &r;
        // r = u − μπ(x) has ∂r/∂u = I and ∂r/∂x = −μπ_x.
        let p_mu_x = &self.precision * &mu_x;
        d.l += 0.5 * r.dot(&p_r) + self.log_normalizer;
        d.l_u += &p_r;
        d.l_x -= mu_x.transpose() * &p_r;
        d.l_uu += &self.precision;
        d.l_ux -= &p_mu_x;
        d.l_xx += mu_x.transpose() * &p_mu_x;
        d
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy_linearization::LinearGaussianPolicy;

    /// ℓ = ½ xᵀx + uᵀu + 0.3 x₀u₁: a quadratic cost with a state–action cross term.
    struct Quadratic;

    impl Cost for Quadratic {
        fn state_dim(&self) -> usize {
            3
        }
        fn action_dim(&self) -> usize {
            2
        }
        fn value(&self, _t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
            0.5 * x.dot(x) + u.dot(u) + 0.3 * x[0] * u[1]
        }
        fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
            let mut d = CostDerivatives::zeros(3, 2);
            d.l = self.value(t, x, u);
            d.l_x = x.clone();
            d.l_x[0] += 0.3 * u[1];
            d.l_u = u * 2.0;
            d.l_u[1] += 0.3 * x[0];
            d.l_xx = DMatrix::identity(3, 3);
            d.l_uu = DMatrix::identity(2, 2) * 2.0;
            d.l_ux[(1, 0)] = 0.3;
            d
        }
    }

    fn policy() -> LinearGaussianPolicy {
        let gain = DMatrix::from_row_slice(2, 3, &[0.4, -0.2, 0.1, 0.0, 0.7, -0.5]);
        let cov = DMatrix::from_row_slice(2, 2, &[0.5, 0.1, 0.1, 0.3]);
        LinearGaussianPolicy::new(gain, DVector::from_vec(vec![0.2, -0.1]), cov).expect("policy")
    }

    /// The value is ℓ minus the Gaussian log density, computed independently.
    #[test]
    fn value_is_the_cost_minus_the_log_density() {
        let p = policy();
        let c = LikelihoodCost::new(Quadratic, &p).expect("cost");
        let x = DVector::from_vec(vec![0.3, -0.4, 1.1]);
        let u = DVector::from_vec(vec![-0.2, 0.5]);
        let r = &u - p.mean(&x);
        let sigma = p.covariance();
        let det = sigma.determinant();
        let log_density = -0.5 * r.dot(&(sigma.try_inverse().expect("Σπ invertible") * &r))
            - 0.5 * (4.0 * std::f64::consts::PI * std::f64::consts::PI * det).ln();
        let want = Quadratic.value(0, &x, &u) - log_density;
        assert!((c.value(0, &x, &u) - want).abs() < 1e-12, "{} vs {want}", c.value(0, &x, &u));
    }

    /// Every derivative against central finite differences of the value (exact to round-off
    /// for a linear policy, where the Gauss–Newton expansion is the exact Hessian).
    #[test]
    fn derivatives_match_finite_differences() {
        let p = policy();
        let c = LikelihoodCost::new(Quadratic, &p).expect("cost");
        let x = DVector::from_vec(vec![0.3, -0.4, 1.1]);
        let u = DVector::from_vec(vec![-0.2, 0.5]);
        let d = c.derivatives(0, &x, &u);
        let z = DVector::from_iterator(5, x.iter().chain(u.iter()).copied());
        let f = |z: &DVector<f64>| c.value(0, &z.rows(0, 3).into_owned(), &z.rows(3, 2).into());
        let h = 1e-5;
        let grad = DVector::from_iterator(5, d.l_x.iter().chain(d.l_u.iter()).copied());
        let mut hess = DMatrix::zeros(5, 5);
        hess.view_mut((0, 0), (3, 3)).copy_from(&d.l_xx);
        hess.view_mut((3, 3), (2, 2)).copy_from(&d.l_uu);
        hess.view_mut((3, 0), (2, 3)).copy_from(&d.l_ux);
        hess.view_mut((0, 3), (3, 2)).copy_from(&d.l_ux.transpose());
        for i in 0..5 {
            let mut e = DVector::zeros(5);
            e[i] = h;
            let fd = (f(&(&z + &e)) - f(&(&z - &e))) / (2.0 * h);
            assert!((fd - grad[i]).abs() < 1e-8, "l[{i}]: {fd} vs {}", grad[i]);
            for k in 0..5 {
                let mut e2 = DVector::zeros(5);
                e2[k] = h;
                let fd2 = (f(&(&z + &e + &e2)) - f(&(&z + &e - &e2)) - f(&(&z - &e + &e2))
                    + f(&(&z - &e - &e2)))
                    / (4.0 * h * h);
                assert!((fd2 - hess[(i, k)]).abs() < 1e-5, "l[{i},{k}]: {fd2} vs {}", hess[(i, k)]);
            }
        }
        assert!((d.l - c.value(0, &x, &u)).abs() < 1e-14);
    }

    #[test]
    fn a_policy_of_other_dimensions_is_refused() {
        let gain = DMatrix::zeros(2, 4);
        let p = LinearGaussianPolicy::new(gain, DVector::zeros(2), DMatrix::identity(2, 2))
            .expect("policy");
        assert!(matches!(
            LikelihoodCost::new(Quadratic, &p),
            Err(CoreError::DimensionMismatch { .. })
        ));
    }
}
