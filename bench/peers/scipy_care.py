"""SciPy's `solve_continuous_are` on Eq. 8 of the trajopt bench, 6×6 (informational).

The matched cgps figure: "Eq. 8 closed form 6x6 (factor Q + cold solve)" of
`cargo bench -p cgps-core --bench trajopt`. Eq. 8, A Q A + (λ − 1) A − λ M = 0, is a
continuous algebraic Riccati equation,

    Fᵀ X + X F − X G Rinv Gᵀ X + H = 0   with  F = −(λ − 1)/2 · I, G Gᵀ = Q, R = I, H = λ M,

whose stabilizing solution X is A. This script solves it for the bench's Q, M and λ = 10
(trajopt_problem.py draws them as the bench does), the Cholesky factor G of Q included in the
timed call, and checks that X is Eq. 8's closed-form solution. A generic CARE solver (an
ordered Schur decomposition of the 12×12 Hamiltonian) is what the closed form replaces.
"""

import argparse  # noqa: I001  (common first: it sets the thread counts before NumPy loads)

import common
import numpy as np
import scipy
from scipy.linalg import cholesky, solve_continuous_are

from trajopt_problem import M, bench_problem

# Calls per timed run: a call takes milliseconds, most of them in SciPy's Python code.
BATCH = 20


def care_eq8(q, m, lam):
    """Eq. 8's A as SciPy's CARE solution."""
    g = cholesky(q, lower=True)
    f = -0.5 * (lam - 1.0) * np.eye(len(q))
    return solve_continuous_are(f, g, lam * m, np.eye(len(q)))


def closed_form_eq8(q, m, lam):
    """Eq. 8's A in closed form (core/src/trajopt/eq8.rs), for the check."""
    low = cholesky(q, lower=True)
    c = low.T @ m @ low
    c_eig, v = np.linalg.eigh(c)
    b_eig = 0.5 * ((1.0 - lam) + np.sqrt((lam - 1.0) ** 2 + 4.0 * lam * c_eig))
    b = v @ np.diag(b_eig) @ v.T
    low_inv = np.linalg.inv(low)
    return low_inv.T @ b @ low_inv


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=31, help="timed batches (default 31)")
    args = parser.parse_args()

    problem = bench_problem()
    q, m, lam = problem.eq8_q, problem.eq8_m, problem.eq8_lambda
    a = care_eq8(q, m, lam)
    residual = np.abs(a @ q @ a + (lam - 1.0) * a - lam * m).max()
    gap = np.abs(a - closed_form_eq8(q, m, lam)).max()
    if residual > 1e-8 or gap > 1e-8:
        raise SystemExit(f"CARE solution is not Eq. 8's: residual {residual:.1e}, gap {gap:.1e}")
    print(f"scipy {scipy.__version__}, solve_continuous_are, Eq. 8 {M}x{M}, lambda = {lam}")
    print(f"  Eq. 8 residual {residual:.1e}, difference from the closed form {gap:.1e}")

    def batch():
        for _ in range(BATCH):
            care_eq8(q, m, lam)

    times = common.time_runs(batch, args.repeats)
    common.report("scipy CARE on Eq. 8 6x6, per call", times, BATCH, "us")


if __name__ == "__main__":
    main()
