"""Solver settings vs a converged MuJoCo C solve on the leg drop (max |Δ hip height| over 2 s, in mm).

Usage: python benchmarks/solver_accuracy.py   (MuJoCo C only; ~1 min on one core)
"""

import math

import mujoco
import numpy as np

from mjxsweep.config import make_config
from mjxsweep.grid import on_steps, period_steps
from mjxsweep.model import load_model
from mjxsweep.native import native_rollout

POINTS = [(0.2, 0, 250, 0.25), (0.0, 25, 50, 0.5), (0.1, 35, 100, 0.5), (0.3, 30, 100, 0.25), (1.0, 0, 1000, 1.0)]
SETTINGS = [("CG 2/4", mujoco.mjtSolver.mjSOL_CG, 2, 4), ("CG 4/8", mujoco.mjtSolver.mjSOL_CG, 4, 8),
            ("CG 8/8", mujoco.mjtSolver.mjSOL_CG, 8, 8), ("Newton 1/4", mujoco.mjtSolver.mjSOL_NEWTON, 1, 4),
            ("Newton 2/4", mujoco.mjtSolver.mjSOL_NEWTON, 2, 4), ("Newton 3/8", mujoco.mjtSolver.mjSOL_NEWTON, 3, 8)]


def heights(cfg, point, solver, iterations, ls_iterations):
    lam, delay_ms, freq, duty = point
    m = load_model()
    m.opt.solver, m.opt.iterations, m.opt.ls_iterations = solver, iterations, ls_iterations
    per = int(period_steps(np.array([freq]), cfg.timestep_s)[0])
    on = int(on_steps(np.array([per]), np.array([duty]), 1e-3, cfg.timestep_s)[0])
    return native_rollout(m, lam=lam, k_total=cfg.k_total, q_ref=math.radians(cfg.knee_rest_deg), delay=delay_ms,
                          period=per, on=on, torque_limit=cfg.torque_limit_nm, drop_height_m=cfg.drop_height_m,
                          n_steps=cfg.n_steps)["heights"]


def main():
    cfg = make_config({})
    print("(λ, delay ms, Hz, duty)        " + "".join(f"{name:>12s}" for name, *_ in SETTINGS))
    for p in POINTS:
        ref = heights(cfg, p, mujoco.mjtSolver.mjSOL_NEWTON, 100, 50)
        errs = [1e3 * np.abs(heights(cfg, p, *s[1:]) - ref).max() for s in SETTINGS]
        print(f"{str(p):30s} " + "".join(f"{e:12.3f}" for e in errs))


if __name__ == "__main__":
    main()
