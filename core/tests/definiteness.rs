//! The SPD and PSD checks of `check` accept exactly the matrices that the reference test
//! accepts: a symmetry scan by index and `nalgebra`'s Cholesky factorization of a clone (of
//! M + 1e-9·max(1, |M|)·I for PSD). The checks factorize in place in a reused buffer; these
//! tests compare them with the reference on matrices at the edge of each condition, where a
//! difference in the arithmetic would show as a different verdict.

use cgps_core::CoreError;
use cgps_core::check::{self, Definiteness};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The reference verdict: `None` if accepted, else the error's `what`.
fn reference(what: &str, m: &DMatrix<f64>, psd: bool) -> Option<String> {
    let scale = m.amax().max(1.0);
    for i in 0..m.nrows() {
        for j in 0..i {
            if (m[(i, j)] - m[(j, i)]).abs() > 1e-8 * scale {
                return Some(format!("{what} (asymmetric)"));
            }
        }
    }
    let n = m.nrows();
    let factorizes = if psd {
        n == 0 || (m + DMatrix::identity(n, n) * (1e-9 * scale)).cholesky().is_some()
    } else {
        m.clone().cholesky().is_some()
    };
    if factorizes { None } else { Some(what.to_string()) }
}

/// The verdict of `check`: `None` if accepted, else the error's `what` (the time step must be
/// the one given).
fn verdict(r: cgps_core::Result<()>, t: usize) -> Option<String> {
    match r {
        Ok(()) => None,
        Err(CoreError::NotPositiveDefinite { what, t: got }) => {
            assert_eq!(got, t, "time step of {what}");
            Some(what)
        }
        Err(e) => panic!("unexpected error {e:?}"),
    }
}

/// Q diag(λ) Qᵀ with a random orthogonal Q, symmetrized exactly or not at all.
fn with_eigenvalues(rng: &mut ChaCha8Rng, lambda: &[f64]) -> DMatrix<f64> {
    let n = lambda.len();
    let g = DMatrix::from_fn(n, n, |_, _| rng.random_range(-1.0..1.0));
    let q = g.qr().q();
    &q * DMatrix::from_diagonal(&nalgebra::DVector::from_column_slice(lambda)) * q.transpose()
}

/// Matrices near the edge of every condition: the smallest eigenvalue around 0 and around the
/// PSD shift, rank-deficient ones, asymmetry around the tolerance, large and small scales.
fn edge_cases(rng: &mut ChaCha8Rng) -> Vec<DMatrix<f64>> {
    let mut out = Vec::new();
    for n in [1, 2, 3, 5, 6, 7, 8, 9, 13, 18, 20] {
        for &scale in &[1e-6, 0.1, 1.0, 30.0, 1e6] {
            for &low in &[-1e-3, -2e-9, -1e-9, -5e-10, -1e-12, 0.0, 1e-12, 1e-9, 1e-3] {
                let mut lambda: Vec<f64> =
                    (0..n).map(|_| scale * rng.random_range(0.01..1.0)).collect();
                lambda[0] = low * scale.max(1.0);
                let mut m = with_eigenvalues(rng, &lambda);
                // Exactly symmetric half of the time, as rounded by the product otherwise.
                if rng.random_bool(0.5) {
                    m = (&m + m.transpose()) * 0.5;
                }
                out.push(m);
            }
            // Rank deficient: a few outer products.
            let b = DMatrix::from_fn(n, (n / 2).max(1), |_, _| scale * rng.random_range(-1.0..1.0));
            out.push(&b * b.transpose());
            // Asymmetry around the tolerance.
            for &skew in &[1e-10, 9e-9, 1e-8, 1.1e-8, 1e-6] {
                let mut m = with_eigenvalues(rng, &vec![scale; n]);
                m = (&m + m.transpose()) * 0.5;
                if n > 1 {
                    let amax = m.amax().max(1.0);
                    m[(n - 1, 0)] += skew * amax;
                }
                out.push(m);
            }
            // Indefinite and random symmetric.
            let r = DMatrix::from_fn(n, n, |_, _| scale * rng.random_range(-1.0..1.0));
            out.push(&r + r.transpose());
        }
        out.push(DMatrix::zeros(n, n));
        out.push(DMatrix::identity(n, n));
    }
    out
}

