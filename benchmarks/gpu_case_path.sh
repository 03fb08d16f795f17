#!/usr/bin/env bash
# One GPU call for #30: the case 6 -> case 7 path under the whole model family of benchmarks/consistency_gpu.toml
# (64 800 drops of 10 s), with MJX's physics in float64 (JAX_ENABLE_X64=1; float32 turns hip-servo verdicts,
# docs/quadruped_identification.md).
#   bash benchmarks/gpu_case_path.sh OUT_DIR
set -uo pipefail
out=${1:?usage: gpu_case_path.sh OUT_DIR}
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
JAX_ENABLE_X64=1 timeout 570 python3 scripts/case_path.py benchmarks/consistency_gpu.toml --duty 1,0.5,0.1 \
  --json "$out/case_path_gpu.json" 2>&1 | tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$" | tee "$out/case_path_gpu.txt"
