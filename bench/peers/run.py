"""Runs cgps's benchmarks and their peers side by side and prints one table.

Called by run.sh (see README.md): `run.py [GROUP ...]` with the groups trajopt (Crocoddyl,
SciPy), fit (PyTorch), linearize (MuJoCo) and overhead (cgps only); all by default.

It builds the cgps bench binaries once, then runs PEERS_ROUNDS rounds (default 3). In a round
every selected group runs its cgps bench and its peers back to back, cgps first in even
rounds and the peers first in odd ones, so that both sides of a ratio see the same load.
Every figure is on-CPU time. Over the rounds a figure's minimum is the smallest of the
rounds' minima and its median the median of the rounds' medians, the same for both sides.
Each run's full output is kept under target/peers-logs/.
"""

import json
import os
import re
import statistics
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent.parent


@dataclass
class Bench:
    """A cgps bench target: `cargo bench -p PACKAGE --bench NAME`."""

    package: str
    name: str
    env: dict = field(default_factory=dict)


@dataclass
class Row:
    """One line of the table: a cgps figure, and the peer figure it is compared with.

    `cgps` reads (min, median) from the cgps bench's output, or None when its label is not
    there; `peer` names the `figure` of a peer's result line (None: cgps only).
    """

    title: str
    unit: str
    cgps_label: str
    cgps: object
    peer: str = None
    peer_name: str = ""
    cgps_note: object = None


def line_after(text, label):
    """The rest of the first output line that starts with `label` (spaces before it allowed)."""
    for line in text.splitlines():
        stripped = line.strip()
        if stripped.startswith(label):
            return stripped[len(label) :]
    return None


def numbers(text):
    return [float(x) for x in re.findall(r"[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?", text)]


def trajopt_figure(label):
    """`LABEL wall median A min B | on-CPU median C min D us` -> (D, C)."""

    def parse(text):
        rest = line_after(text, label)
        found = rest and re.search(r"on-CPU median\s+(\S+)\s+min\s+(\S+)", rest)
        return (float(found.group(2)), float(found.group(1))) if found else None

    return parse


def linearize_figure(label):
    """`LABEL  wall-min wall-median  cpu-min cpu-median  (note)` -> (cpu-min, cpu-median)."""

    def parse(text):
        rest = line_after(text, label)
        values = numbers(rest.split("(")[0]) if rest is not None else []
        return (values[2], values[3]) if len(values) >= 4 else None

    return parse


def fit_figure(text):
    """`threads 1, R runs: ... on-CPU (sum over threads) min A s, median B s` -> (A, B)."""
    rest = line_after(text, "threads 1,")
    found = rest and re.search(r"on-CPU \(sum over threads\) min\s+(\S+) s, median\s+(\S+) s", rest)
    return (float(found.group(1)), float(found.group(2))) if found else None


def fit_counts(text):
    """The iterations and evaluations of the first 1-thread fit."""
    rest = line_after(text, "fit ")
    found = rest and re.search(r"\((\d+) iterations, (\d+) evaluations", rest)
    return f"{found.group(1)} iterations, {found.group(2)} evaluations" if found else None


def overhead_figure(label, pattern, pick):
    """One number per run of job_overhead: group `pick` of `pattern` after `label`."""

    def parse(text):
        rest = line_after(text, label)
        found = rest and re.search(pattern, rest)
        if not found:
            return None
        value = float(found.group(pick))
        return (value, value)

    return parse


TRAJOPT = Bench("cgps-core", "trajopt")
FIT = Bench("cgps-core", "fit")
LINEARIZE = Bench("cgps-sim", "linearize")
OVERHEAD = Bench("cgps-coordinator", "job_overhead")

MEAN_PASS = "mean backward pass (Eq. 3-5), per step"
EQ8_COLD = "Eq. 8 closed form 6x6 (factor Q + cold solve)"
WALKER_FD = "walker forward FD, 1 thread, per step"
WALKER_STEP = "walker Markov step"
OVERHEAD_LINE = "coordinator overhead per job (the coordinator process's on-CPU time):"
ROUND_TRIP_LINE = "worker in its own process: round trip (no compute)"
TCP_LINE = "the same bytes over plain TCP on loopback (the transport's floor):"

