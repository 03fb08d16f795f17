"""Plain-Python references, independent of the engine: the tests' oracle and the serial baselines.

The controller's timing rule is implemented here as an event queue of pending commands (as a real delayed bus
would deliver them), not with the ring-buffer arithmetic of `controller.py`, and the loop is a plain
`mujoco.mj_step` loop on the robot's own MJCF, so an agreement with the engine checks both at once.
"""

from __future__ import annotations

import collections
import dataclasses

import mujoco
import numpy as np

from ..robots.base import Layout, Robot


@dataclasses.dataclass
class PendingCommand:
    arrive: int  # first physics step on which the command acts
    expire: int  # first step on which it no longer acts
    torque: float  # Nm, already bounded


class QueueController:
    """Plain-Python delayed, sampled, duty-cycled virtual spring with optional velocity feedback d_active
    (steps: delay D, period P, motor window A)."""

    def __init__(self, k_active: float, q_ref: float, delay: int, period: int, on: int, torque_limit: float,
                 d_active: float = 0.0):
        self.k_active, self.d_active, self.q_ref, self.limit = k_active, d_active, q_ref, torque_limit
        self.delay, self.period, self.on = delay, period, on
        self.pending: collections.deque[PendingCommand] = collections.deque()
        self.current: PendingCommand | None = None

    def step(self, i: int, q: float, qd: float = 0.0) -> float:
        """Motor torque (Nm) for physics step i, given the knee angle q (rad) and velocity qd (rad/s) at t_i."""
        if i % self.period == 0:  # sample at t_k = k / f
            cmd = -self.k_active * (q - self.q_ref) - self.d_active * qd
            cmd = max(-self.limit, min(self.limit, cmd))
            self.pending.append(PendingCommand(i + self.delay, i + self.delay + self.on, cmd))
        while self.pending and self.pending[0].arrive <= i:
            self.current = self.pending.popleft()
        if self.current is not None and self.current.arrive <= i < self.current.expire:
            return self.current.torque
        return 0.0


def plain_rollout(robot: Robot, mj_model: mujoco.MjModel, *, lam: float, k_total: float, q_ref: float, delay: int,
                  period: int, on: int, torque_limit: float, drop_height_m: float, n_steps: int,
                  layout: Layout | None = None, active_gain: float = 1.0, active_kd: float = 0.0,
                  one_way: bool = False, hip_kp: float = 0.0, hip_kd: float = 0.0, hip_limit: float = 0.0
                  ) -> dict[str, np.ndarray]:
    """One drop on MuJoCo C, one QueueController per knee (steps: D, P, A); the active law
    −active_gain (1 − λ) K (q − q_d) − (1 − λ) active_kd q̇, a one-way spring if `one_way` (zero while q < q_d).
    With `hip_kp` > 0 each hip gets clip(hip_kp (−q_knee/2 − q_hip) − hip_kd q̇_hip, ±hip_limit) (the caller turns
    the hip equalities off). Model options that are model fields (damping, floor) are set on `mj_model` by the
    caller. Per-step arrays at t_j = (j+1)·dt:
    `heights` (m), `motor_torque` (n, K) Nm, `qpos` (n, nq), `grf_n` (the constraint force on the height
    coordinate); NaN from the first non-finite state on."""
    layout = layout or robot.layout(mj_model)
    data = mujoco.MjData(mj_model)
    data.qpos[:] = robot.release_qpos(mj_model, layout, drop_height_m, q_ref)
    mujoco.mj_forward(mj_model, data)
    ctrls = [QueueController(active_gain * (1.0 - lam) * k_total, q_ref, delay, period, on, torque_limit,
                             (1.0 - lam) * active_kd) for _ in layout.knee_qpos]
    k_passive = lam * k_total
    out = {"heights": np.full(n_steps, np.nan), "motor_torque": np.full((n_steps, layout.n_knees), np.nan),
           "qpos": np.full((n_steps, mj_model.nq), np.nan), "grf_n": np.full(n_steps, np.nan)}
    for i in range(n_steps):
        for j, ctrl in enumerate(ctrls):
            q = data.qpos[layout.knee_qpos[j]]
            tau = ctrl.step(i, q, data.qvel[layout.knee_dof[j]])
            spring = 0.0 if one_way and q < q_ref else -k_passive * (q - q_ref)
            data.qfrc_applied[layout.knee_dof[j]] = spring + tau
            if hip_kp > 0:
                hip = hip_kp * (-0.5 * q - data.qpos[layout.hip_qpos[j]]) - hip_kd * data.qvel[layout.hip_dof[j]]
                data.qfrc_applied[layout.hip_dof[j]] = max(-hip_limit, min(hip_limit, hip))
            out["motor_torque"][i, j] = tau
        mujoco.mj_step(mj_model, data)
        if not np.all(np.isfinite(data.qpos)):
            break
        out["heights"][i] = data.qpos[layout.height_qpos]
        out["qpos"][i] = data.qpos
        out["grf_n"][i] = data.qfrc_constraint[layout.height_dof]
    return out


class NoisyQueueController:
    """Plain-Python event queue of the stochastic loop (core/loop_noise.py's rule, written independently of its
    state-tracking arithmetic): each sample becomes a pending command with its own arrival step; at each step the
    newest arriving sample, if newer than the newest so far, takes over (a lost one keeps the last command given),
    and the motor acts for A steps from its arrival. `draw(k) -> (jitter steps, angle noise, lost)` is the cell's
    random stream (loop_noise.draws). Arithmetic in float32, as the engine's controller."""

    def __init__(self, k_active: float, q_ref: float, delay: int, period: int, on: int, torque_limit: float,
                 draw, d_active: float = 0.0, resolution: float = 0.0):
        f = np.float32
        self.k_active, self.d_active, self.q_ref, self.limit = f(k_active), f(d_active), f(q_ref), f(torque_limit)
        self.delay, self.period, self.on, self.draw, self.resolution = delay, period, on, draw, f(resolution)
        self.pending: list[tuple[int, int, np.float32, bool]] = []  # (arrival, sample, command, lost)
        self.newest, self.newest_arrival, self.held = -1, -1, None

    def step(self, i: int, q: float, qd: float = 0.0) -> float:
        if i % self.period == 0:
            k = i // self.period
            jitter, eps, lost = self.draw(k)
            measured = np.float32(q) + np.float32(eps)
            if self.resolution > 0:
                measured = np.round(measured / self.resolution) * self.resolution
            command = -self.k_active * (measured - self.q_ref) - self.d_active * np.float32(qd)
            self.pending.append((i + max(0, self.delay + int(jitter)), k, np.float32(command), bool(lost)))
        arriving = [c for c in self.pending if c[0] == i]
        self.pending = [c for c in self.pending if c[0] > i]
        if arriving:
            _, k, command, lost = max(arriving, key=lambda c: c[1])
            if k > self.newest:
                self.newest, self.newest_arrival = k, i
                if not lost:
                    self.held = command
        if self.held is not None and i < self.newest_arrival + self.on:
            return float(np.clip(self.held, -self.limit, self.limit))
        return 0.0
