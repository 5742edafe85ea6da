//! The `Cost` trait ℓ_t(x, u) and its second-order expansion.

use nalgebra::{DMatrix, DVector};

/// The value and derivatives of a cost at one `(t, x, u)`.
///
/// Together the blocks form ℓ_xu = [l_x; l_u] and ℓ_xu,xu = [[l_xx, l_uxᵀ], [l_ux, l_uu]].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CostDerivatives {
    /// ℓ(x, u).
    pub l: f64,
    /// ∂ℓ/∂x, length n.
    pub l_x: DVector<f64>,
    /// ∂ℓ/∂u, length m.
    pub l_u: DVector<f64>,
    /// ∂²ℓ/∂x², n×n.
    pub l_xx: DMatrix<f64>,
    /// ∂²ℓ/∂u², m×m.
    pub l_uu: DMatrix<f64>,
    /// ∂²ℓ/∂u∂x, m×n.
    pub l_ux: DMatrix<f64>,
}

impl CostDerivatives {
    /// All-zero derivatives for an n-state, m-action system.
    pub fn zeros(n: usize, m: usize) -> Self {
        Self {
            l: 0.0,
            l_x: DVector::zeros(n),
            l_u: DVector::zeros(m),
            l_xx: DMatrix::zeros(n, n),
            l_uu: DMatrix::zeros(m, m),
            l_ux: DMatrix::zeros(m, n),
        }
    }

    /// Multiplies the value and every derivative by `s`.
    pub fn scale(&mut self, s: f64) {
        self.l *= s;
        self.l_x *= s;
        self.l_u *= s;
        self.l_xx *= s;
        self.l_uu *= s;
        self.l_ux *= s;
    }
}

/// A per-time-step cost ℓ_t(x, u) with exact first and second derivatives.
///
/// Implementations are checked against finite differences in their tests.
pub trait Cost: Send + Sync {
    /// The state dimension n.
    fn state_dim(&self) -> usize;

    /// The action dimension m.
    fn action_dim(&self) -> usize;

    /// ℓ_t(x, u).
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64;

    /// ℓ_t and its first and second derivatives at (x, u).
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives;

    /// True when ℓ_t(x, u) ≥ 0 everywhere. Then a partial sum over a trajectory's first steps
    /// bounds its whole cost from below, which lets the line search reject a candidate as soon
    /// as that bound exceeds the merit to beat. Default false (no such guarantee).
    fn non_negative(&self) -> bool {
        false
    }
}

impl<C: Cost + ?Sized> Cost for &C {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        (**self).value(t, x, u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        (**self).derivatives(t, x, u)
    }
    fn non_negative(&self) -> bool {
        (**self).non_negative()
    }
}

impl<C: Cost + ?Sized> Cost for std::sync::Arc<C> {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        (**self).value(t, x, u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        (**self).derivatives(t, x, u)
    }
    fn non_negative(&self) -> bool {
        (**self).non_negative()
    }
}

/// Σ_t ℓ_t(x_t, u_t) of a trajectory: the cost of the states x_0..x_{T−1} and actions
/// u_0..u_{T−1} (T = the shorter of the two), summed in time order.
pub fn trajectory_cost(cost: &dyn Cost, states: &[DVector<f64>], actions: &[DVector<f64>]) -> f64 {
    states.iter().zip(actions).enumerate().map(|(t, (x, u))| cost.value(t, x, u)).sum()
}

/// A cost multiplied by a constant scale: the cost schedule of Section 4 raises this scale
/// over the first iterations.
#[derive(Debug, Clone)]
pub struct ScaledCost<C> {
    /// The unscaled cost.
    pub inner: C,
    /// The multiplier (dimensionless, > 0).
    pub scale: f64,
}

impl<C: Cost> Cost for ScaledCost<C> {
    fn state_dim(&self) -> usize {
        self.inner.state_dim()
    }
    fn action_dim(&self) -> usize {
        self.inner.action_dim()
    }
    fn value(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> f64 {
        self.scale * self.inner.value(t, x, u)
    }
    fn derivatives(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> CostDerivatives {
        let mut d = self.inner.derivatives(t, x, u);
        d.scale(self.scale);
        d
    }
    fn non_negative(&self) -> bool {
        self.scale >= 0.0 && self.inner.non_negative()
    }
}
