#!/usr/bin/env bash
# One GPU call for #16 and #19 together (BENCHMARKS.md): the quadruped-criterion identification grid with MJX's
# physics in float64 (JAX_ENABLE_X64=1; its finished blocks stay in OUT/ident_x64.h5.partial/, and a rerun
# continues it); then, in the time left, the dense boundary at the default split, the dense sweep beside it, the
# search scored against it, and the dense boundary with --split 10.
#   bash benchmarks/gpu_boundary_identify.sh OUT_DIR [SECONDS]
set -uo pipefail
out=${1:?usage: gpu_boundary_identify.sh OUT_DIR [SECONDS]}
budget=${2:-585}
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
run() { echo "+ $* ($(date -u +%T), $(left) s left)"; timeout $(( $(left) - 3 )) "$@" 2>&1 | tr '\r' '\n' \
  | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$\|s/cfg\]$"; }
again=--force; [ -d "$out/ident_x64.h5.partial" ] && again=--resume
JAX_ENABLE_X64=1 run python3 -m mjxsweep identify --spec benchmarks/identification_gpu_quadcrit.toml \
  --out "$out/ident_x64.h5" $again | tail -70
b="python3 -m mjxsweep boundary --preset dense --no-plots --force --quiet"
rm -f /tmp/dense.h5 "$out/dense_boundary.h5"  # never score a stale file
[ "$(left)" -gt 80 ] && run $b --out "$out/dense_boundary.h5"
[ "$(left)" -gt 60 ] && run python3 -m mjxsweep sweep --preset dense --out /tmp/dense.h5 --no-plots --force --quiet
[ "$(left)" -gt 15 ] && [ -f "$out/dense_boundary.h5" ] && [ -f /tmp/dense.h5 ] && \
  run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" /tmp/dense.h5 \
  --json "$out/dense_cmp.json"
[ "$(left)" -gt 40 ] && run $b --split 10 --out /tmp/dense_boundary_s10.h5
echo "done $(date -u +%T), $(left) s left"
