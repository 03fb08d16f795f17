"""How much of a boundary pre-scan an exact early stop of failing runs would save (docs/boundary.md; not built).

A run fails to settle once two of its heights after the settling limit lie more than twice the settling band apart:
one of them is outside the band around any final height, so the settling time exceeds the limit whatever comes
next. This script runs the pre-scan of the paper's 225 columns on MuJoCo C with every height kept, finds the first
step at which that rule decides each run, and prints the share of simulation-steps a backend that stopped such runs
there would skip (the verdicts it would give are those of the full runs: it checks that no landing run is decided).

    python benchmarks/early_stop_potential.py
"""

from __future__ import annotations

import time

import numpy as np

from mjxsweep.studies.boundary import make_search, prescan_grid
from mjxsweep.robots import robot_config
from mjxsweep.engine import run_sweep
from mjxsweep.engine.sweep import bands


def main() -> None:
    config = robot_config()
    search = make_search(config)
    cfg = search.columns
    grid = prescan_grid(search)
    t = time.perf_counter()
    res = run_sweep(cfg, backend="native", progress=False, grid=grid, keep_outputs=True)
    print(f"pre-scan    {grid.size} configurations, {res.timings['n_simulated']} simulations, run "
          f"{time.perf_counter() - t:.1f} s ({res.device})")
    plan, heights = res.plan, np.asarray(res.outputs.heights, np.float32)
    n_refs, n_steps = plan.n_refs, heights.shape[1]
    assert n_refs == 1, "one drop height and K_total: one λ = 1 reference, so one band"
    runs = heights[n_refs:]
    viable = np.zeros(runs.shape[0], bool)
    viable[plan.run_of(np.arange(grid.size))] = res.metrics["viable"]
    ref_final = np.array([res.reference["verdict_reference_m"]], np.float32)
    band = bands(cfg, plan, np.arange(n_refs, n_refs + runs.shape[0]), ref_final)  # per run, as the verdicts used
    # sample j is at t = (j + 1) dt; a sample outside the band from j on gives a settling time of (j + 2) dt
    late = (np.arange(n_steps) + 2).astype(np.float32) * np.float32(cfg.timestep_s) > np.float32(cfg.max_settling_s)
    first = int(np.argmax(late))
    after = runs[:, first:]
    spread = np.maximum.accumulate(after, axis=1) - np.minimum.accumulate(after, axis=1)
    decided = spread > 2 * band[:, None] * (1 + 1e-4)  # a margin over float32 rounding: decided only when certain
    stops = np.where(decided.any(axis=1), first + np.argmax(decided, axis=1) + 1, n_steps)
    early = stops < n_steps
    print(f"band        {band[0] * 1e3:.3f} mm (settle_band {cfg.settle_band} of the drop); limit "
          f"{cfg.max_settling_s} s (from step {first})")
    print(f"runs        {runs.shape[0]}: {int((~viable).sum())} fail, {int((early & ~viable).sum())} of them "
          f"decided early, at step {stops[early & ~viable].mean():.0f} of {n_steps} on average (all failing runs: "
          f"{stops[~viable].mean():.0f}); landing runs decided: {int((early & viable).sum())}")
    print(f"saved       {1 - stops.sum() / (runs.shape[0] * n_steps):.1%} of the pre-scan's simulation-steps")


if __name__ == "__main__":
    main()
