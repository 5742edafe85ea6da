//! The closed-form solution of Eq. 8, `A Q A + (λ − 1) A − λ M = 0`, for the conditional
//! action covariance A_t (DESIGN.md §3).
//!
//! With the Cholesky factorization Q = L Lᵀ and B = Lᵀ A L the equation becomes
//! B² + (λ − 1) B − λ C = 0 with C = Lᵀ M L symmetric PSD, so B shares the eigenvectors of C:
//! C = V diag(c) Vᵀ gives B = V diag(b) Vᵀ with b_i the positive root
//! b_i = ((1 − λ) + sqrt((λ − 1)² + 4 λ c_i)) / 2, and A = L⁻ᵀ B L⁻¹.
//! One symmetric eigendecomposition of an m×m matrix replaces a generic CARE solver.

use nalgebra::{DMatrix, DVector};

use crate::check;
use crate::error::{CoreError, Result};
use crate::linalg;

/// Solves Eq. 8 for A given Q = Q_uu (m×m SPD), M (m×m symmetric PSD) and λ ≥ 0.
///
/// λ = 0 gives A = Q⁻¹ (maximum-entropy LQG); λ → ∞ gives A → M. For λ > 1 the solution is
/// singular wherever M is, which is reported as [`CoreError::NotPositiveDefinite`] on
/// `"a_cov"`; callers keep M positive definite by flooring Σπ.
pub fn solve(q_uu: &DMatrix<f64>, m: &DMatrix<f64>, lambda: f64) -> Result<DMatrix<f64>> {
    let dim = q_uu.nrows();
    check::matrix(|| "eq8 q_uu".into(), q_uu, dim, dim)?;
    check::matrix(|| "eq8 m".into(), m, dim, dim)?;
    check::non_negative(|| "lambda".into(), lambda)?;
    check::spd("eq8 q_uu", 0, q_uu)?;
    check::psd("eq8 m", 0, m)?;
    let mut solver = Eq8Solver::new(dim);
    solver.factor(q_uu, 0)?;
    let mut a = DMatrix::zeros(dim, dim);
    let mut a_inv = DMatrix::zeros(dim, dim);
    solver.solve_into(m, lambda, 0, &mut a, &mut a_inv)?;
    Ok(a)
}

/// The positive root of b² + (λ − 1) b − λ c = 0, computed without cancellation.
///
/// For λ ≥ 1 the textbook form subtracts two numbers of size ≈ λ, so the root is taken from
/// the product of roots (−λc) and the other, cancellation-free root instead.
pub fn positive_root(lambda: f64, c: f64) -> f64 {
    let c = c.max(0.0);
    let s = ((lambda - 1.0) * (lambda - 1.0) + 4.0 * lambda * c).sqrt();
    if lambda <= 1.0 { 0.5 * ((1.0 - lambda) + s) } else { 2.0 * lambda * c / (s + lambda - 1.0) }
}

/// Eq. 8 with preallocated buffers, for the covariance pass: Q is factored once per time step
/// ([`Self::factor`]) and the equation is then solved for several M ([`Self::solve_into`]).
#[derive(Debug, Clone)]
pub struct Eq8Solver {
    l: DMatrix<f64>,
    l_inv: DMatrix<f64>,
    c: DMatrix<f64>,
    tmp: DMatrix<f64>,
    values: DVector<f64>,
    vectors: DMatrix<f64>,
    w: DMatrix<f64>,
    b: DVector<f64>,
    /// The eigenvectors of the previous solve, used as a warm start.
    basis: DMatrix<f64>,
    warm: bool,
    /// Warm starts since the last cold solve: products of rotations slowly lose
    /// orthogonality, so the chain is restarted every [`Self::MAX_CHAIN`] solves.
    chain: usize,
    /// Whether M is known to be positive definite (see [`Self::for_positive_definite_m`]).
    m_positive_definite: bool,
}

impl Eq8Solver {
    const MAX_CHAIN: usize = 64;

