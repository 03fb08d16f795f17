#!/usr/bin/env bash
# The boundary search against the grid sweep, side by side on one device (BENCHMARKS.md, docs/boundary.md): the
# dense preset's 10 650 columns at tol 0.001 (cold, then warm from the program cache), the same with bisection
# (--split 2) and with --split 10, the dense sweep itself, the search scored against it
# (benchmarks/boundary_vs_grid.py), then the paper's 225 columns, and every search's batches (size, simulations, run s).
#   bash benchmarks/gpu_boundary.sh OUT_DIR
set -uo pipefail
out=${1:?usage: gpu_boundary.sh OUT_DIR}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
run() { echo "+ $* ($(date -u +%T))"; "$@" 2>&1 | tr '\r' '\n' | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$"; }
run python3 -m mjxsweep boundary --preset dense --out "$out/dense_boundary.h5" --no-plots --force --quiet
run python3 -m mjxsweep boundary --preset dense --out /tmp/dense_boundary_warm.h5 --no-plots --force --quiet
run python3 -m mjxsweep boundary --preset dense --split 2 --out /tmp/dense_boundary_s2.h5 --no-plots --force --quiet
run python3 -m mjxsweep boundary --preset dense --split 10 --out /tmp/dense_boundary_s10.h5 --no-plots --force --quiet
run python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --no-plots --force --quiet
run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" /tmp/dense.h5 --json "$out/dense_cmp.json"
run python3 -m mjxsweep boundary --out "$out/paper_boundary.h5" --no-plots --force --quiet
run python3 - "$out/dense_boundary.h5" /tmp/dense_boundary_warm.h5 /tmp/dense_boundary_s2.h5 /tmp/dense_boundary_s10.h5 \
    "$out/paper_boundary.h5" <<'PY'
import json, sys
import h5py
for p in sys.argv[1:]:  # per batch: configurations, simulations, run seconds
    with h5py.File(p, "r") as fh:
        a = fh.attrs
        print(p, "split", a["split"], *(f"{k}={json.loads(a[k])}" for k in ("batches", "batch_simulations", "batch_run_s")))
PY
echo "done $(date -u +%T)"
