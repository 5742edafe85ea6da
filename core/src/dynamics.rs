//! The `Dynamics` trait: a deterministic, discrete-time system x_{t+1} = f_t(x_t, u_t).

use nalgebra::{DMatrix, DVector};

use crate::error::Result;

/// A deterministic discrete-time system, the "real dynamics" that rollouts and line searches use.
///
/// Implementations must be exact functions of `(t, x, u)`: the trajectory optimizer
/// differentiates them by finite differences, so any hidden state (warm-start caches, sleeping
/// bodies) makes the derivatives lie. `t` is passed because some tasks are time-varying (a push
/// applied at a chosen step).
///
/// `Sync` is required because linearization steps the system from several threads at once.
pub trait Dynamics: Send + Sync {
    /// The state dimension n.
    fn state_dim(&self) -> usize;

    /// The action dimension m.
    fn action_dim(&self) -> usize;

    /// One step: returns x_{t+1} = f_t(x, u).
    ///
    /// Errors are [`crate::CoreError::Dynamics`] (a simulator failure) or shape errors.
    fn step(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>>;

    /// Analytic Jacobians `(f_x, f_u)` at `(t, x, u)`, `n×n` and `n×m`, if the implementation
    /// has them. The default is `None`, which makes linearization use finite differences.
    fn jacobians(
        &self,
        _t: usize,
        _x: &DVector<f64>,
        _u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        None
    }
}

impl<D: Dynamics + ?Sized> Dynamics for &D {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn step(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        (**self).step(t, x, u)
    }
    fn jacobians(
        &self,
        t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        (**self).jacobians(t, x, u)
    }
}

impl<D: Dynamics + ?Sized> Dynamics for std::sync::Arc<D> {
    fn state_dim(&self) -> usize {
        (**self).state_dim()
    }
    fn action_dim(&self) -> usize {
        (**self).action_dim()
    }
    fn step(&self, t: usize, x: &DVector<f64>, u: &DVector<f64>) -> Result<DVector<f64>> {
        (**self).step(t, x, u)
    }
    fn jacobians(
        &self,
        t: usize,
        x: &DVector<f64>,
        u: &DVector<f64>,
    ) -> Option<(DMatrix<f64>, DMatrix<f64>)> {
        (**self).jacobians(t, x, u)
    }
}
