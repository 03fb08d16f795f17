"""The paper grid on this CPU, side by side in ONE run: PyBullet (the paper's engine, Python control loop, one
process per core) against the default `mjxsweep sweep` (and, for the record, the same without dedupe).

Usage: python benchmarks/cpu_head_to_head.py [--every K] [--json OUT]     (needs pip install -e ".[bench]")
--every K runs PyBullet on every K-th configuration only and scales its time up (a quicker, rougher figure).
"""

from __future__ import annotations

import argparse
import math
import multiprocessing
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from mjxsweep.engine.bench import measure, write_json
from mjxsweep.core.config import make_config
from mjxsweep.core.grid import flat_grid
from mjxsweep.engine.pybullet_leg import drop_many


def pybullet_grid(every: int, processes: int) -> tuple[float, int]:
    """Wall seconds for the paper grid's configurations [::every] in `processes` PyBullet processes."""
    cfg = make_config({})
    g = flat_grid(cfg)
    rows = [dict(lam=float(g.lam[i]), k_total=cfg.k_total[0], q_ref=math.radians(cfg.knee_rest_deg),
                 delay=int(g.delay_steps[i]), period=int(g.period_steps[i]), on=int(g.on_steps[i]),
                 torque_limit=cfg.torque_limit_nm, drop_height_m=cfg.drop_height_m[0], n_steps=cfg.n_steps)
            for i in range(0, g.size, every)]
    parts = [rows[k::processes] for k in range(processes)]
    finals = []

    def grid():
        with multiprocessing.get_context("spawn").Pool(processes) as pool:
            finals.extend(pool.map(drop_many, parts))

    wall = measure(grid)["best_s"]
    assert all(np.isfinite(f).all() for f in finals)
    return wall, len(rows)


def mjxsweep_sweep(*flags: str) -> tuple[float, float, str]:
    """Wall seconds of `mjxsweep sweep` in a new process, its reported run seconds, and its device line."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "mjxsweep", "sweep", "--out", str(Path(tmp) / "leg.h5"), "--quiet", *flags]
        out = {}
        wall = measure(lambda: out.update(text=subprocess.run(cmd, check=True, capture_output=True, text=True,
                                                              env=dict(os.environ)).stdout))["best_s"]
        text = out["text"]
    run_s = float(re.search(r"^run\s+([\d.]+) s", text, re.M).group(1))
    device = re.search(r"^device\s+(.*)$", text, re.M).group(1)
    return wall, run_s, device


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--every", type=int, default=1)
    parser.add_argument("--processes", type=int, default=os.cpu_count() or 1)
    parser.add_argument("--json", help="write the rows as JSON")
    args = parser.parse_args()
    rows = []
    n = make_config({}).n_configs
    print(f"paper grid: {n} configurations x 2 s at 1 ms; {os.cpu_count()} cores", flush=True)
    wall, done = pybullet_grid(args.every, args.processes)
    pb = wall * n / done
    print(f"pybullet, {args.processes} processes: {wall:.1f} s for {done} configurations"
          + (f" -> {pb:.1f} s for the grid (scaled)" if done < n else ""), flush=True)
    rows = [("mjxsweep sweep (default)", ()), ("mjxsweep sweep --no-dedupe", ("--no-dedupe",))]
    for name, flags in rows:
        w, r, dev = mjxsweep_sweep(*flags, "--no-plots")
        rows.append({"command": name, "wall_s": w, "run_s": r, "pybullet_s": pb, "ratio_wall": pb / w})
        print(f"{name}: wall {w:.1f} s (run {r:.1f} s) on {dev}; pybullet / wall = {pb / w:.2f}x, "
              f"pybullet / run = {pb / r:.2f}x", flush=True)
    w, r, dev = mjxsweep_sweep()
    print(f"mjxsweep sweep with its three figures: wall {w:.1f} s (run {r:.1f} s); pybullet / wall = {pb / w:.2f}x")
    rows.append({"command": "mjxsweep sweep (figures)", "wall_s": w, "run_s": r, "pybullet_s": pb, "ratio_wall": pb / w})
    write_json(args.json, "cpu_head_to_head", rows, pybullet_processes=args.processes, every=args.every)


if __name__ == "__main__":
    main()
