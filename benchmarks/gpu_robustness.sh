#!/usr/bin/env bash
# One GPU call for #31: the paper grid x 64 samples beside the deterministic paper grid (benchmarks/samples.py),
# the lambda* shift grids of docs/robustness.md, then their tables and figures (benchmarks/robustness_shifts.py). The sweep files stay in $WORK (too large to come back); OUT gets the log,
# the JSON and the figures.
#   bash benchmarks/gpu_robustness.sh OUT_DIR [WORK_DIR]
#   bash benchmarks/gpu_robustness.sh OUT_DIR WORK_DIR boundary   # instead: lambda*_0.95 by the boundary search
#     against the lambda-step-0.01 grid of the same drops, and the jitter levels with 96 samples (their bands)
set -uo pipefail
out=${1:?usage: gpu_robustness.sh OUT_DIR [WORK_DIR [boundary]]}
work=${2:-/tmp/robustness}
mkdir -p "$out" "$work"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null
clean() { tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$\|^$"; }
if [ "${3:-}" = boundary ]; then
  cols="--delay-ms 0:70:5 --freq-hz 100,1000 --duty 1 --delay-jitter-ms 5 --samples 128 --seed 1"
  echo "== boundary: mjxsweep boundary $cols --p 0.95 --tol 0.01"
  python3 -m mjxsweep boundary $cols --p 0.95 --tol 0.01 --out "$work/b.h5" --no-plots --quiet --force 2>&1 | clean
  echo "== grid: mjxsweep sweep --lam 0:1:0.01 $cols"
  python3 -m mjxsweep sweep --lam 0:1:0.01 $cols --out "$work/g.h5" --no-plots --quiet --force 2>&1 | clean \
    | grep -v "^  \|^viable share"
  python3 benchmarks/boundary_vs_grid.py "$work/b.h5" "$work/g.h5" --json "$out/boundary_vs_grid.json" 2>&1
  python3 -m mjxsweep sweep --duty 1 --out "$work/jit_0.h5" --no-plots --quiet --force > /dev/null 2>&1
  for j in 1 2 5 10; do
    echo "== jit_$j: mjxsweep sweep --duty 1 --delay-jitter-ms $j --samples 96 --seed 1"
    python3 -m mjxsweep sweep --duty 1 --delay-jitter-ms "$j" --samples 96 --seed 1 --out "$work/jit_$j.h5" \
      --no-plots --quiet --force 2>&1 | clean | grep "^compile\|^run"
  done
  python3 benchmarks/robustness_shifts.py "$work" --out "$out" 2>&1
  exit 0
fi
python3 benchmarks/samples.py --samples 64 --out-dir "$work" --json "$out/samples_bench.json" 2>&1 | clean
shift_grid="--lam 0:1:0.05 --delay-ms 0:70:5 --freq-hz 100,1000 --duty 0.25,0.5,1"
sweep() {  # name, grid, flags...
  local name=$1 grid=$2; shift 2
  echo "== $name: mjxsweep sweep $grid $*"
  local t0=$(date +%s%N)
  python3 -m mjxsweep sweep $grid "$@" --out "$work/$name.h5" --no-plots --quiet --force 2>&1 | clean \
    | grep -v "^  \|^viable share"
  echo "   wall $(( ($(date +%s%N) - t0) / 1000000 )) ms"
}
sweep shift_det "$shift_grid"
sweep shift_jitter5 "$shift_grid" --delay-jitter-ms 5 --samples 128 --seed 1
sweep shift_noise05 "$shift_grid" --sensor-noise-deg 0.5 --samples 128 --seed 1
sweep shift_loss5 "$shift_grid" --command-loss 0.05 --samples 128 --seed 1
python3 benchmarks/robustness_shifts.py "$work" --out "$out" 2>&1
