"""What MuJoCo C's stepping alone costs on this machine, against a boundary search's simulations (docs/boundary.md).

The native backend's floor: `mujoco.rollout` on all cores, the leg's native model (converged Newton, touch sensors),
no controller and no metrics, the λ = 1 spring done by MuJoCo itself (a joint stiffness), batches of 512 (by
default), each released from the drop height and stepped over the whole horizon. Its cost per simulation-step, times
the simulations of a search, is what the search would cost with zero overhead of its own:

    python benchmarks/cpu_floor.py                        # the pre-scan of the paper's 225 columns (after dedupe)
    python benchmarks/cpu_floor.py --sims 3880 --sims 3013   # e.g. a search's n_simulations (split 5, split 2)
    python benchmarks/cpu_floor.py --nstep 1                 # one physics step per call, as the native backend calls it
"""

from __future__ import annotations

import argparse
import math
import os
import time

import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from mjxsweep.engine.backends import describe_devices, pick_devices, prepare
from mjxsweep.studies.boundary import make_search, prescan_grid
from mjxsweep.engine.native import ROLLOUT_CHUNK
from mjxsweep.engine.plan import make_plan
from mjxsweep.robots import get_robot, robot_config


def prescan_simulations(search) -> int:
    """Simulations of the search's pre-scan after the engine's dedupe, references included (as dry_run counts)."""
    cfg = search.columns
    plan = make_plan(cfg, get_robot(cfg.robot), pick_devices("cpu"), prescan_grid(search))
    return plan.n_runs + plan.n_refs


def step_cost(config, batch: int, nstep: int, repeats: int) -> float:
    """Seconds per simulation-step of `mujoco.rollout` over the horizon, best of `repeats`."""
    robot = get_robot(config.robot)
    sim = prepare(config, robot, 1, "cpu", native=True)
    m = sim.mj_model
    for j in sim.spec.layout.knee_qpos:  # the λ = 1 spring, by MuJoCo: −K (q − q_ref)
        jnt = int(np.nonzero(m.jnt_qposadr == j)[0][0])
        m.jnt_stiffness[jnt] = config.k_total[0]
        m.qpos_spring[j] = sim.qpos0[j]
    d = mujoco.MjData(m)
    d.qpos[:] = sim.qpos0
    mujoco.mj_forward(m, d)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    s0 = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, s0, spec)
    nthread = os.cpu_count() or 1
    datas = [mujoco.MjData(m) for _ in range(nthread)]
    models = [m] * batch
    n_steps = config.n_steps
    out = np.empty((batch, nstep, s0.size))
    sens = np.empty((batch, nstep, m.nsensordata))
    best = math.inf
    with mj_rollout.Rollout(nthread=nthread) as pool:
        for _ in range(repeats):
            state = np.tile(s0, (batch, 1))
            t = time.perf_counter()
            for _ in range(n_steps // nstep):
                pool.rollout(models, datas, state, nstep=nstep, skip_checks=True, state=out, sensordata=sens,
                             chunk_size=ROLLOUT_CHUNK)
                state = out[:, -1, :].copy()
            best = min(best, (time.perf_counter() - t) / (batch * (n_steps // nstep) * nstep))
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sims", type=int, action="append", help="simulations to price (repeatable); default: the "
                    "pre-scan of the paper's columns")
    ap.add_argument("--batch", type=int, default=512, help="configurations per rollout call (default 512)")
    ap.add_argument("--nstep", type=int, default=100, help="physics steps per rollout call (default 100)")
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    config = robot_config()
    search = make_search(config)
    pre = prescan_simulations(search)
    per = step_cost(config, args.batch, args.nstep, args.repeats)
    print(f"device      {describe_devices(pick_devices('cpu'))}, MuJoCo {mujoco.__version__}")
    print(f"rollout     {per * 1e6:.2f} µs per simulation-step ({args.batch} simulations per call, {args.nstep} steps "
          f"per call, {os.cpu_count()} threads, best of {args.repeats}); {config.n_steps} steps per simulation")
    rows = [("pre-scan of the paper's columns (after dedupe)", pre)] + [(f"{n} simulations", n)
                                                                       for n in (args.sims or [])]
    for what, n in rows:
        print(f"floor       {what}: {n} x {config.n_steps} x {per * 1e6:.2f} µs = {n * config.n_steps * per:.1f} s")


if __name__ == "__main__":
    main()
