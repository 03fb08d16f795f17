#!/usr/bin/env bash
# The boundary search against the grid sweep, side by side on one device (BENCHMARKS.md, docs/boundary.md): the
# dense preset's 10 650 columns at tol 0.001 (cold, then warm from the program cache), the dense sweep itself, the
# search scored against it (benchmarks/boundary_vs_grid.py), the paper's 225 columns, then the dense columns with
# bisection (--split 2) and with --split 10. After each search: its batches (configurations, simulations, run s).
# The order puts the figures first, so a call cut short by its time limit still has them.
#   bash benchmarks/gpu_boundary.sh OUT_DIR
set -uo pipefail
out=${1:?usage: gpu_boundary.sh OUT_DIR}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
run() { echo "+ $* ($(date -u +%T))"; "$@" 2>&1 | tr '\r' '\n' | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$"; }
batches() {  # per batch of a boundary file: configurations, simulations, run seconds
  python3 -c "import json, sys, h5py; a = h5py.File(sys.argv[1], 'r').attrs; print('  batches', *(f'{k}={json.loads(a[k])}' for k in ('batches', 'batch_simulations', 'batch_run_s')))" "$1"
}
search() { local file=$1; shift; run python3 -m mjxsweep boundary "$@" --out "$file" --no-plots --force --quiet && batches "$file"; }
search "$out/dense_boundary.h5" --preset dense
search /tmp/dense_boundary_warm.h5 --preset dense
run python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --no-plots --force --quiet
run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" /tmp/dense.h5 --json "$out/dense_cmp.json"
search "$out/paper_boundary.h5"
search /tmp/dense_boundary_s2.h5 --preset dense --split 2
search /tmp/dense_boundary_s10.h5 --preset dense --split 10
echo "done $(date -u +%T)"
