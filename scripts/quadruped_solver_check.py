"""The quadruped's seven cases on MuJoCo C (plain mj_step loop, mjxsweep.engine.oracle) with the shipped (capped) solver
and with a converged one: max |Δ base height| over the landing and over the whole run, and both verdicts' final
heights. About 10 s on one core.

Usage: python scripts/quadruped_solver_check.py [--iterations 100] [--ls-iterations 50] [--landing-s 2.5]
"""

import argparse
import math

import numpy as np

from mjxsweep.studies.cases import load_cases
from mjxsweep.core.grid import on_steps, period_steps
from mjxsweep.engine.oracle import plain_rollout
from mjxsweep.robots import get_robot


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--iterations", type=int, default=100)
    ap.add_argument("--ls-iterations", type=int, default=50)
    ap.add_argument("--landing-s", type=float, default=2.5)
    args = ap.parse_args()
    cf = load_cases()
    cfg, robot = cf.config, get_robot("quadruped")
    capped, converged = robot.load(timestep_s=cfg.timestep_s), robot.load(timestep_s=cfg.timestep_s)
    converged.opt.iterations, converged.opt.ls_iterations = args.iterations, args.ls_iterations
    n_landing = int(round(args.landing_s / cfg.timestep_s))
    print(f"capped {capped.opt.iterations}/{capped.opt.ls_iterations} vs converged {args.iterations}/"
          f"{args.ls_iterations}: max |Δ base height| (mm) over {args.landing_s:g} s and over {cfg.duration_s:g} s")
    for c in cf.cases:
        per = int(period_steps(np.array([c.freq_hz]), cfg.timestep_s)[0])
        kw = dict(lam=c.lam, k_total=c.k_total, q_ref=math.radians(cfg.knee_rest_deg), torque_limit=cfg.torque_limit_nm,
                  delay=int(round(c.delay_ms * 1e-3 / cfg.timestep_s)), period=per, drop_height_m=c.drop_height_m,
                  on=int(on_steps(np.array([per]), np.array([c.duty]), cfg.min_on_ms * 1e-3, cfg.timestep_s)[0]),
                  n_steps=cfg.n_steps)
        a, b = (plain_rollout(robot, m, **kw)["heights"] for m in (capped, converged))
        dh = np.abs(a - b)
        print(f"case {c.case}: {1e3 * np.nanmax(dh[:n_landing]):8.3f} {1e3 * np.nanmax(dh):8.3f}")


if __name__ == "__main__":
    main()
