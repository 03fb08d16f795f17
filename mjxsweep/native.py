"""The same drop-landing run on MuJoCo C (`mujoco.mj_step`) with the controller written in plain Python.

This is the independent reference for the MJX rollout: the timing rule is implemented here as an event
queue of pending commands (as a real delayed bus would deliver them), not with the ring-buffer arithmetic
of `controller.py`, so the two implementations check each other.
"""

from __future__ import annotations

import collections
import dataclasses
import math

import mujoco
import numpy as np

from .model import LegLayout, initial_qpos, leg_layout


@dataclasses.dataclass
class PendingCommand:
    arrive: int  # first physics step on which the command acts
    expire: int  # first step on which it no longer acts
    torque: float  # Nm, already bounded


class QueueController:
    """Plain-Python delayed, sampled, duty-cycled virtual spring (steps: delay D, period P, motor window A)."""

    def __init__(self, k_active: float, q_ref: float, delay: int, period: int, on: int, torque_limit: float):
        self.k_active, self.q_ref, self.limit = k_active, q_ref, torque_limit
        self.delay, self.period, self.on = delay, period, on
        self.pending: collections.deque[PendingCommand] = collections.deque()
        self.current: PendingCommand | None = None

    def step(self, i: int, q: float) -> float:
        """Motor torque (Nm) for physics step i, given the knee angle q (rad) at t_i."""
        if i % self.period == 0:  # sample at t_k = k / f
            cmd = -self.k_active * (q - self.q_ref)
            cmd = max(-self.limit, min(self.limit, cmd))
            self.pending.append(PendingCommand(i + self.delay, i + self.delay + self.on, cmd))
        while self.pending and self.pending[0].arrive <= i:
            self.current = self.pending.popleft()
        if self.current is not None and self.current.arrive <= i < self.current.expire:
            return self.current.torque
        return 0.0


def native_rollout(mj_model: mujoco.MjModel, *, lam: float, k_total: float, q_ref: float, delay: int, period: int,
                   on: int, torque_limit: float, drop_height_m: float, n_steps: int,
                   layout: LegLayout | None = None) -> dict[str, np.ndarray]:
    """One drop on MuJoCo C. Returns per-step arrays: `heights` (m, at t_j = (j+1)·dt), `motor_torque` (Nm)."""
    layout = layout or leg_layout(mj_model)
    data = mujoco.MjData(mj_model)
    data.qpos[:] = initial_qpos(mj_model, layout, drop_height_m, q_ref)
    mujoco.mj_forward(mj_model, data)
    ctrl = QueueController((1.0 - lam) * k_total, q_ref, delay, period, on, torque_limit)
    k_passive = lam * k_total
    heights = np.empty(n_steps)
    torques = np.empty(n_steps)
    for i in range(n_steps):
        q = data.qpos[layout.knee_qpos]
        tau = ctrl.step(i, q)
        data.qfrc_applied[layout.knee_dof] = -k_passive * (q - q_ref) + tau
        mujoco.mj_step(mj_model, data)
        heights[i] = data.qpos[layout.rail_qpos]
        torques[i] = tau
        if not math.isfinite(heights[i]):
            heights[i:] = np.nan
            break
    return {"heights": heights, "motor_torque": torques}
