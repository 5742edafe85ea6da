"""The random problem of core/benches/trajopt.rs, number for number.

The bench draws everything from one `Lcg(7)` in a fixed order; drawing in the same order here
gives the same matrices, so the peers solve the very problem the cgps figures are timed on.
"""

from dataclasses import dataclass

import numpy as np

from common import Lcg

N = 18
M = 6
T = 500


@dataclass
class TrajoptProblem:
    """The bench's linear-Gaussian model, quadratic cost and nominal.

    f_x[t], f_u[t] for t < T − 1 (f_c = 0); per t < T the cost expansion l_x, l_u, l_xx, l_uu,
    l_ux (m×n); the nominal x̂_t, û_t; and the Q, M of the Eq. 8 figures (λ = 10).
    """

    f_x: list
    f_u: list
    l_x: list
    l_u: list
    l_xx: list
    l_uu: list
    l_ux: list
    x_hat: list
    u_hat: list
    eq8_q: np.ndarray
    eq8_m: np.ndarray
    eq8_lambda: float = 10.0


def bench_problem():
    """Draws the problem in the order of `run()` in core/benches/trajopt.rs."""
    rng = Lcg(7)
    f_x = [np.eye(N) + rng.matrix(N, N) * 0.05 for _ in range(T - 1)]
    f_u = [rng.matrix(N, M) * 0.1 for _ in range(T - 1)]
    l_x, l_u, l_xx, l_uu, l_ux = [], [], [], [], []
    for _ in range(T):
        # The order of the fields of `CostDerivatives { .. }` in the bench.
        l_x.append(rng.vector(N))
        l_u.append(rng.vector(M))
        l_xx.append(rng.spd(N, 0.1))
        l_uu.append(rng.spd(M, 0.5))
        l_ux.append(rng.matrix(M, N) * 0.05)
    x_hat = [rng.vector(N) for _ in range(T)]
    u_hat = [rng.vector(M) for _ in range(T)]
    # The policy terms and A_t of the covariance figures: not used by the peers, but drawn so
    # that the Eq. 8 matrices after them come out the same.
    rng.spd(M, 0.2)
    for _ in range(T):
        rng.vector(M)
    for _ in range(T):
        rng.matrix(M, N)
    for _ in range(T):
        rng.spd(M, 0.5)
    eq8_q = rng.spd(M, 0.5)
    eq8_m = rng.spd(M, 0.1)
    return TrajoptProblem(f_x, f_u, l_x, l_u, l_xx, l_uu, l_ux, x_hat, u_hat, eq8_q, eq8_m)
