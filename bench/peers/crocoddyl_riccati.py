"""Crocoddyl's DDP backward pass (Riccati recursion) on the LQ problem of the trajopt bench.

The matched cgps figure: "mean backward pass (Eq. 3-5), per step" of
`cargo bench -p cgps-core --bench trajopt`. Same n = 18, m = 6, T = 500 knots, and the same
matrices (trajopt_problem.py draws them as the bench does): knot t < T − 1 is an
`ActionModelLQR` with A = f_x,t, B = f_u,t, Q = l_xx,t, R = l_uu,t, N = l_ux,tᵀ, q = l_x,t,
r = l_u,t; knot T − 1 is the terminal model. The candidate is the bench's nominal (x̂, û),
which is not dynamics-consistent, so the pass carries the gaps, as ours carries the defects.

Only `solver.backwardPass()` is timed, after one `calcDiff()`; the figure is per knot (T).
"""

import argparse  # noqa: I001  (common first: it sets the thread counts before NumPy loads)

import common
import crocoddyl
import numpy as np

from trajopt_problem import M, N, T, bench_problem


def build_solver(problem):
    """A SolverDDP on T knots with the bench's matrices, its derivatives computed once."""
    running = []
    for t in range(T - 1):
        running.append(
            crocoddyl.ActionModelLQR(
                problem.f_x[t],
                problem.f_u[t],
                problem.l_xx[t],
                problem.l_uu[t],
                problem.l_ux[t].T.copy(),
                np.zeros(N),
                problem.l_x[t],
                problem.l_u[t],
            )
        )
    last = T - 1
    terminal = crocoddyl.ActionModelLQR(
        np.eye(N),
        np.zeros((N, M)),
        problem.l_xx[last],
        problem.l_uu[last],
        problem.l_ux[last].T.copy(),
        np.zeros(N),
        problem.l_x[last],
        problem.l_u[last],
    )
    shooting = crocoddyl.ShootingProblem(problem.x_hat[0], running, terminal)
    solver = crocoddyl.SolverDDP(shooting)
    solver.setCandidate(list(problem.x_hat), list(problem.u_hat[: T - 1]), False)
    solver.calcDiff()
    return solver


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=41, help="timed passes (default 41)")
    args = parser.parse_args()

    solver = build_solver(bench_problem())
    print(f"crocoddyl {crocoddyl.__version__}, SolverDDP.backwardPass, n = {N}, m = {M}, T = {T}")
    times = common.time_runs(solver.backwardPass, args.repeats)
    gain = np.asarray(solver.K[0])
    if gain.shape != (M, N) or not np.all(np.isfinite(gain)):
        raise SystemExit(f"unexpected feedback gain K_0: shape {gain.shape}")
    common.report("crocoddyl backward pass, per knot", times, T, "us")


if __name__ == "__main__":
    main()