#[test]
fn spd_and_psd_agree_with_the_reference_at_every_edge() {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    let cases = edge_cases(&mut rng);
    let mut seen = [0usize; 3];
    // One workspace over all sizes, so stale buffer contents from a larger matrix are present.
    let mut ws = Definiteness::new();
    for (t, m) in cases.iter().enumerate() {
        for psd in [false, true] {
            let want = reference("m", m, psd);
            let (got_ws, got_fresh) = if psd {
                (verdict(ws.psd("m", t, m), t), verdict(check::psd("m", t, m), t))
            } else {
                (verdict(ws.spd("m", t, m), t), verdict(check::spd("m", t, m), t))
            };
            assert_eq!(got_ws, want, "case {t} (psd = {psd}): {m}");
            assert_eq!(got_fresh, want, "case {t} (psd = {psd}), fresh workspace");
            seen[match &want {
                None => 0,
                Some(w) if w.ends_with("(asymmetric)") => 1,
                Some(_) => 2,
            }] += 1;
        }
    }
    // The cases exercise every verdict, many times each.
    assert!(seen.iter().all(|&c| c > 50), "verdicts accepted/asymmetric/indefinite: {seen:?}");
}

#[test]
fn the_psd_shift_decides_exactly_as_the_reference() {
    // diag(1, …, 1, −c): accepted iff 1e-9·scale > c up to rounding in the factorization.
    let mut ws = Definiteness::new();
    for n in [1, 2, 6, 18] {
        for c in [0.0, 1e-10, 5e-10, 9.99e-10, 1e-9, 1.0001e-9, 2e-9, 1e-6] {
            for scale in [1.0, 1e3] {
                let mut m = DMatrix::identity(n, n) * scale;
                m[(n - 1, n - 1)] = -c * scale;
                assert_eq!(
                    verdict(ws.psd("s", 0, &m), 0),
                    reference("s", &m, true),
                    "n = {n}, c = {c}, scale = {scale}"
                );
            }
        }
    }
    let mut m = DMatrix::identity(3, 3);
    m[(2, 2)] = -5e-10;
    assert!(ws.psd("s", 0, &m).is_ok(), "within the shift");
    m[(2, 2)] = -2e-9;
    assert!(ws.psd("s", 0, &m).is_err(), "beyond the shift");
    // SPD has no shift: singular is refused.
    m[(2, 2)] = 0.0;
    assert!(ws.spd("a", 0, &m).is_err(), "a singular matrix is not SPD");
    assert!(ws.psd("s", 0, &m).is_ok(), "a singular matrix is PSD");
}

#[test]
fn non_finite_entries_get_the_reference_verdict() {
    // The constructors reject non-finite values before these checks run; the checks on their
    // own still give the reference's verdict.
    let mut ws = Definiteness::new();
    for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
        for n in [1, 2, 4, 7] {
            for (i, j) in [(0, 0), (n - 1, 0), (0, n - 1), (n - 1, n - 1), (n / 2, n / 2)] {
                let mut m = DMatrix::identity(n, n) * 2.0;
                m[(i, j)] = bad;
                for psd in [false, true] {
                    let got = if psd { ws.psd("m", 3, &m) } else { ws.spd("m", 3, &m) };
                    assert_eq!(
                        verdict(got, 3),
                        reference("m", &m, psd),
                        "{bad} at ({i}, {j}) of {n}x{n}, psd = {psd}"
                    );
                }
            }
        }
    }
}

#[test]
fn a_non_square_matrix_is_a_typed_error() {
    let m = DMatrix::identity(3, 2);
    assert!(matches!(check::spd("a_cov", 4, &m), Err(CoreError::DimensionMismatch { .. })));
    assert!(matches!(check::psd("s_cov", 4, &m), Err(CoreError::DimensionMismatch { .. })));
}

#[test]
fn finite_rejects_every_non_finite_value_at_any_position() {
    for len in [0, 1, 3, 4, 5, 8, 17, 324] {
        let values = vec![0.5; len];
        assert!(check::finite(|| "v".into(), &values).is_ok());
        for i in 0..len {
            for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                let mut v = values.clone();
                v[i] = bad;
                assert!(
                    matches!(check::finite(|| "v".into(), &v), Err(CoreError::NonFinite { .. })),
                    "{bad} at {i} of {len}"
                );
            }
        }
    }
    // The largest finite values are finite.
    assert!(check::finite(|| "v".into(), &[f64::MAX, f64::MIN, f64::MIN_POSITIVE, -0.0]).is_ok());
}
