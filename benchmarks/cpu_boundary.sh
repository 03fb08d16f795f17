#!/usr/bin/env bash
# The boundary search on the paper's 225 columns against the paper grid, side by side on one machine (BENCHMARKS.md,
# docs/boundary.md): the default split, bisection (--split 2), the paper grid, the two searches' λ* compared, and
# MuJoCo C's stepping alone priced for the searches' simulations (benchmarks/cpu_floor.py).
#   bash benchmarks/cpu_boundary.sh OUT_DIR [extra boundary flags]
set -uo pipefail
out=${1:?usage: cpu_boundary.sh OUT_DIR}
shift
mkdir -p "$out"
export PYTHONUNBUFFERED=1
run() { echo "+ $* ($(date -u +%T))"; "$@" 2>&1 | tr '\r' '\n' | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$"; }
run python3 -m mjxsweep boundary --out "$out/paper_boundary.h5" --no-plots --force --quiet "$@"
run python3 -m mjxsweep boundary --split 2 --out "$out/paper_boundary_split2.h5" --no-plots --force --quiet "$@"
run python3 -m mjxsweep sweep --out "$out/paper.h5" --no-plots --force --quiet
run python3 - "$out/paper_boundary.h5" "$out/paper_boundary_split2.h5" <<'PY'
import sys
import numpy as np
from mjxsweep.studies.boundary import read_boundary
a, b = (read_boundary(p) for p in sys.argv[1:3])
same = (a["star"] == b["star"]) | (np.isnan(a["star"]) & np.isnan(b["star"]))
print(f"lam_star equal in {int(same.sum())} of {same.size} columns; transitions {int(a['n_transitions'].sum())} "
      f"(split {a['attrs']['split']}) vs {int(b['n_transitions'].sum())} (split {b['attrs']['split']})")
for i in zip(*np.nonzero(~same)):
    print("  differs at", i, a["star"][i], b["star"][i], a["n_transitions"][i], b["n_transitions"][i])
PY
sims=$(set -e; python3 -c "import sys, h5py; print(' '.join('--sims %d' % h5py.File(p, 'r').attrs['n_simulations'] for p in sys.argv[1:]))" "$out/paper_boundary.h5" "$out/paper_boundary_split2.h5") || { echo "no search file to price"; exit 1; }
run python3 benchmarks/cpu_floor.py $sims
run python3 benchmarks/cpu_floor.py --nstep 1 $sims
echo "done $(date -u +%T)"