# Each group: its cgps bench, its peer commands (script and arguments) and its rows.
GROUPS = {
    "trajopt": (
        TRAJOPT,
        [["crocoddyl_riccati.py"], ["scipy_care.py"]],
        [
            Row(
                "LQ backward pass, n 18, m 6, T 500, per knot",
                "µs",
                MEAN_PASS,
                trajopt_figure(MEAN_PASS),
                "crocoddyl backward pass, per knot",
                "Crocoddyl",
            ),
            Row(
                "Eq. 8, 6×6: closed form (cold) vs CARE solver",
                "µs",
                EQ8_COLD,
                trajopt_figure(EQ8_COLD),
                "scipy CARE on Eq. 8 6x6, per call",
                "SciPy",
            ),
        ],
    ),
    "fit": (
        FIT,
        [["torch_fit.py", "--repeats", "{fit_reps}"]],
        [
            Row(
                "policy fit, 1 thread (cgps f64 vs f64)",
                "s",
                "threads 1,",
                fit_figure,
                "torch policy fit float64, 1 thread",
                "PyTorch f64",
                fit_counts,
            ),
            Row(
                "policy fit, 1 thread (cgps f64 vs f32)",
                "s",
                "threads 1,",
                fit_figure,
                "torch policy fit float32, 1 thread",
                "PyTorch f32",
                fit_counts,
            ),
        ],
    ),
    "linearize": (
        LINEARIZE,
        [["mujoco_walker_fd.py"]],
        [
            Row(
                "walker forward differences, per step",
                "µs",
                WALKER_FD,
                linearize_figure(WALKER_FD),
                "mujoco mjd_transitionFD forward, per step",
                "MuJoCo",
            ),
            Row(
                "walker step (one Markov step)",
                "µs",
                WALKER_STEP,
                linearize_figure(WALKER_STEP),
                "mujoco mj_step, per step",
                "MuJoCo",
            ),
        ],
    ),
    "overhead": (
        OVERHEAD,
        [],
        [
            Row(
                "coordinator overhead per job, on-CPU (target ≤ 2.5 ms)",
                "ms",
                OVERHEAD_LINE,
                overhead_figure(OVERHEAD_LINE, r"^\s*(\S+) ms", 1),
            ),
            Row(
                "job round trip, worker in its own process (median)",
                "ms",
                ROUND_TRIP_LINE,
                overhead_figure(ROUND_TRIP_LINE, r"median\s+(\S+) ms", 1),
            ),
            Row(
                "the same bytes over plain TCP on loopback (median)",
                "ms",
                TCP_LINE,
                overhead_figure(TCP_LINE, r"median\s+(\S+) ms", 1),
            ),
        ],
    ),
}

ALIASES = {
    "crocoddyl": "trajopt",
    "scipy": "trajopt",
    "torch": "fit",
    "pytorch": "fit",
    "mujoco": "linearize",
    "job_overhead": "overhead",
    "coordinator": "overhead",
}


def load_average():
    return " ".join(Path("/proc/loadavg").read_text().split()[:3])


def stamp():
    return time.strftime("%Y-%m-%d %H:%M:%S %Z")


def git(*args):
    done = subprocess.run(["git", *args], cwd=REPO, capture_output=True, text=True)
    return done.stdout.strip()


def cpu_model():
    """The first CPU's name, family and model, as /proc/cpuinfo gives them."""
    fields = {}
    for line in Path("/proc/cpuinfo").read_text().splitlines():
        key, _, value = line.partition(":")
        fields.setdefault(key.strip(), value.strip())
    name = fields.get("model name", "unknown CPU")
    return f"{name} (family {fields.get('cpu family', '?')}, model {fields.get('model', '?')})"


