//! Deterministic pseudo-random matrices and systems, reproducible from a seed without a
//! random-number crate, so that a test's data never moves with a dependency.

use nalgebra::{DMatrix, DVector};

use crate::systems::LinearSystem;

/// A deterministic pseudo-random matrix with entries in [−0.5, 0.5).
pub fn random_matrix(rows: usize, cols: usize, seed: u64) -> DMatrix<f64> {
    let mut s = seed.wrapping_mul(0x9e37_79b9_7f4a_7c15).wrapping_add(1);
    DMatrix::from_fn(rows, cols, |_, _| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    })
}

/// A random SPD matrix B Bᵀ + shift I.
pub fn random_spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
    let b = random_matrix(n, n, seed);
    &b * b.transpose() + DMatrix::identity(n, n) * shift
}

/// A stable-ish random linear system x' = (I + 0.2 R) x + B u + c.
pub fn random_linear_system(n: usize, m: usize, seed: u64, offset: f64) -> LinearSystem {
    LinearSystem {
        a: DMatrix::identity(n, n) + random_matrix(n, n, seed) * 0.2,
        b: random_matrix(n, m, seed + 1),
        c: DVector::from_element(n, offset),
    }
}
