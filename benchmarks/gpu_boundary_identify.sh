#!/usr/bin/env bash
# One GPU call for #19 and #16 together (BENCHMARKS.md): first the short, bounded boundary runs (the dense preset's
# boundary at the default split, the dense sweep beside it, the search scored against it, the same boundary with
# --split 10), then, in the time left, the quadruped-criterion identification grid with MJX's physics in float64
# (JAX_ENABLE_X64=1). Its finished blocks stay in OUT/ident_x64.h5.partial/, and a rerun with the same OUT_DIR
# continues it (the boundary runs are then skipped when their results are already there).
#   bash benchmarks/gpu_boundary_identify.sh OUT_DIR [SECONDS]
set -uo pipefail
out=${1:?usage: gpu_boundary_identify.sh OUT_DIR [SECONDS]}
budget=${2:-585}
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
mkdir -p "$out"
export PYTHONUNBUFFERED=1
nvidia-smi --query-gpu=name --format=csv,noheader 2>/dev/null
run() {  # a step that gets under 10 s is skipped (timeout 0 would mean no limit)
  local t=$(( $(left) - 3 )); [ "$t" -ge 10 ] || { echo "- skipped (time is up): $*"; return 0; }
  echo "+ $* ($(date -u +%T), $(left) s left)"; timeout "$t" "$@" 2>&1 | tr '\r' '\n' \
  | grep -v "it/s\]$\|s/it\]$\|round\]$\|cfg/s\]$\|s/cfg\]$"; }
b="python3 -m mjxsweep boundary --preset dense --no-plots --force --quiet"
if [ ! -f "$out/dense_cmp.json" ]; then
  rm -f "$out/dense.h5" "$out/dense_boundary.h5"  # never score a stale file
  run $b --out "$out/dense_boundary.h5"
  run python3 -m mjxsweep sweep --preset dense --out "$out/dense.h5" --no-plots --force --quiet
  [ -f "$out/dense_boundary.h5" ] && [ -f "$out/dense.h5" ] && \
    run python3 benchmarks/boundary_vs_grid.py "$out/dense_boundary.h5" "$out/dense.h5" --json "$out/dense_cmp.json"
  rm -f "$out/dense.h5"
  [ "$(left)" -gt 300 ] && run $b --split 10 --out /tmp/dense_boundary_s10.h5
fi
again=--force; [ -d "$out/ident_x64.h5.partial" ] && again=--resume
[ "$(left)" -gt 60 ] && JAX_ENABLE_X64=1 run python3 -m mjxsweep identify \
  --spec benchmarks/identification_gpu_quadcrit.toml --out "$out/ident_x64.h5" $again | tail -70
echo "done $(date -u +%T), $(left) s left"
