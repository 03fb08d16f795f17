"""Solver settings vs a converged MuJoCo C solve on the leg drop (max |Δ hip height| over 2 s, in mm).

Usage: python scripts/solver_accuracy.py   (MuJoCo C columns: a few seconds on one core; the last column runs
MJX with the shipped model's setting on the default JAX device)
"""

import math

import mujoco
import numpy as np

from mjxsweep.core.config import make_config
from mjxsweep.core.grid import on_steps, period_steps
from mjxsweep.engine.oracle import plain_rollout
from mjxsweep.robots import get_robot
from mjxsweep.engine import simulate_points

LEG = get_robot("leg")

POINTS = [(0.2, 0, 250, 0.25), (0.0, 25, 50, 0.5), (0.1, 35, 100, 0.5), (0.3, 30, 100, 0.25), (1.0, 0, 1000, 1.0)]
NEWTON, CG = mujoco.mjtSolver.mjSOL_NEWTON, mujoco.mjtSolver.mjSOL_CG
SETTINGS = [("CG 2/4", CG, 2, 4), ("CG 4/8", CG, 4, 8), ("CG 8/8", CG, 8, 8), ("Newton 1/4", NEWTON, 1, 4),
            ("Newton 2/2", NEWTON, 2, 2), ("Newton 2/3", NEWTON, 2, 3), ("Newton 2/4", NEWTON, 2, 4),
            ("Newton 3/8", NEWTON, 3, 8)]


def heights(cfg, point, solver, iterations, ls_iterations):
    lam, delay_ms, freq, duty = point
    m = LEG.load()
    m.opt.solver, m.opt.iterations, m.opt.ls_iterations = solver, iterations, ls_iterations
    per = int(period_steps(np.array([freq]), cfg.timestep_s)[0])
    on = int(on_steps(np.array([per]), np.array([duty]), 1e-3, cfg.timestep_s)[0])
    return plain_rollout(LEG, m, lam=lam, k_total=cfg.k_total[0], q_ref=math.radians(cfg.knee_rest_deg),
                         delay=delay_ms, period=per, on=on, torque_limit=cfg.torque_limit_nm,
                         drop_height_m=cfg.drop_height_m[0], n_steps=cfg.n_steps)["heights"]


def main():
    cfg = make_config({})
    shipped = LEG.load().opt
    mjx_name = f"MJX {'Newton' if shipped.solver == NEWTON else 'CG'} {shipped.iterations}/{shipped.ls_iterations}"
    lam, delay, freq, duty = map(np.array, zip(*POINTS))
    mjx_heights = simulate_points(cfg, lam, delay, freq, duty, backend="mjx")  # the shipped model on MJX, float32
    print("MuJoCo C (float64) with capped settings, and MJX with the shipped model's, against MuJoCo C Newton 100/50:")
    print(f"{'(λ, delay ms, Hz, duty)':30s} " + "".join(f"{name:>12s}" for name, *_ in SETTINGS) + f"{mjx_name:>16s}")
    for i, p in enumerate(POINTS):
        ref = heights(cfg, p, NEWTON, 100, 50)
        errs = [1e3 * np.abs(heights(cfg, p, *s[1:]) - ref).max() for s in SETTINGS]
        errs.append(1e3 * np.abs(mjx_heights[i] - ref).max())
        print(f"{str(p):30s} " + "".join(f"{e:12.3f}" for e in errs[:-1]) + f"{errs[-1]:16.3f}")


if __name__ == "__main__":
    main()
