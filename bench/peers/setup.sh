#!/usr/bin/env bash
# Creates the Python environment of the peer benchmarks: a virtual environment with the exact
# versions of requirements.txt, from PyPI.
#
#   bench/peers/setup.sh
#
# PEERS_VENV   where the environment goes (default: target/peers-venv in the repository)
# PEERS_PYTHON the interpreter it is made from (default: python3; the pins are for CPython 3.11)
#
# Re-running it is quick: when the environment was made from the same requirements.txt and
# interpreter it only says so.
#
# PyTorch: PyPI's only x86_64 Linux torch wheel is the CUDA build. `import torch` loads the
# nvidia-* runtime libraries it is linked against, GPU or not, but none of its other declared
# dependencies (triton, cuda-bindings, cuda-toolkit, nvidia-cuda-cccl). So requirements.txt
# pins torch with exactly what it loads and is installed with --no-deps; the CPU-only wheels
# are not on PyPI. README.md gives the sizes.
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
venv="${PEERS_VENV:-$repo/target/peers-venv}"
python="${PEERS_PYTHON:-python3}"
requirements="$here/requirements.txt"
stamp="$venv/.peers-stamp"

# The stamp names what the environment was made from: the requirements and the interpreter.
want="$(sha256sum "$requirements" | cut -d' ' -f1) $("$python" -c 'import sys; print(sys.version.split()[0])')"

if [[ -x "$venv/bin/python" && -f "$stamp" && "$(cat "$stamp")" == "$want" ]]; then
    echo "peer environment up to date: $venv"
    exit 0
fi

if [[ ! -x "$venv/bin/python" ]]; then
    echo "creating $venv"
    "$python" -m venv "$venv"
fi
rm -f "$stamp"
# --no-deps: requirements.txt lists every package to install, nothing is resolved on top.
"$venv/bin/python" -m pip install --disable-pip-version-check --no-deps -r "$requirements"

# Every peer must import, single-threaded as the scripts run them.
OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 "$venv/bin/python" - <<'EOF'
import crocoddyl
import mujoco
import numpy
import pinocchio
import scipy
import torch

print(
    f"crocoddyl {crocoddyl.__version__}, pinocchio {pinocchio.__version__}, "
    f"mujoco {mujoco.__version__}, numpy {numpy.__version__}, scipy {scipy.__version__}, "
    f"torch {torch.__version__}"
)
EOF
echo "$want" > "$stamp"
echo "peer environment ready: $venv"