    /// Buffers for m×m problems.
    pub fn new(dim: usize) -> Self {
        Self {
            l: DMatrix::zeros(dim, dim),
            l_inv: DMatrix::zeros(dim, dim),
            c: DMatrix::zeros(dim, dim),
            tmp: DMatrix::zeros(dim, dim),
            values: DVector::zeros(dim),
            vectors: DMatrix::zeros(dim, dim),
            w: DMatrix::zeros(dim, dim),
            b: DVector::zeros(dim),
            basis: DMatrix::zeros(dim, dim),
            warm: false,
            chain: 0,
            m_positive_definite: false,
        }
    }

    /// Buffers for m×m problems whose M the caller keeps positive definite (the covariance
    /// pass floors Σπ). An eigenvalue of C = LᵀML below the eigensolver's resolution of a few
    /// ε·‖C‖ is then round-off of a positive one, and is taken at that resolution; [`Self::new`]
    /// instead reports it, since for λ > 1 a singular M makes A singular.
    pub fn for_positive_definite_m(dim: usize) -> Self {
        Self { m_positive_definite: true, ..Self::new(dim) }
    }

    /// Factors Q = L Lᵀ; an error names the time step `t` when Q is not positive definite.
    pub fn factor(&mut self, q_uu: &DMatrix<f64>, t: usize) -> Result<()> {
        if !linalg::cholesky_into(q_uu, &mut self.l) {
            return Err(CoreError::NotPositiveDefinite { what: "q_uu (Eq. 8)".into(), t });
        }
        linalg::lower_inverse_into(&self.l, &mut self.l_inv);
        // The previous eigenbasis stays a valid (orthonormal) warm start for a new Q; along a
        // smooth trajectory it is also a good one.
        Ok(())
    }

    /// Drops the warm start, so the next solve decomposes C from scratch.
    pub fn forget_warm_start(&mut self) {
        self.warm = false;
        self.chain = 0;
    }

    /// Solves Eq. 8 for the Q of the last [`Self::factor`], writing A and A⁻¹.
    pub fn solve_into(
        &mut self,
        m: &DMatrix<f64>,
        lambda: f64,
        t: usize,
        a: &mut DMatrix<f64>,
        a_inv: &mut DMatrix<f64>,
    ) -> Result<()> {
        // C = Lᵀ M L.
        linalg::mul_small_into(m, &self.l, &mut self.tmp);
        linalg::tr_mul_small_into(&self.l, &self.tmp, &mut self.c);
        linalg::symmetrize(&mut self.c);
        // Repeated solves (the K/A iterations, neighbouring time steps) see similar C, so C is first
        // rotated into the previous eigenbasis U: UᵀCU is nearly diagonal and Jacobi converges
        // in a sweep or two; the eigenvectors are then U times those of UᵀCU.
        if self.warm {
            linalg::mul_small_into(&self.c, &self.basis, &mut self.tmp);
            linalg::tr_mul_small_into(&self.basis, &self.tmp, &mut self.c);
            linalg::symmetrize(&mut self.c);
        }
        if !linalg::jacobi_eigen(&mut self.c, &mut self.values, &mut self.w) {
            return Err(CoreError::NoConvergence {
                solver: "Eq. 8 eigendecomposition".into(),
                reason: format!("Jacobi sweeps did not converge at t = {t}"),
            });
        }
        if self.warm {
            linalg::mul_small_into(&self.basis, &self.w, &mut self.vectors);
        } else {
            self.vectors.copy_from(&self.w);
        }
        self.basis.copy_from(&self.vectors);
        self.chain += 1;
        self.warm = self.chain < Self::MAX_CHAIN;
        if !self.warm {
            self.chain = 0;
        }
        let scale = self.values.amax().max(f64::MIN_POSITIVE);
        // The eigenvalues carry an absolute round-off of a few ε·‖C‖: with an ill-conditioned C
        // a small eigenvalue of a positive definite M can come out as zero or slightly negative.
        let resolution = if self.m_positive_definite { 64.0 * f64::EPSILON * scale } else { 0.0 };
        for i in 0..self.b.len() {
            let c_i = self.values[i];
            if c_i < -1e-9 * scale {
                return Err(CoreError::NotPositiveDefinite { what: "m (Eq. 8)".into(), t });
            }
            self.b[i] = positive_root(lambda, c_i.max(resolution));
            if !(self.b[i] > 0.0 && self.b[i].is_finite()) {
                return Err(CoreError::NotPositiveDefinite { what: "a_cov (Eq. 8)".into(), t });
            }
        }
        // A = L⁻ᵀ V diag(b) Vᵀ L⁻¹ = W diag(b) Wᵀ with W = L⁻ᵀ V.
        linalg::tr_mul_small_into(&self.l_inv, &self.vectors, &mut self.w);
        linalg::scaled_outer_into(&self.w, &self.b, a);
        // A⁻¹ = L V diag(1/b) Vᵀ Lᵀ.
        linalg::mul_small_into(&self.l, &self.vectors, &mut self.w);
        self.b.apply(|b| *b = 1.0 / *b);
        linalg::scaled_outer_into(&self.w, &self.b, a_inv);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
        crate::linalg::test_matrices::random_spd(n, seed.wrapping_add(17), shift)
    }

