//! What the trajectory optimizer needs to know about the policy π_θ(u | x) = N(μπ(x), Σπ).

use nalgebra::{DMatrix, DVector};

use crate::check;
use crate::error::Result;

/// A conditionally Gaussian policy seen through its local linearization: the mean μπ(x), the
/// Jacobian μπ_x(x) and the state-independent covariance Σπ.
///
/// The trajectory optimizer uses these either at the nominal state (Laplace) or averaged over
/// samples of q(x_t) (Monte Carlo).
pub trait PolicyLinearization: Send + Sync {
    /// The state dimension n (the full state, even when the policy ignores some entries).
    fn state_dim(&self) -> usize;

    /// The action dimension m.
    fn action_dim(&self) -> usize;

    /// μπ(x), length m.
    fn mean(&self, x: &DVector<f64>) -> DVector<f64>;

    /// ∂μπ/∂x at x, m×n.
    fn mean_jacobian(&self, x: &DVector<f64>) -> DMatrix<f64>;

    /// Σπ, m×m, symmetric positive definite.
    fn covariance(&self) -> DMatrix<f64>;

    /// `(μπ(x), ∂μπ/∂x)` together; implementations override this when sharing work is cheaper.
    fn linearize(&self, x: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        (self.mean(x), self.mean_jacobian(x))
    }
}

/// A linear-Gaussian policy μπ(x) = G x + g with constant covariance Σπ.
///
/// Used as an analytic reference in tests, and as the DAGGER oracle's form.
#[derive(Debug, Clone, PartialEq)]
pub struct LinearGaussianPolicy {
    gain: DMatrix<f64>,
    offset: DVector<f64>,
    cov: DMatrix<f64>,
}

impl LinearGaussianPolicy {
    /// Checks shapes (`gain` m×n, `offset` m, `cov` m×m SPD) and finiteness.
    pub fn new(gain: DMatrix<f64>, offset: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        let (m, n) = gain.shape();
        check::matrix(|| "gain".into(), &gain, m, n)?;
        check::vector(|| "offset".into(), &offset, m)?;
        check::matrix(|| "cov".into(), &cov, m, m)?;
        check::spd("cov", 0, &cov)?;
        Ok(Self { gain, offset, cov })
    }

    /// G, m×n.
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    /// g, length m.
    pub fn offset(&self) -> &DVector<f64> {
        &self.offset
    }
}

impl PolicyLinearization for LinearGaussianPolicy {
    fn state_dim(&self) -> usize {
        self.gain.ncols()
    }
    fn action_dim(&self) -> usize {
        self.gain.nrows()
    }
    fn mean(&self, x: &DVector<f64>) -> DVector<f64> {
        &self.gain * x + &self.offset
    }
    fn mean_jacobian(&self, _x: &DVector<f64>) -> DMatrix<f64> {
        self.gain.clone()
    }
    fn covariance(&self) -> DMatrix<f64> {
        self.cov.clone()
    }
}
