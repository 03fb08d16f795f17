#!/usr/bin/env bash
# One GPU session of measurements (run from the repo root on a GPU machine with mujoco/mujoco-mjx importable).
# Writes logs, JSON and small files to ${OUT:-outputs/gpu}. Each step is bounded so the whole fits in 10 minutes.
set -u
OUT=${OUT:-outputs/gpu}; mkdir -p "$OUT"
export PYTHONUNBUFFERED=1 MJXSWEEP_CACHE_DIR=${MJXSWEEP_CACHE_DIR:-/tmp/mjxsweep-jax-cache}
quiet() { grep -v -i "import warp\|mujoco_warp"; }
nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv | tee "$OUT/gpu.txt"
python3 -c "import jax, mujoco; print('jax', jax.__version__, 'mujoco', mujoco.__version__, jax.devices())" 2>&1 | quiet | tee -a "$OUT/gpu.txt"
echo "== 10^6 x 2 s: the sweep's automatic chunk, then the previous cap of 262144 rows"
timeout 70 python3 -m mjxsweep bench --batch 1048576 --repeats 2 --native 0 --pybullet 0 --json "$OUT/bench_1m.json" 2>&1 | quiet | tee "$OUT/bench_1m.txt"
timeout 70 python3 -m mjxsweep bench --batch 1048576 --chunk 262144 --repeats 2 --native 0 --pybullet 0 2>&1 | quiet | tee -a "$OUT/bench_1m.txt"
echo "== knobs (A/B, one process per variant)"
KNOB_BATCHES=${KNOB_BATCHES:-4725,65536} timeout 120 python3 benchmarks/gpu_knobs.py ${KNOBS:-shipped line-search-4 static-gathers} 2>&1 | quiet | tee "$OUT/knobs.txt"
echo "== paper grid, cold compile cache"; timeout 60 python3 -m mjxsweep sweep --out "$OUT/leg_gpu.h5" --force --quiet --no-plots 2>&1 | quiet | tee "$OUT/sweep_cold.txt"
echo "== paper grid, warm persistent cache (new process)"; timeout 60 python3 -m mjxsweep sweep --out /tmp/leg_gpu2.h5 --force --quiet --no-plots 2>&1 | quiet | tee "$OUT/sweep_warm.txt"
if [ -n "${NATIVE_H5:-}" ]; then echo "== GPU paper grid vs native MuJoCo C file $NATIVE_H5"; python3 benchmarks/compare_files.py "$NATIVE_H5" "$OUT/leg_gpu.h5" 2>&1 | tee "$OUT/compare_native.txt"; fi
echo "== start-up phases, cold then rerun"; for i in 1 2; do timeout 40 python3 benchmarks/rerun_split.py 2>&1 | quiet; done | tee "$OUT/rerun_split.txt"
echo "== dense preset"; timeout 80 python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --force --quiet --no-plots 2>&1 | quiet | tee "$OUT/dense.txt"
echo "== bench"; timeout 60 python3 -m mjxsweep bench --batch ${BENCH_BATCHES:-4725,65536} --repeats 2 --native 4 --json "$OUT/bench_gpu.json" 2>&1 | quiet | tee "$OUT/bench.txt"
ls -la "$OUT"
