//! Valid trajectory distributions q(τ) to start tests from: one around an open-loop rollout,
//! and one of any size with every entry filled.

use cgps_core::{Dynamics, InitialState, TrajectoryDistribution, TrajectoryParts, sampling};
use nalgebra::{DMatrix, DVector};

/// A q around the open-loop rollout of `u` from `x0` on `dynamics`: K_t = 0, A_t = `a0` I,
/// S_t = `cov0` (not propagated: only K, A and the nominal matter as inputs).
pub fn open_loop_q(
    dynamics: &dyn Dynamics,
    x0: &DVector<f64>,
    u: &[DVector<f64>],
    cov0: &DMatrix<f64>,
    a0: f64,
) -> TrajectoryDistribution {
    let (n, m) = (dynamics.state_dim(), dynamics.action_dim());
    let (x_hat, u_hat) =
        sampling::rollout(dynamics, x0, u.len(), &mut |t, _| u[t].clone()).expect("rollout");
    let horizon = u.len();
    TrajectoryDistribution::new(TrajectoryParts {
        x_hat,
        u_hat,
        big_k: vec![DMatrix::zeros(m, n); horizon],
        a_cov: vec![DMatrix::identity(m, m) * a0; horizon],
        s_cov: vec![cov0.clone(); horizon],
        initial: InitialState::new(x0.clone(), cov0.clone()).expect("initial state"),
    })
    .expect("valid q")
}

/// A symmetric positive definite k×k matrix with diagonal `s` and small, distinct entries
/// off it (diagonally dominant, so positive definite for any k).
pub fn spd(k: usize, s: f64) -> DMatrix<f64> {
    DMatrix::from_fn(k, k, |a, b| if a == b { s } else { s * 0.01 / (1 + a + b) as f64 })
}

/// The parts of a valid q of `t` steps, `n` states and `m` actions with no zero entry to hide
/// a mistake behind: a smooth nominal, gains (a + b) mod 5 / 10, A_t = [`spd`]`(m, 0.5)`,
/// S_t = [`spd`]`(n, 0.1)`, and an initial state of mean `x0` in every entry.
pub fn smooth_parts(t: usize, n: usize, m: usize, x0: f64) -> TrajectoryParts {
    TrajectoryParts {
        x_hat: (0..t).map(|k| DVector::from_fn(n, |a, _| (k + a) as f64 * 1e-3)).collect(),
        u_hat: (0..t).map(|k| DVector::from_fn(m, |a, _| (k * a) as f64 * 1e-4)).collect(),
        big_k: (0..t).map(|_| DMatrix::from_fn(m, n, |a, b| ((a + b) % 5) as f64 * 0.1)).collect(),
        a_cov: (0..t).map(|_| spd(m, 0.5)).collect(),
        s_cov: (0..t).map(|_| spd(n, 0.1)).collect(),
        initial: InitialState::new(DVector::from_element(n, x0), spd(n, 1e-3))
            .expect("valid initial state"),
    }
}

/// [`smooth_parts`] as a checked q.
pub fn smooth_q(t: usize, n: usize, m: usize, x0: f64) -> TrajectoryDistribution {
    TrajectoryDistribution::new(smooth_parts(t, n, m, x0)).expect("valid q")
}
