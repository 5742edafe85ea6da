#!/usr/bin/env bash
# Runs cgps's benchmarks and their peers side by side and prints one table (README.md).
#
#   bench/peers/run.sh [GROUP ...]     groups: trajopt fit linearize overhead (default: all)
#
# PEERS_ROUNDS    rounds, each running every selected cgps bench and its peers (default 3)
# PEERS_FIT_REPS  fits per round on each side of the fit comparison (default 2)
# PEERS_VENV      the environment made by setup.sh (default: target/peers-venv)
set -euo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
repo="$(cd "$here/../.." && pwd)"
venv="${PEERS_VENV:-$repo/target/peers-venv}"

if [[ ! -x "$venv/bin/python" ]]; then
    echo "no peer environment at $venv: run bench/peers/setup.sh first" >&2
    exit 1
fi
# One thread for every BLAS and OpenMP pool the peers load.
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1
exec "$venv/bin/python" "$here/run.py" "$@"