    #[test]
    fn an_ill_conditioned_m_at_large_lambda_still_gives_a_positive_definite_a() {
        // M positive definite with eigenvalues 1e10 and 1e-7 in a rotated basis: the small
        // eigenvalue of C = LᵀML is below the eigensolver's resolution (a few ε·1e10), and
        // came out as zero or negative, which at λ > 1 made b = 0 and A singular.
        let q = DMatrix::identity(2, 2);
        let mut solver = Eq8Solver::for_positive_definite_m(2);
        solver.factor(&q, 0).expect("factor");
        let (mut a, mut a_inv) = (DMatrix::zeros(2, 2), DMatrix::zeros(2, 2));
        for k in 1..40 {
            let angle = 0.077 * k as f64;
            let r = DMatrix::from_row_slice(
                2,
                2,
                &[angle.cos(), -angle.sin(), angle.sin(), angle.cos()],
            );
            let m =
                &r * DMatrix::from_diagonal(&DVector::from_vec(vec![1e10, 1e-7])) * r.transpose();
            for lambda in [2.0, 1e4] {
                solver.forget_warm_start();
                solver.solve_into(&m, lambda, 0, &mut a, &mut a_inv).expect("Eq. 8 solved");
                let e = a.clone().symmetric_eigen().eigenvalues;
                assert!(e.min() > 0.0, "A positive definite at λ = {lambda}: {e:?}");
                // The large direction is solved to full relative accuracy.
                let v = r.column(0).into_owned();
                let b = (v.transpose() * &a * &v)[(0, 0)];
                let expected = positive_root(lambda, 1e10);
                assert!((b - expected).abs() < 1e-9 * expected, "λ = {lambda}: {b} vs {expected}");
            }
        }
    }

    #[test]
    fn warm_started_solves_match_cold_solves_over_long_chains() {
        // One solver reused across many Q and M (as in the covariance pass) must give what a
        // fresh solve gives, including past the chain restart.
        let mut solver = Eq8Solver::new(6);
        let (mut a, mut a_inv) = (DMatrix::zeros(6, 6), DMatrix::zeros(6, 6));
        for i in 0..300u64 {
            let q = spd(6, i / 5, 0.1);
            let m = spd(6, 1000 + i, 1e-3);
            let lambda = [0.0, 0.3, 1.0, 10.0, 1e4][(i % 5) as usize];
            solver.factor(&q, 0).expect("factor");
            solver.solve_into(&m, lambda, 0, &mut a, &mut a_inv).expect("solve");
            let cold = solve(&q, &m, lambda).expect("solve");
            assert!((&a - &cold).amax() < 1e-10 * cold.amax(), "step {i}");
            assert!((&a * &a_inv - DMatrix::identity(6, 6)).amax() < 1e-8, "step {i}");
        }
    }
}