def build(benches):
    """Builds the bench binaries (one cargo call per package); returns {bench name: (exe, dir)}."""
    by_package = {}
    for bench in benches:
        by_package.setdefault(bench.package, []).append(bench.name)
    found = {}
    for package, names in by_package.items():
        command = [
            "cargo",
            "bench",
            "--no-run",
            "--message-format=json-render-diagnostics",
            "-p",
            package,
        ]
        for name in names:
            command += ["--bench", name]
        print("$ " + " ".join(command), flush=True)
        # Cargo's progress (and any wait for the build directory's lock) goes to stderr.
        done = subprocess.run(command, cwd=REPO, stdout=subprocess.PIPE, text=True)
        if done.returncode != 0:
            sys.exit(f"building the {package} benches failed")
        for line in done.stdout.splitlines():
            message = json.loads(line) if line.startswith("{") else {}
            target = message.get("target", {})
            if (
                message.get("reason") == "compiler-artifact"
                and "bench" in target.get("kind", [])
                and message.get("executable")
                and target.get("name") in names
            ):
                manifest_dir = Path(message["manifest_path"]).parent
                found[target["name"]] = (message["executable"], manifest_dir)
    missing = [b.name for b in benches if b.name not in found]
    if missing:
        sys.exit(f"cargo built no executable for the benches {missing}")
    return found


def run_cgps(bench, executable, log):
    """Runs one bench binary as `cargo bench` would (in its package's directory)."""
    exe, manifest_dir = executable
    env = dict(os.environ, CARGO_MANIFEST_DIR=str(manifest_dir), **bench.env)
    done = subprocess.run(
        [exe, "--bench"], cwd=manifest_dir, env=env, capture_output=True, text=True
    )
    log.write_text(done.stdout + done.stderr)
    if done.returncode != 0:
        print(f"  cgps {bench.name} exited with {done.returncode} (log: {log})", flush=True)
    return done.stdout


def run_peer(command, log, fit_reps):
    """Runs one peer script; returns {figure: result} from its `result` lines."""
    args = [arg.format(fit_reps=fit_reps) for arg in command]
    env = dict(os.environ, OMP_NUM_THREADS="1", MKL_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, str(HERE / args[0]), *args[1:]],
        cwd=HERE,
        env=env,
        capture_output=True,
        text=True,
    )
    log.write_text(done.stdout + done.stderr)
    if done.returncode != 0:
        print(f"  peer {args[0]} exited with {done.returncode} (log: {log})", flush=True)
    results = {}
    for line in done.stdout.splitlines():
        if line.startswith("result "):
            result = json.loads(line[len("result ") :])
            results[result["figure"]] = result
    return results


def record_cgps(rows, text, rounds, notes):
    """Adds this run's cgps figure of every row to `rounds` (None where the label is missing)."""
    for row in rows:
        rounds.setdefault(row.title, []).append(row.cgps(text))
        note = row.cgps_note(text) if row.cgps_note else None
        if note:
            notes[row.title] = note


def record_peer(rows, results, rounds, notes):
    """Adds a peer run's figures to `rounds`, for the rows that compare with them."""
    for row in rows:
        result = results.get(row.peer)
        if result:
            rounds.setdefault(row.title, []).append((result["min"], result["median"]))
            if "note" in result:
                notes[row.title] = result["note"]


def combine(pairs):
    """(min, median) over rounds: the smallest minimum and the median of the medians."""
    pairs = [p for p in pairs if p is not None]
    if not pairs:
        return None
    return min(p[0] for p in pairs), statistics.median(p[1] for p in pairs)


def fmt(value, unit):
    if value is None:
        return "—"
    if unit == "s":
        digits = 2
    else:
        digits = 3 if value < 10 else 2 if value < 100 else 1
    return f"{value:.{digits}f} {unit}"


def ratio(a, b):
    return f"{a / b:.3g}" if a is not None and b else "—"


