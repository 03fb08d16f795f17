#!/usr/bin/env bash
# One GPU call for #19 and #16 together (BENCHMARKS.md): the dense boundary at the default split and at --split 10,
# the dense sweep beside it and the search scored against it; then the quadruped-criterion identification grid
# with MJX's physics in float64 (JAX_ENABLE_X64=1), in the time that is left (its finished blocks stay in
# OUT/ident_x64.h5.partial/, and `--resume` continues it).
#   bash benchmarks/gpu_boundary_identify.sh OUT_DIR [SECONDS]
set -uo pipefail
out=${1:?usage: gpu_boundary_identify.sh OUT_DIR [SECONDS]}
budget=${2:-585}
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
run() { echo "+ $* ($(date -u +%T), $(left) s left)"; "$@" 2>&1 | tr '\r' '\n' | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$"; }
b="python3 -m mjxsweep boundary --preset dense --no-plots --force --quiet"
run $b --out "$out/dense_boundary.h5"
run $b --split 10 --out /tmp/dense_boundary_s10.h5
run python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --no-plots --force --quiet
run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" /tmp/dense.h5 --json "$out/dense_cmp.json"
echo "+ identify, float64 ($(date -u +%T), $(left) s left)"
again=--force; [ -d "$out/ident_x64.h5.partial" ] && again=--resume
JAX_ENABLE_X64=1 timeout $(( $(left) - 5 )) python3 -m mjxsweep identify --spec benchmarks/identification_gpu_quadcrit.toml \
  --out "$out/ident_x64.h5" $again 2>&1 | tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$\|it/s\]$" | tail -70
echo "done $(date -u +%T), $(left) s left"
