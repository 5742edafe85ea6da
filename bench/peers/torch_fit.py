"""PyTorch's L-BFGS on the policy fit of the fit bench, float64 and float32, one thread.

The matched cgps figure: the "threads 1" on-CPU time of `cargo bench -p cgps-core --bench fit`
(f64). The workload is the bench's (core/benches/fit.rs, core/src/fit/):

- 100,000 samples in 400 groups of 250; per group a controller u = K_g x + k_g with
  K_g ~ U(−0.5, 0.5)^{6×18}, k_g ~ U(−1, 1)^6 gives the targets, and the weight is
  W_g = λ_g A_g⁻¹ with A_g⁻¹ = B Bᵀ + I, B ~ U(−0.5, 0.5)^{6×6}, λ_g ~ U(0.1, 2);
- states x_j ~ 0.1·j + U(−2, 2);
- an 18 → 50 softplus → 6 network, W_l ~ N(0, 1/fan_in), b_l = 0, then the input
  normalization refitted to the states' mean and std with the function kept (the first
  layer absorbs it, as `FitParams::refit_normalization` does);
- L(θ) = (1/N) Σ_i ½ r_iᵀ W_g(i) r_i + ½·1e-6·‖W‖² (weights only, not biases),
  r_i = y_i − μ(x_i);
- 100 L-BFGS iterations, memory 10, a strong-Wolfe line search, no tolerance stop.

The numbers are drawn by NumPy (seed 7), not by cgps's generator, so the data are the
bench's in distribution, not value for value; the loss before and after is printed to compare.
cgps uses argmin's L-BFGS with a Moré–Thuente line search; PyTorch's own line search is also
strong-Wolfe, so the evaluations per iteration may differ slightly (both are printed).
"""

import argparse  # noqa: I001  (common first: it sets the thread counts before NumPy loads)

import common
import numpy as np
import torch

SAMPLES = 100_000
STATE_DIM = 18
ACTION_DIM = 6
HIDDEN = 50
GROUPS = 400
L2 = 1e-6
ITERATIONS = 100


def bench_data(rng):
    """States, targets and per-group weights W_g, drawn as core/benches/fit.rs draws them."""
    per_group = SAMPLES // GROUPS
    gains = rng.uniform(-0.5, 0.5, (GROUPS, ACTION_DIM, STATE_DIM))
    offsets = rng.uniform(-1.0, 1.0, (GROUPS, ACTION_DIM))
    b = rng.uniform(-0.5, 0.5, (GROUPS, ACTION_DIM, ACTION_DIM))
    a_inv = b @ b.transpose(0, 2, 1) + np.eye(ACTION_DIM)
    lam = rng.uniform(0.1, 2.0, GROUPS)
    states = 0.1 * np.arange(STATE_DIM) + rng.uniform(-2.0, 2.0, (SAMPLES, STATE_DIM))
    grouped = states.reshape(GROUPS, per_group, STATE_DIM)
    targets = np.einsum("gij,gsj->gsi", gains, grouped) + offsets[:, None, :]
    return states, targets.reshape(SAMPLES, ACTION_DIM), lam[:, None, None] * a_inv


def initial_layers(rng, states):
    """W ~ N(0, 1/fan_in), b = 0, then the normalization refit folded into the first layer.

    The network sees z = (x − mean) / std; W₁' = W₁ diag(std), b₁' = W₁ mean keep
    W₁' z + b₁' = W₁ x.
    """
    w1 = rng.standard_normal((HIDDEN, STATE_DIM)) / np.sqrt(STATE_DIM)
    w2 = rng.standard_normal((ACTION_DIM, HIDDEN)) / np.sqrt(HIDDEN)
    mean, std = states.mean(axis=0), states.std(axis=0)
    return (w1 * std, w1 @ mean, w2, np.zeros(ACTION_DIM)), (states - mean) / std


def fit(inputs, targets, weights, layers, dtype):
    """One fit from `layers`: seconds on-CPU, iterations, evaluations, loss before and after."""
    z = torch.tensor(inputs, dtype=dtype)
    y = torch.tensor(targets, dtype=dtype)
    w = torch.tensor(weights, dtype=dtype)
    params = [torch.tensor(p, dtype=dtype, requires_grad=True) for p in layers]
    w1, b1, w2, b2 = params

    def loss_fn():
        hidden = torch.nn.functional.softplus(z @ w1.T + b1)
        r = (y - (hidden @ w2.T + b2)).view(GROUPS, -1, ACTION_DIM)
        data = 0.5 * (torch.bmm(r, w) * r).sum() / SAMPLES
        return data + 0.5 * L2 * ((w1 * w1).sum() + (w2 * w2).sum())

    optimizer = torch.optim.LBFGS(
        params,
        lr=1.0,
        max_iter=ITERATIONS,
        max_eval=100 * ITERATIONS,
        tolerance_grad=0.0,
        tolerance_change=0.0,
        history_size=10,
        line_search_fn="strong_wolfe",
    )

    def closure():
        optimizer.zero_grad()
        loss = loss_fn()
        loss.backward()
        return loss

    with torch.no_grad():
        before = loss_fn().item()
    start = common.on_cpu_seconds()
    optimizer.step(closure)
    seconds = common.on_cpu_seconds() - start
    with torch.no_grad():
        after = loss_fn().item()
    state = optimizer.state[optimizer._params[0]]
    return seconds, state["n_iter"], state["func_evals"], before, after


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2, help="fits per dtype (default 2)")
    parser.add_argument("--dtype", choices=["float64", "float32", "both"], default="both")
    args = parser.parse_args()
    torch.set_num_threads(1)
    torch.set_num_interop_threads(1)

    rng = np.random.default_rng(7)
    states, targets, weights = bench_data(rng)
    layers, inputs = initial_layers(rng, states)
    print(
        f"torch {torch.__version__}, {torch.get_num_threads()} thread, {SAMPLES} samples, "
        f"{STATE_DIM}->{HIDDEN}->{ACTION_DIM}, {ITERATIONS} L-BFGS iterations"
    )
    dtypes = ["float64", "float32"] if args.dtype == "both" else [args.dtype]
    for name in dtypes:
        times = []
        for _ in range(args.repeats):
            seconds, iterations, evaluations, before, after = fit(
                inputs, targets, weights, layers, getattr(torch, name)
            )
            times.append(seconds)
            print(
                f"fit {name}: on-CPU {seconds:.3f} s ({iterations} iterations, "
                f"{evaluations} evaluations, {1e3 * seconds / evaluations:.1f} ms/evaluation, "
                f"loss {before:.6f} -> {after:.6f})",
                flush=True,
            )
        note = f"{iterations} iterations, {evaluations} evaluations"
        common.report(f"torch policy fit {name}, 1 thread", times, 1, "s", note)


if __name__ == "__main__":
    main()
