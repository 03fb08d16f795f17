#!/usr/bin/env bash
# One GPU session of measurements (run from the repo root on a GPU machine with mujoco/mujoco-mjx importable).
# Writes logs, JSON and small files to ${OUT:-outputs/gpu}. Each step is bounded so the whole fits in 10 minutes.
set -u
OUT=${OUT:-outputs/gpu}; mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 MJXSWEEP_CACHE_DIR=${MJXSWEEP_CACHE_DIR:-/tmp/mjxsweep-jax-cache}
ms() { python3 -m mjxsweep "$@" 2>&1 | grep -v -i "import warp\|mujoco_warp"; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())" 2>&1 | grep -v -i warp | tee -a "$OUT/gpu.txt"
echo "== paper grid, cold compile cache"; ms sweep --out "$OUT/leg_gpu.h5" --quiet --no-plots | tee "$OUT/sweep_cold.txt"
echo "== paper grid, warm persistent cache (new process)"; ms sweep --out /tmp/leg_gpu2.h5 --force --quiet --no-plots | tee "$OUT/sweep_warm.txt"
echo "== bench"; timeout 240 python3 -m mjxsweep bench --batch ${BENCH_BATCHES:-4725,65536,262144} --repeats 2 --native 4 --json "$OUT/bench_gpu.json" 2>&1 | grep -v -i warp | tee "$OUT/bench.txt"
echo "== dense preset"; timeout 300 python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --force --quiet --no-plots 2>&1 | grep -v -i warp | tee "$OUT/dense.txt"
[ -f /tmp/dense.h5 ] && python3 -m mjxsweep plot /tmp/dense.h5 --out-dir "$OUT" --no-overlay 2>&1 | grep -v -i warp
echo "== quadruped: the seven cases"; timeout 120 python3 -m mjxsweep quadruped --no-images --out /tmp/quad_cases.h5 2>&1 | grep -v -i warp | tee "$OUT/quad_cases.txt"
echo "== quadruped grid, 17010 configurations x 10 s"; timeout 200 python3 -m mjxsweep sweep --model quadruped --drop-height-m 0.6:1.4:0.1 --lam 0:1:0.05 --delay-ms 0:45:5 --freq-hz 100,200,1000 --duty 1 --k-total 1.6717,2.5076,2.8419 --out /tmp/quad_grid.h5 --force --quiet 2>&1 | grep -v -i warp | tee "$OUT/quad_grid.txt"
ls -la "$OUT"
