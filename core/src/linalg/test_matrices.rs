//! Test matrices shared by the kernels' tests.

use nalgebra::DMatrix;

/// A random SPD matrix B Bᵀ + shift·I from an LCG seeded with `seed`.
pub(crate) fn random_spd(n: usize, seed: u64, shift: f64) -> DMatrix<f64> {
    let mut s = seed;
    let b = DMatrix::from_fn(n, n, |_, _| {
        s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        ((s >> 11) as f64 / (1u64 << 53) as f64) - 0.5
    });
    &b * b.transpose() + DMatrix::identity(n, n) * shift
}
