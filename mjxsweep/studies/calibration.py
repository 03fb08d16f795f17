"""Calibration of the knee spring rest angle q_d, the way the paper sizes its stiffness (MuJoCo C, plain loop).

The λ = 1 leg dropped from 0.425 m should compress by about 10 % of its leg length at the lowest point and settle
with a final hip height between 0.30 and 0.33 m (`calibrate_rest_angle`). The quadruped's rest angle is chosen
so that its λ = 1 knees stand at the calibrated leg's standing knee flexion (`calibrate_knee_rest`).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from ..core.config import ConfigError, SweepConfig
from ..engine import plain_rollout
from ..robots import get_robot, make_config, robot_config


READINGS = ("straight", "touchdown")  # what the paper's "10 % compression" is measured from


def drop_reference(knee_rest_deg: float, config: SweepConfig | None = None) -> dict[str, float]:
    """Peak compression, lowest and final height of the λ = 1 robot (default: the leg) for one rest angle.

    `peak_compression` is measured from the straight leg; `peak_compression_touchdown` from the leg's length at
    touchdown (the knee at q_d): 1 − (lowest height − foot radius) / (leg length · cos(q_d / 2))."""
    config = config or make_config()
    robot = get_robot(config.robot)
    mj_model = robot.load(config.model or None, timestep_s=config.timestep_s)
    layout = robot.layout(mj_model)
    out = plain_rollout(robot, mj_model, lam=1.0, k_total=config.scalar("k_total"),
                        q_ref=math.radians(knee_rest_deg), delay=0, period=1, on=1,
                        torque_limit=config.torque_limit_nm, drop_height_m=config.scalar("drop_height_m"),
                        n_steps=config.n_steps, layout=layout)
    h = out["heights"]
    final_steps = int(round(config.final_window_s / config.timestep_s))
    low = float(h.min())
    return {"knee_rest_deg": knee_rest_deg, "lowest_height_m": low, "final_height_m": float(np.mean(h[-final_steps:])),
            "peak_compression": 1.0 - (low - layout.foot_radius_m) / layout.leg_length_m,
            "peak_compression_touchdown": 1.0 - (low - layout.foot_radius_m) / (
                layout.standing_height(math.radians(knee_rest_deg)) - layout.foot_radius_m),
            "standing_knee_deg": math.degrees(float(np.mean(out["qpos"][-final_steps:, list(layout.knee_qpos)])))}


def calibrate_rest_angle(target_compression: float = 0.10, config: SweepConfig | None = None,
                         lo_deg: float = 5.0, hi_deg: float = 45.0, reading: str = "straight") -> dict[str, float]:
    """Rest angle (deg, to 0.01°) whose λ = 1 drop reaches `target_compression`, measured from the straight leg or
    from its length at touchdown (`reading`); with the resulting heights."""
    if not (isinstance(target_compression, (int, float)) and 0.0 < target_compression < 1.0):
        raise ConfigError(f"target: {target_compression!r} is out of range; allowed: 0 < target < 1 (a fraction of the "
                          "leg length)")
    if reading not in READINGS:
        raise ConfigError(f"reading: {reading!r} is not one of {', '.join(READINGS)}")
    key = "peak_compression" if reading == "straight" else "peak_compression_touchdown"
    f = lambda deg: drop_reference(deg, config)[key] - target_compression
    ends = f(lo_deg), f(hi_deg)
    if ends[0] * ends[1] > 0:
        raise ConfigError(f"target: no rest angle between {lo_deg:g} and {hi_deg:g} degrees gives a peak compression of "
                          f"{target_compression:g} (they give {ends[0] + target_compression:.3f} .. "
                          f"{ends[1] + target_compression:.3f})")
    deg = brentq(f, lo_deg, hi_deg, xtol=0.01)
    return drop_reference(round(deg, 2), config) | {"target_compression": target_compression, "reading": reading}


def calibrate_knee_rest(target_knee_deg: float = 30.20, lo_deg: float = 15.0, hi_deg: float = 35.0) -> float:
    """Rest angle (deg, to 0.01°) at which the λ = 1 quadruped, dropped low (0.35 m) and left 4 s, stands with its
    knees at `target_knee_deg`. The default is the calibrated leg's standing knee flexion as its final hip height
    gives it, 2·acos((0.321 − 0.012)/0.32) = 30.20° (the simulated leg's knee, 1.9 mm deeper in the soft contact,
    stands at 27.2°; docs/quadruped.md). Seconds on MuJoCo C."""
    quad = robot_config({"drop_height_m": [0.35], "duration_s": 4.0, "final_window_s": 0.5}, "quadruped")
    deg = brentq(lambda d: drop_reference(d, quad)["standing_knee_deg"] - target_knee_deg, lo_deg, hi_deg, xtol=0.005)
    return round(deg, 2)
