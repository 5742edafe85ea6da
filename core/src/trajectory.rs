//! The linear-Gaussian trajectory distribution q(τ) of Section 3.1.

use std::sync::Arc;

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::check;
use crate::error::{CoreError, Result};

/// Time steps per parallel task of [`TrajectoryDistribution::new`]'s checks: one step's check
/// is far cheaper than handing a task to another thread, so steps go in chunks.
const CHECK_CHUNK: usize = 32;

/// Whether every A_t, and every S_t, equals its transpose bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExactSymmetry {
    /// Every A_t.
    pub a_cov: bool,
    /// Every S_t.
    pub s_cov: bool,
}

impl ExactSymmetry {
    /// Both fields exactly symmetric, the neutral element of [`Self::and`].
    const ALL: Self = Self { a_cov: true, s_cov: true };

    fn and(self, other: Self) -> Self {
        Self { a_cov: self.a_cov && other.a_cov, s_cov: self.s_cov && other.s_cov }
    }
}

/// The checks of time step t of `p`, in the order the fields are listed.
fn check_step(
    p: &TrajectoryParts,
    t: usize,
    n: usize,
    m: usize,
    definiteness: &mut check::Definiteness,
) -> Result<ExactSymmetry> {
    check::vector(|| format!("x_hat[{t}]"), &p.x_hat[t], n)?;
    check::vector(|| format!("u_hat[{t}]"), &p.u_hat[t], m)?;
    check::matrix(|| format!("big_k[{t}]"), &p.big_k[t], m, n)?;
    check::matrix(|| format!("a_cov[{t}]"), &p.a_cov[t], m, m)?;
    check::matrix(|| format!("s_cov[{t}]"), &p.s_cov[t], n, n)?;
    Ok(ExactSymmetry {
        a_cov: definiteness.spd_exact("a_cov", t, &p.a_cov[t])?,
        s_cov: definiteness.psd_exact("s_cov", t, &p.s_cov[t])?,
    })
}

/// The initial-state distribution p(x_1) = N(mean, cov) of one condition.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "InitialStateParts")]
pub struct InitialState {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
}

#[derive(Deserialize)]
struct InitialStateParts {
    mean: DVector<f64>,
    cov: DMatrix<f64>,
}

impl TryFrom<InitialStateParts> for InitialState {
    type Error = CoreError;
    fn try_from(p: InitialStateParts) -> Result<Self> {
        Self::new(p.mean, p.cov)
    }
}

impl InitialState {
    /// Checks that `cov` is n×n, symmetric positive semidefinite, and everything is finite.
    pub fn new(mean: DVector<f64>, cov: DMatrix<f64>) -> Result<Self> {
        let n = mean.len();
        check::vector(|| "initial.mean".into(), &mean, n)?;
        check::matrix(|| "initial.cov".into(), &cov, n, n)?;
        check::psd("initial.cov", 0, &cov)?;
        Ok(Self { mean, cov })
    }

    /// A point mass at `mean` (zero covariance).
    pub fn deterministic(mean: DVector<f64>) -> Result<Self> {
        let n = mean.len();
        Self::new(mean, DMatrix::zeros(n, n))
    }

    /// The mean of x_1.
    pub fn mean(&self) -> &DVector<f64> {
        &self.mean
    }

    /// The covariance of x_1 (this is S_1).
    pub fn cov(&self) -> &DMatrix<f64> {
        &self.cov
    }
}

/// A Gaussian trajectory distribution q(τ) with linear feedback:
/// u_t = û_t + K_t (x_t − x̂_t) + ε_t, ε_t ~ N(0, A_t), and state marginals q(x_t) = N(x̂_t, S_t).
///
/// Time steps are `t = 0..T`: T states x_0..x_{T−1} and T actions, the cost being
/// Σ_t ℓ_t(x_t, u_t). Every field is checked at construction (shapes, finiteness, A_t SPD,
/// S_t PSD), so a value of this type is always usable by the solvers.
///
/// A value is immutable, and its fields are shared behind an `Arc`: a clone costs a
/// reference count, not a copy. Making one job per condition clones every q_i (a walker q_i is
/// 2 MB in 2,500 vectors and matrices), and each job only reads it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(try_from = "TrajectoryParts")]
pub struct TrajectoryDistribution {
    parts: Arc<TrajectoryParts>,
    /// Found by the checks of [`Self::new`]; a function of `parts`.
    exact_symmetry: ExactSymmetry,
}

/// Serialized as its [`TrajectoryParts`], field for field, without copying them first.
impl Serialize for TrajectoryDistribution {
    fn serialize<S: serde::Serializer>(
        &self,
        serializer: S,
    ) -> std::result::Result<S::Ok, S::Error> {
        self.parts.serialize(serializer)
    }
}

