"""Which simulator is right where MJX and MuJoCo C part (the hip servos of quadruped_cases_identified.toml)?

Each case of a case file on MuJoCo C (plain mj_step loop, mjxsweep.engine.oracle, float64) under several solver settings:
the MJCF's own (the one MJX runs: CG with capped iterations), a converged Newton solve (the native backend's), a
converged CG solve, and the converged Newton solve at half the time step (delays and periods kept in seconds). Per
setting: the settling time (the engine's `metrics.settling_time`, the case file's band, around the final window's
mean), the final base height, whether the base settled in time and high enough (the height rules of the verdict;
the attitude, base-contact and knee rules need the engine) and the largest base-height difference to the converged
Newton solve. If the capped solve on C reproduces MJX's trajectory and the converged solves agree with each other,
MJX's verdict is the capped solver's, not the model's; if the solves disagree among themselves, the verdict is
the numerics', not the model's (docs/quadruped_identification.md, "Solver robustness").

Usage: python scripts/hip_servo_solver_check.py [CASE_FILE] [--cases 2,5] [--duration 10]
"""

import argparse
import copy
import math

import mujoco
import numpy as np

from mjxsweep.studies.cases import load_cases
from mjxsweep.core.grid import on_steps, period_steps
from mjxsweep.core.metrics import settling_time
from mjxsweep.engine.native import option_model
from mjxsweep.engine.oracle import plain_rollout
from mjxsweep.robots import get_robot

NEWTON = (mujoco.mjtSolver.mjSOL_NEWTON, 100, 50, 1e-8)  # the native backend's converged solve


def variants(base: mujoco.MjModel, dt: float) -> list[tuple[str, mujoco.MjModel]]:
    def variant(timestep, solver=None):
        m = copy.copy(base)
        m.opt.timestep = timestep
        if solver is not None:
            m.opt.solver, m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance = solver
        return m
    own = f"MJCF: {mujoco.mjtSolver(base.opt.solver).name[6:]} {base.opt.iterations}/{base.opt.ls_iterations}"
    return [(own, variant(dt)), ("Newton 100/50, 1e-8", variant(dt, NEWTON)),
            ("CG 1000/100, 1e-10", variant(dt, (mujoco.mjtSolver.mjSOL_CG, 1000, 100, 1e-10))),
            ("Newton 100/50, 1e-8, dt/2", variant(dt / 2, NEWTON))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("cases", nargs="?", default="quadruped_cases_identified.toml")
    ap.add_argument("--cases", dest="only", default="", help="comma-separated case numbers (default: all)")
    ap.add_argument("--duration", type=float, default=None, help="s (default: the case file's)")
    args = ap.parse_args()
    cf = load_cases(args.cases)
    cfg, robot = cf.config, get_robot(cf.config.robot)
    only = {int(x) for x in args.only.split(",") if x}
    first = lambda name, default: (getattr(cfg, name) or (default,))[0]
    hip_kp = first("hip_servo_kp", 0.0)
    base = robot.load(cfg.model or None, timestep_s=cfg.timestep_s)
    layout = robot.layout(base)
    base = option_model(base, layout, first("knee_damping_nms", np.nan), first("floor_friction", np.nan),
                        first("floor_restitution", np.nan), hip_kp > 0)
    duration = args.duration or cfg.duration_s
    n_ms, final_ms = int(round(duration / 1e-3)), int(round(cfg.final_window_s / 1e-3))
    print(f"{cf.path}: hip servo kp {hip_kp:g}, active kd {first('active_kd_nms', 0.0):g}, one-way spring "
          f"{bool(first('spring_one_way', 0.0))}; {duration:g} s on MuJoCo C (float64); settling limit "
          f"{cfg.max_settling_s:g} s, band ±{cfg.settle_band_m * 1e3:g} mm")
    print(f"| case | solver | settle s | final base height m | settled and high (≤ {cfg.max_settling_s:g} s, ≥ "
          f"{cfg.min_final_height_m:g} m) | max abs dh to Newton mm | first dh > 1 mm at s |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for c in cf.cases:
        if only and c.case not in only:
            continue
        runs = {}
        for name, m in variants(base, cfg.timestep_s):
            dt = m.opt.timestep
            per = int(period_steps(np.array([c.freq_hz]), dt)[0])
            h = plain_rollout(
                robot, m, lam=c.lam, k_total=c.k_total, q_ref=math.radians(cfg.knee_rest_deg),
                torque_limit=cfg.torque_limit_nm, delay=int(round(c.delay_ms * 1e-3 / dt)), period=per,
                on=int(on_steps(np.array([per]), np.array([c.duty]), cfg.min_on_ms * 1e-3, dt)[0]),
                drop_height_m=c.drop_height_m, n_steps=int(round(duration / dt)), layout=layout,
                active_gain=first("active_gain", 1.0), active_kd=first("active_kd_nms", 0.0),
                one_way=bool(first("spring_one_way", 0.0)), hip_kp=hip_kp, hip_kd=cfg.hip_servo_kd_nms,
                hip_limit=cfg.torque_limit_nm)["heights"]
            runs[name] = np.interp(np.arange(1, n_ms + 1) * 1e-3, (np.arange(h.size) + 1) * dt, h)  # a 1 ms clock
        ref = runs["Newton 100/50, 1e-8"]
        for name, h in runs.items():
            final = float(np.mean(h[-final_ms:]))
            settle = float(settling_time(h, final, cfg.settle_band_m, 1e-3))
            dh = np.abs(h - ref)
            over = np.flatnonzero(dh > 1e-3)
            high = settle <= cfg.max_settling_s and final >= cfg.min_final_height_m
            print(f"| {c.case} | {name} | {settle:.3f} | {final:.4f} | {'yes' if high else 'no'} "
                  f"| {np.nanmax(dh) * 1e3:.2f} | "
                  f"{'-' if over.size == 0 else format((over[0] + 1) * 1e-3, '.3f')} |", flush=True)


if __name__ == "__main__":
    main()
