"""What every peer script shares: one thread, on-CPU timing, and the result lines.

Import it before numpy, scipy, torch or crocoddyl: the thread counts of their BLAS and OpenMP
pools are read from the environment when those libraries load.
"""

import json
import os
import statistics
import time

for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
    os.environ[_var] = "1"

import numpy as np  # noqa: E402  (after the thread counts are set)


def on_cpu_seconds():
    """The calling thread's on-CPU time, s (CLOCK_THREAD_CPUTIME_ID).

    Like cgps's benches (`/proc/thread-self/schedstat`) it leaves out the time the thread
    waited for a core while other jobs held it.
    """
    return time.thread_time()


def time_runs(run, repeats, warm_up=1):
    """On-CPU seconds of each of `repeats` calls of `run`, after `warm_up` untimed calls."""
    for _ in range(warm_up):
        run()
    times = []
    for _ in range(repeats):
        start = on_cpu_seconds()
        run()
        times.append(on_cpu_seconds() - start)
    return times


def report(figure, seconds, per, unit, note=""):
    """Prints a figure's minimum and median, each divided by `per`, in `unit` (s, ms or us).

    One line for people, then one `result` line of JSON that run.py reads.
    """
    scale = {"s": 1.0, "ms": 1e3, "us": 1e6}[unit] / per
    low, mid = min(seconds) * scale, statistics.median(seconds) * scale
    print(f"{figure:<48} on-CPU min {low:10.3f} median {mid:10.3f} {unit} ({len(seconds)} runs)")
    line = {"figure": figure, "unit": unit, "min": low, "median": mid, "runs": len(seconds)}
    if note:
        line["note"] = note
    print("result " + json.dumps(line), flush=True)


class Lcg:
    """The random numbers of core/benches/trajopt.rs, draw for draw.

    The same 64-bit linear congruential generator, mapped to [-0.5, 0.5); matrices are filled
    column by column, as nalgebra's `DMatrix::from_fn` fills them.
    """

    def __init__(self, seed):
        self.state = seed

    def next(self):
        self.state = (self.state * 6364136223846793005 + 1442695040888963407) % (1 << 64)
        return (self.state >> 11) / float(1 << 53) - 0.5

    def matrix(self, rows, cols):
        """A rows×cols array, drawn column by column."""
        values = [self.next() for _ in range(rows * cols)]
        return np.array(values).reshape(cols, rows).T.copy()

    def vector(self, n):
        return np.array([self.next() for _ in range(n)])

    def spd(self, n, shift):
        """B Bᵀ / n + shift·I with B = matrix(n, n): the bench's `Lcg::spd`."""
        b = self.matrix(n, n)
        return b @ b.T / n + shift * np.eye(n)