def main():
    requested = sys.argv[1:] or list(GROUPS)
    groups = []
    for name in requested:
        group = ALIASES.get(name, name)
        if group not in GROUPS:
            sys.exit(f"unknown group {name!r}: choose from {', '.join([*GROUPS, *ALIASES])}")
        if group not in groups:
            groups.append(group)
    rounds = int(os.environ.get("PEERS_ROUNDS", "3"))
    fit_reps = os.environ.get("PEERS_FIT_REPS", "2")
    FIT.env["FIT_BENCH_REPS"] = fit_reps
    logs = REPO / "target" / "peers-logs" / time.strftime("%Y%m%d-%H%M%S")
    logs.mkdir(parents=True, exist_ok=True)

    start = (stamp(), load_average())
    dirty = git("status", "--porcelain", "--untracked-files=no")
    commit = git("rev-parse", "--short", "HEAD")
    print(f"start: {start[0]}, load average {start[1]}")
    print(f"cgps at {commit}" + (f" with {len(dirty.splitlines())} changed files" if dirty else ""))
    print(f"{cpu_model()}, {os.cpu_count()} CPUs; {rounds} rounds of {', '.join(groups)}")
    executables = build([GROUPS[g][0] for g in groups])

    cgps_rounds = {}  # row title -> [(min, median) per round]
    peer_rounds = {}
    notes = {"cgps": {}, "peer": {}}
    for r in range(rounds):
        print(f"round {r + 1} of {rounds} (load average {load_average()})", flush=True)
        for group in groups:
            bench, peers, rows = GROUPS[group]
            sides = ["cgps", "peer"] if r % 2 == 0 else ["peer", "cgps"]
            for side in sides:
                if side == "cgps":
                    log = logs / f"{r}-{bench.name}.txt"
                    text = run_cgps(bench, executables[bench.name], log)
                    record_cgps(rows, text, cgps_rounds, notes["cgps"])
                else:
                    for command in peers:
                        log = logs / f"{r}-{Path(command[0]).stem}.txt"
                        results = run_peer(command, log, fit_reps)
                        record_peer(rows, results, peer_rounds, notes["peer"])
            print(f"  {group} done", flush=True)

    end = (stamp(), load_average())
    missing = []
    lines = [
        "| figure | cgps on-CPU min | cgps median | peer | peer on-CPU min | peer median "
        "| cgps/peer (min) | cgps/peer (median) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for group in groups:
        for row in GROUPS[group][2]:
            ours = combine(cgps_rounds.get(row.title, []))
            if ours is None:
                missing.append(f"{GROUPS[group][0].name}: {row.cgps_label!r}")
            theirs = combine(peer_rounds.get(row.title, [])) if row.peer else None
            ours_min, ours_med = ours or (None, None)
            peer_min, peer_med = theirs or (None, None)
            lines.append(
                f"| {row.title} | {fmt(ours_min, row.unit)} | {fmt(ours_med, row.unit)} "
                f"| {row.peer_name or '—'} | {fmt(peer_min, row.unit)} | {fmt(peer_med, row.unit)} "
                f"| {ratio(ours_min, peer_min)} | {ratio(ours_med, peer_med)} |"
            )
    print()
    print(f"start {start[0]}, load average {start[1]}; end {end[0]}, load average {end[1]}")
    print(
        f"cgps at {commit}"
        + (" (uncommitted changes in the tree)" if dirty else "")
        + f"; {cpu_model()}; {rounds} rounds; logs in {logs.relative_to(REPO)}"
    )
    print()
    print("\n".join(lines))
    print("cgps/peer below 1: cgps takes less CPU time than the peer.")
    for title in dict.fromkeys([*notes["cgps"], *notes["peer"]]):
        said = [f"{side} {n[title]}" for side, n in notes.items() if title in n]
        print(f"- {title}: " + "; ".join(said))
    for label in missing:
        print(f"- not found in the cgps output: {label}")
    if missing:
        sys.exit(1)


if __name__ == "__main__":
    main()
