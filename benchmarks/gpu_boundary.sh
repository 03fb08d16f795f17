#!/usr/bin/env bash
# The boundary search against the grid sweep, side by side on one device (BENCHMARKS.md, issue "The stability
# boundary itself"): the paper's 225 columns and the dense preset's 10 650 columns at tol 0.001, each next to the
# grid sweep of the same columns at λ step 0.01 and scored against it (benchmarks/boundary_vs_grid.py).
#   bash benchmarks/gpu_boundary.sh OUT_DIR
set -uo pipefail
out=${1:?usage: gpu_boundary.sh OUT_DIR}
mkdir -p "$out"
run() { echo "+ $*"; /usr/bin/time -f "wall %e s" "$@" 2>&1 | tr '\r' '\n' | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$"; }
run python3 -m mjxsweep boundary --out "$out/paper_boundary.h5" --no-plots --force
run python3 -m mjxsweep boundary --out "$out/paper_boundary_warm.h5" --no-plots --force
run python3 -m mjxsweep sweep --lam 0:1:0.01 --out /tmp/paper_lam001.h5 --no-plots --force --quiet
run python3 benchmarks/boundary_vs_grid.py "$out/paper_boundary.h5" /tmp/paper_lam001.h5 --json "$out/paper_cmp.json"
run python3 -m mjxsweep boundary --preset dense --out "$out/dense_boundary.h5" --no-plots --force
run python3 -m mjxsweep boundary --preset dense --out /tmp/dense_boundary_warm.h5 --no-plots --force
run python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --no-plots --force --quiet
run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" /tmp/dense.h5 --json "$out/dense_cmp.json"
