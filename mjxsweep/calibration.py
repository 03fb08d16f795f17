"""Calibration of the knee spring rest angle q_d, the way the paper sizes its stiffness.

The λ = 1 leg dropped from 0.425 m should compress by about 10 % of its leg length at the lowest point
and settle with a final hip height between 0.30 and 0.33 m. Runs on MuJoCo C (fast for single runs).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.optimize import brentq

from .config import SweepConfig
from .model import leg_layout, load_model
from .native import native_rollout


def drop_reference(knee_rest_deg: float, config: SweepConfig | None = None) -> dict[str, float]:
    """Peak compression, lowest and final hip height of the λ = 1 leg for one rest angle."""
    config = config or SweepConfig()
    mj_model = load_model(config.model or None, timestep_s=config.timestep_s)
    layout = leg_layout(mj_model)
    out = native_rollout(mj_model, lam=1.0, k_total=config.k_total, q_ref=math.radians(knee_rest_deg), delay=0,
                         period=1, on=1, torque_limit=config.torque_limit_nm, drop_height_m=config.drop_height_m,
                         n_steps=config.n_steps, layout=layout)
    h = out["heights"]
    final_steps = int(round(config.final_window_s / config.timestep_s))
    low = float(h.min())
    return {"knee_rest_deg": knee_rest_deg, "lowest_height_m": low, "final_height_m": float(np.mean(h[-final_steps:])),
            "peak_compression": 1.0 - (low - layout.foot_radius_m) / layout.leg_length_m}


def calibrate_rest_angle(target_compression: float = 0.10, config: SweepConfig | None = None,
                         lo_deg: float = 5.0, hi_deg: float = 45.0) -> dict[str, float]:
    """Rest angle (deg, to 0.01°) whose λ = 1 drop reaches `target_compression`; with the resulting heights."""
    f = lambda deg: drop_reference(deg, config)["peak_compression"] - target_compression
    deg = brentq(f, lo_deg, hi_deg, xtol=0.01)
    return drop_reference(round(deg, 2), config) | {"target_compression": target_compression}