/// The unchecked fields of a [`TrajectoryDistribution`], for building one or taking it apart.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryParts {
    /// Nominal states x̂_t, T of length n.
    pub x_hat: Vec<DVector<f64>>,
    /// Nominal actions û_t, T of length m.
    pub u_hat: Vec<DVector<f64>>,
    /// Feedback gains K_t, T of m×n (Eq. 4 and 7).
    pub big_k: Vec<DMatrix<f64>>,
    /// Conditional action covariances A_t, T of m×m SPD (Eq. 8).
    pub a_cov: Vec<DMatrix<f64>>,
    /// State marginal covariances S_t, T of n×n PSD.
    pub s_cov: Vec<DMatrix<f64>>,
    /// The initial-state distribution; `s_cov[0]` should equal its covariance.
    pub initial: InitialState,
}

impl TryFrom<TrajectoryParts> for TrajectoryDistribution {
    type Error = CoreError;
    fn try_from(p: TrajectoryParts) -> Result<Self> {
        Self::new(p)
    }
}

impl From<TrajectoryDistribution> for TrajectoryParts {
    fn from(q: TrajectoryDistribution) -> Self {
        q.into_parts()
    }
}

impl TrajectoryDistribution {
    /// Checks every dimension and value; see the type's documentation.
    pub fn new(p: TrajectoryParts) -> Result<Self> {
        let horizon = p.x_hat.len();
        if horizon == 0 {
            return Err(CoreError::Empty { what: "trajectory (T = 0)".into() });
        }
        let n = p.initial.mean().len();
        let m = p.u_hat.first().map(|u| u.len()).unwrap_or(0);
        if m == 0 {
            return Err(CoreError::DimensionMismatch {
                what: "u_hat[0]".into(),
                expected: "at least 1 action".into(),
                got: "0".into(),
            });
        }
        check::count("u_hat", &p.u_hat, horizon)?;
        check::count("big_k", &p.big_k, horizon)?;
        check::count("a_cov", &p.a_cov, horizon)?;
        check::count("s_cov", &p.s_cov, horizon)?;
        // The time steps are checked in parallel, in chunks that each reuse one factorization
        // buffer; the error reported is the first in time order, as for one pass.
        let chunks: Vec<Result<ExactSymmetry>> = (0..horizon.div_ceil(CHECK_CHUNK))
            .into_par_iter()
            .map(|c| {
                let mut definiteness = check::Definiteness::new();
                let steps = c * CHECK_CHUNK..((c + 1) * CHECK_CHUNK).min(horizon);
                steps.into_iter().try_fold(ExactSymmetry::ALL, |exact, t| {
                    Ok(exact.and(check_step(&p, t, n, m, &mut definiteness)?))
                })
            })
            .collect();
        let exact_symmetry =
            chunks.into_iter().try_fold(ExactSymmetry::ALL, |exact, c| Ok(exact.and(c?)))?;
        Ok(Self { parts: Arc::new(p), exact_symmetry })
    }

    /// Takes the distribution apart, e.g. to modify it and rebuild it with [`Self::new`].
    ///
    /// Moves the fields out if this is the only handle on them, and copies them otherwise.
    pub fn into_parts(self) -> TrajectoryParts {
        Arc::unwrap_or_clone(self.parts)
    }

    /// The horizon T.
    pub fn horizon(&self) -> usize {
        self.parts.x_hat.len()
    }

    /// The state dimension n.
    pub fn state_dim(&self) -> usize {
        self.parts.initial.mean().len()
    }

    /// The action dimension m.
    pub fn action_dim(&self) -> usize {
        self.parts.u_hat[0].len()
    }

    /// Nominal states x̂_t.
    pub fn x_hat(&self) -> &[DVector<f64>] {
        &self.parts.x_hat
    }

    /// Nominal actions û_t.
    pub fn u_hat(&self) -> &[DVector<f64>] {
        &self.parts.u_hat
    }

    /// Feedback gains K_t (m×n).
    pub fn big_k(&self) -> &[DMatrix<f64>] {
        &self.parts.big_k
    }

    /// Conditional action covariances A_t (m×m).
    pub fn a_cov(&self) -> &[DMatrix<f64>] {
        &self.parts.a_cov
    }

    /// State marginal covariances S_t (n×n).
    pub fn s_cov(&self) -> &[DMatrix<f64>] {
        &self.parts.s_cov
    }

    /// Whether every A_t, and every S_t, equals its transpose bit for bit, as the solvers
    /// make them (then a lower triangle carries each). Found by the checks at construction.
    pub fn exact_symmetry(&self) -> ExactSymmetry {
        self.exact_symmetry
    }

    /// The initial-state distribution.
    pub fn initial(&self) -> &InitialState {
        &self.parts.initial
    }

    /// The mean action of q(u_t | x): û_t + K_t (x − x̂_t).
    pub fn action_mean(&self, t: usize, x: &DVector<f64>) -> DVector<f64> {
        let p = &self.parts;
        &p.u_hat[t] + &p.big_k[t] * (x - &p.x_hat[t])
    }
}
