#!/usr/bin/env bash
# Every results file and figure of two source trees, side by side on this machine (a refactor's "nothing changed"):
# the paper grid on MuJoCo C and MJX, the seven quadruped cases on both, and the boundary on the paper's columns.
#   git worktree add /tmp/before <rev>; scripts/before_after.sh OUT /tmp/before .
#   python scripts/compare_outputs.py OUT/before OUT/after      # every dataset bit for bit, every PNG pixel by pixel
set -u
out=$1; before=$(cd "$2" && pwd); after=$(cd "$3" && pwd)
export JAX_PLATFORMS=cpu
run() {  # run TREE LABEL NAME ARGS...
  local tree=$1 label=$2 name=$3; shift 3
  mkdir -p "$out/$label"
  local t0=$(date +%s.%N)
  (cd "$out/$label" && PYTHONPATH=$tree python -m mjxsweep "$@" > "$name.log" 2>&1); local rc=$?
  printf "%-6s %-14s rc=%d wall=%.1f s\n" "$label" "$name" $rc "$(echo "$(date +%s.%N) - $t0" | bc)" | tee -a "$out/times.txt"
}
for pair in "$before before" "$after after"; do
  set -- $pair
  run $1 $2 paper_native sweep --backend native --out paper_native.h5 --quiet
  run $1 $2 paper_mjx sweep --backend mjx --out paper_mjx.h5 --quiet --no-plots
  run $1 $2 quad_native quadruped --backend native --out quad_native/quad.h5 --no-images --force
  run $1 $2 quad_mjx quadruped --backend mjx --out quad_mjx/quad.h5 --no-images --force
  run $1 $2 boundary boundary --backend native --out boundary.h5 --quiet --no-plots
done
