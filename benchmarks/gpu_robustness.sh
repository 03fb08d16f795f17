#!/usr/bin/env bash
# One GPU call for #31: the paper grid x 64 samples beside the deterministic paper grid (benchmarks/samples.py),
# the lambda* shift grids of docs/robustness.md and the jitter levels, then their tables and figures
# (benchmarks/robustness_shifts.py). The sweep files stay in $WORK (too large to come back); OUT gets the log,
# the JSON and the figures.
#   bash benchmarks/gpu_robustness.sh OUT_DIR [WORK_DIR]
set -uo pipefail
out=${1:?usage: gpu_robustness.sh OUT_DIR [WORK_DIR]}
work=${2:-/tmp/robustness}
mkdir -p "$out" "$work"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name,driver_version --format=csv,noheader 2>/dev/null
clean() { tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$\|^$"; }
python3 benchmarks/samples.py --samples 64 --out-dir "$work" --json "$out/samples_bench.json" 2>&1 | clean
shift_grid="--lam 0:1:0.05 --delay-ms 0:70:5 --freq-hz 100,1000 --duty 0.25,0.5,1"
jit_grid="--duty 1"
sweep() {  # name, grid, flags...
  local name=$1 grid=$2; shift 2
  echo "== $name: mjxsweep sweep $grid $*"
  local t0=$(date +%s.%N)
  python3 -m mjxsweep sweep $grid "$@" --out "$work/$name.h5" --no-plots --quiet --force 2>&1 | clean \
    | grep -v "^  \|^viable share"
  echo "   wall $(echo "$(date +%s.%N) - $t0" | bc) s"
}
sweep shift_det "$shift_grid"
sweep shift_jitter5 "$shift_grid" --delay-jitter-ms 5 --samples 128 --seed 1
sweep shift_noise05 "$shift_grid" --sensor-noise-deg 0.5 --samples 128 --seed 1
sweep shift_loss5 "$shift_grid" --command-loss 0.05 --samples 128 --seed 1
sweep jit_0 "$jit_grid"
for j in 1 2 5 10; do sweep "jit_$j" "$jit_grid" --delay-jitter-ms "$j" --samples 64 --seed 1; done
python3 benchmarks/robustness_shifts.py "$work" --out "$out" 2>&1
