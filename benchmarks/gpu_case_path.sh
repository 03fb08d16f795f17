#!/usr/bin/env bash
# GPU calls for #30: the case 6 -> case 7 path under a model family, with MJX's physics in float64
# (JAX_ENABLE_X64=1; float32 turns hip-servo verdicts, docs/quadruped_identification.md).
#   bash benchmarks/gpu_case_path.sh OUT_DIR            # benchmarks/consistency_gpu.toml, 64 800 drops of 10 s
#   bash benchmarks/gpu_case_path.sh OUT_DIR options    # benchmarks/consistency_gpu_options.toml with q_d 20,
#     24.13, 28 deg, torque limits 2.7 and 5.4 Nm, heights at the base or the feet, duty 1 and 0.1, 3 points and
#     two deflection rules: 41 472 drops of 10 s
set -uo pipefail
out=${1:?usage: gpu_case_path.sh OUT_DIR [options]}
mkdir -p "$out"
export PYTHONUNBUFFERED=1 JAX_ENABLE_X64=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
if [ "${2:-}" = options ]; then
  set -- scripts/case_path.py benchmarks/consistency_gpu_options.toml --duty 1,0.1 --points 3 \
    --knee-rest-deg 20,24.13,28 --torque-limit 2.7,5.4 --reference base,feet --max-peak-knee-deg 60,90 \
    --min-base-height-m 0.15,0.2 --json "$out/case_path_options.json"
  name=case_path_options
else
  set -- scripts/case_path.py benchmarks/consistency_gpu.toml --duty 1,0.5,0.1 --json "$out/case_path_gpu.json"
  name=case_path_gpu
fi
timeout 570 python3 "$@" 2>&1 | tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$\|^$" | tee "$out/$name.txt"
