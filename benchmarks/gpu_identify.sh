#!/usr/bin/env bash
# One GPU call for the quadruped identification (docs/quadruped_identification.md), one MJCF variant per step so
# that each step leaves a finished file, then the boundary search next to the dense sweep if time is left.
#   bash benchmarks/gpu_identify.sh OUT_DIR SECONDS
set -uo pipefail
out=${1:?usage: gpu_identify.sh OUT_DIR SECONDS}
budget=${2:-540}
start=$(date +%s)
left() { echo $(( budget - ($(date +%s) - start) )); }
clean() { tr '\r' '\n' | grep -v "cfg/s\]$\|s/cfg\]$\|round\]$\|it/s\]$"; }
export PYTHONUNBUFFERED=1
echo "+ identify quadruped.xml (both criteria, leg check) $(date -u +%T), $(left) s left"
timeout $(( $(left) - 20 )) python3 -m mjxsweep identify --models quadruped.xml --out "$out/ident_a.h5" --force \
  2>&1 | tr '\r' '\n' | tee "$out/ident_a.log" | clean | tail -60; grep "cfg/s\]$" "$out/ident_a.log" | tail -4
if [ "$(left)" -gt 240 ]; then
  echo "+ identify quadruped_knees_inward.xml $(date -u +%T), $(left) s left"
  timeout $(( $(left) - 20 )) python3 -m mjxsweep identify --models quadruped_knees_inward.xml --no-leg \
    --out "$out/ident_b.h5" --force 2>&1 | clean | tee "$out/ident_b.log" | tail -40
fi
if [ "$(left)" -gt 90 ]; then
  echo "+ boundary, paper columns and dense preset $(date -u +%T), $(left) s left"
  timeout $(( $(left) - 5 )) bash -c "python3 -m mjxsweep boundary --out $out/paper_boundary.h5 --no-plots --force --quiet;
    python3 -m mjxsweep boundary --preset dense --out $out/dense_boundary.h5 --no-plots --force --quiet;
    python3 -m mjxsweep boundary --preset dense --out /tmp/dense_warm.h5 --no-plots --force --quiet" 2>&1 | clean | tee "$out/boundary.log"
fi
echo "done $(date -u +%T), $(left) s left"
