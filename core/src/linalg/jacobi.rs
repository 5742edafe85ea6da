//! Symmetric eigendecomposition by Jacobi rotations, for small matrices such as the m×m ones
//! of Eq. 8.

use nalgebra::{DMatrix, DVector};

use super::specialize::{dim, with_dim};

/// |θ| above which a Jacobi rotation's square roots round away (θ² + 1 = θ² for θ > 2²⁷).
const TINY_ROTATION_THETA: f64 = 134_217_728.0;

/// Rotations whose parameters are computed together before any of them is applied.
const ROTATION_BATCH: usize = 8;

/// One Jacobi rotation of the plane (p, q): tan `t`, cos `c`, sin `s`.
#[derive(Debug, Clone, Copy, Default)]
struct Rotation {
    p: usize,
    q: usize,
    t: f64,
    c: f64,
    s: f64,
}

/// The pair `k` of round `round` of the circle-method round robin over `np` (even) indices:
/// index `np − 1` stays fixed and the others turn, so the `np − 1` rounds of `np / 2` disjoint
/// pairs cover every pair once. Returned as (smaller, larger).
fn round_robin_pair(round: usize, k: usize, np: usize) -> (usize, usize) {
    let turning = np - 1;
    let (x, y) = if k == 0 {
        (np - 1, round)
    } else {
        ((round + k) % turning, (round + turning - k) % turning)
    };
    (x.min(y), x.max(y))
}

/// Symmetric eigendecomposition by Jacobi rotations: on return `a` is overwritten, `values`
/// holds the eigenvalues and the columns of `vectors` the orthonormal eigenvectors, so the
/// input equals `vectors · diag(values) · vectorsᵀ`.
///
/// Jacobi is used instead of a QR-based solver because it reaches full relative accuracy on
/// the small matrices of Eq. 8, runs without allocating, and needs fewer sweeps the closer the
/// input is to diagonal (a warm start, see [`crate::trajopt::eq8::Eq8Solver`]). Returns
/// `false` if the sweeps did not reduce the off-diagonal mass to roundoff (not expected for
/// finite input).
///
/// A sweep visits the pairs in round-robin order (the parallel ordering of Brent and Luk):
/// each round is a set of disjoint pairs, whose rotations do not change each other's a_pp,
/// a_qq, a_pq. Their angles are therefore computed together from the same matrix, exactly as
/// one after the other, and their square roots and divisions (the latency of a rotation)
/// overlap instead of forming one dependency chain through the sweep.
pub fn jacobi_eigen(
    a: &mut DMatrix<f64>,
    values: &mut DVector<f64>,
    vectors: &mut DMatrix<f64>,
) -> bool {
    let n = a.nrows();
    vectors.fill_with_identity();
    let converged = with_dim!(n, jacobi_slices(n, a.as_mut_slice(), vectors.as_mut_slice()));
    for i in 0..n {
        values[i] = a[(i, i)];
    }
    converged
}

/// [`jacobi_eigen`] on column-major slices (`v` starts as the identity), `n` specialized.
fn jacobi_slices<const N: usize>(n: usize, a: &mut [f64], v: &mut [f64]) -> bool {
    let n = dim::<N>(n);
    let (a, v) = (&mut a[..n * n], &mut v[..n * n]);
    // The convergence test sums squares of entries, which overflow above about 1e154 and
    // underflow below about 1e-154; either makes the test pass before any rotation. A matrix
    // outside [2⁻³⁰⁰, 2³⁰⁰] is therefore scaled by a power of two first (exact for every entry
    // that stays a normal number) and scaled back at the end; the rotations do not depend on
    // the scale. Inside that range nothing is scaled, so the arithmetic is the same as
    // without this step.
    let exponent = scale_exponent(a);
    scale_by_power_of_two(a, -exponent);
    let converged = sweeps::<N>(n, a, v);
    scale_by_power_of_two(a, exponent);
    converged
}

/// The exponent e with 2^e near the largest |entry|, when that entry is outside
/// [2⁻³⁰⁰, 2³⁰⁰]; 0 inside it (and for a zero or non-finite matrix).
fn scale_exponent(a: &[f64]) -> i32 {
    let largest = a.iter().fold(0.0_f64, |m, x| m.max(x.abs()));
    let (low, high) = (2f64.powi(-300), 2f64.powi(300));
    if largest.is_finite() && largest > 0.0 && !(low..=high).contains(&largest) {
        largest.log2().floor() as i32
    } else {
        0
    }
}

/// Multiplies every entry by 2^e, in steps that keep each factor a normal number.
fn scale_by_power_of_two(a: &mut [f64], e: i32) {
    let mut left = e;
    while left != 0 {
        let step = left.clamp(-1000, 1000);
        let factor = 2f64.powi(step);
        a.iter_mut().for_each(|x| *x *= factor);
        left -= step;
    }
}

/// The Jacobi sweeps of [`jacobi_slices`] on a matrix of moderate scale.
fn sweeps<const N: usize>(n: usize, a: &mut [f64], v: &mut [f64]) -> bool {
    const MAX_SWEEPS: usize = 60;
    let n = dim::<N>(n);
    let (a, v) = (&mut a[..n * n], &mut v[..n * n]);
    let total: f64 = a.iter().map(|x| x * x).sum();
    let np = n + (n & 1);
    let mut converged = n <= 1;
    let mut batch = [Rotation::default(); ROTATION_BATCH];
    for sweep in 0..MAX_SWEEPS {
        if n <= 1 {
            break;
        }
        let mut off = 0.0;
        for q in 1..n {
            for p in 0..q {
                off += a[p + q * n] * a[p + q * n];
            }
        }
        if off <= 1e-32 * total || off == 0.0 {
            converged = true;
            break;
        }
        // The first sweeps skip entries well below the average off-diagonal size (the
        // threshold strategy of cyclic Jacobi), which saves rotations on warm starts.
        let skip_below = if sweep < 3 { 0.2 * (off / (n * n) as f64).sqrt() } else { 0.0 };
        for round in 0..np - 1 {
            let mut k = 0;
            while k < np / 2 {
                let mut len = 0;
                while k < np / 2 && len < ROTATION_BATCH {
                    let (p, q) = round_robin_pair(round, k, np);
                    k += 1;
                    if q >= n {
                        continue;
                    }
                    if let Some(rotation) = rotation_for::<N>(a, n, p, q, skip_below) {
                        batch[len] = rotation;
                        len += 1;
                    }
                }
                for rotation in &batch[..len] {
                    rotate::<N>(a, v, n, rotation);
                }
            }
        }
    }
    converged
}

/// The rotation that zeroes a_pq, or `None` when a_pq is dropped (below roundoff of its
/// diagonal: it moves the eigenvalues only at second order, and dropping it is what ends
/// warm-started sweeps) or skipped (below `skip_below` in an early sweep).
fn rotation_for<const N: usize>(
    a: &mut [f64],
    n: usize,
    p: usize,
    q: usize,
    skip_below: f64,
) -> Option<Rotation> {
    let n = dim::<N>(n);
    let apq = a[p + q * n];
    let (app, aqq) = (a[p + p * n], a[q + q * n]);
    if apq.abs() <= 1e-3 * f64::EPSILON * (app.abs() + aqq.abs()) {
        a[p + q * n] = 0.0;
        a[q + p * n] = 0.0;
        return None;
    }
    if apq.abs() < skip_below {
        return None;
    }
    let theta = (aqq - app) / (2.0 * apq);
    // t = tan of the rotation angle, the smaller root of t² + 2θt − 1 = 0, and c = cos. Past
    // |θ| = 2²⁷, θ² + 1 rounds to θ² and t² + 1 to 1, so the two square roots are skipped with
    // bitwise the same t and c (late sweeps rotate by such tiny angles).
    let (t, c) = if theta.abs() > TINY_ROTATION_THETA {
        (theta.signum() / (theta.abs() + theta.abs()), 1.0)
    } else {
        let t = if theta == 0.0 {
            1.0
        } else {
            theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt())
        };
        (t, 1.0 / (t * t + 1.0).sqrt())
    };
    Some(Rotation { p, q, t, c, s: t * c })
}

/// Applies a rotation to the symmetric `a` (rows and columns p, q) and to the eigenvectors.
fn rotate<const N: usize>(a: &mut [f64], v: &mut [f64], n: usize, rotation: &Rotation) {
    let n = dim::<N>(n);
    let (a, v) = (&mut a[..n * n], &mut v[..n * n]);
    let Rotation { p, q, t, c, s } = *rotation;
    let (app, aqq, apq) = (a[p + p * n], a[q + q * n], a[p + q * n]);
    // Columns p and q (contiguous) for every row, mirrored into rows p and q; the 2×2 block
    // is then overwritten, which is the same arithmetic as skipping k ∈ {p, q} without a
    // branch in the loop.
    for k in 0..n {
        let akp = a[k + p * n];
        let akq = a[k + q * n];
        a[k + p * n] = c * akp - s * akq;
        a[k + q * n] = s * akp + c * akq;
    }
    for k in 0..n {
        a[p + k * n] = a[k + p * n];
        a[q + k * n] = a[k + q * n];
    }
    a[p + p * n] = app - t * apq;
    a[q + q * n] = aqq + t * apq;
    a[p + q * n] = 0.0;
    a[q + p * n] = 0.0;
    for k in 0..n {
        let vkp = v[k + p * n];
        let vkq = v[k + q * n];
        v[k + p * n] = c * vkp - s * vkq;
        v[k + q * n] = s * vkp + c * vkq;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linalg::scaled_outer_into;

    fn spd(n: usize, seed: u64) -> DMatrix<f64> {
        crate::linalg::test_matrices::random_spd(n, seed, 0.1)
    }

    #[test]
    fn jacobi_reconstructs_the_matrix() {
        // 1–8 run the specialized kernels (7 with a dummy index in the round robin), 11 and
        // 12 the run-time dimension.
        for n in [1, 2, 3, 6, 7, 8, 11, 12] {
            let a = spd(n, 9) - DMatrix::identity(n, n) * 0.4;
            let mut work = a.clone();
            let mut values = DVector::zeros(n);
            let mut vectors = DMatrix::zeros(n, n);
            assert!(jacobi_eigen(&mut work, &mut values, &mut vectors), "n = {n}");
            let mut rebuilt = DMatrix::zeros(n, n);
            scaled_outer_into(&vectors, &values, &mut rebuilt);
            let scale = a.amax();
            assert!((&rebuilt - &a).amax() < 1e-13 * scale, "n = {n}");
            assert!((vectors.transpose() * &vectors - DMatrix::identity(n, n)).amax() < 1e-13);
        }
    }

    #[test]
    fn round_robin_visits_every_pair_once() {
        for np in (2..=12).step_by(2) {
            let mut seen = vec![0; np * np];
            for round in 0..np - 1 {
                let mut in_round = vec![false; np];
                for k in 0..np / 2 {
                    let (p, q) = round_robin_pair(round, k, np);
                    assert!(p < q && q < np);
                    assert!(!in_round[p] && !in_round[q], "pairs of a round are disjoint");
                    in_round[p] = true;
                    in_round[q] = true;
                    seen[p + q * np] += 1;
                }
            }
            for q in 1..np {
                for p in 0..q {
                    assert_eq!(seen[p + q * np], 1, "pair ({p}, {q}) of {np}");
                }
            }
        }
    }
}
