"""The paper's setup as a speed baseline: one leg drop in PyBullet, controlled from a plain Python loop.

The leg is built from its MJCF by the PyBullet backend's builder (pybullet_backend.body_from_mjcf: masses,
inertias, segments, joint damping and range, the hip gear), and the knee torque comes from the same plain-Python
controller as the MuJoCo C reference (`oracle.QueueController`), one configuration at a time, as a serial
PyBullet study runs. `mjxsweep bench` and benchmarks/cpu_head_to_head.py time it; the PyBullet backend
(`--backend pybullet`) is the batched engine behind the API. Optional: needs `pip install -e ".[bench]"`.
"""

from __future__ import annotations

import numpy as np

from ..robots import get_robot
from .oracle import QueueController
from .pybullet_backend import add_gears, available, body_from_mjcf, new_world, require, set_state

__all__ = ["PyBulletLeg", "available", "drop_many"]


class PyBulletLeg:
    """One PyBullet world (DIRECT mode) holding the leg; `drop(...)` resets it and runs one landing."""

    def __init__(self, timestep_s: float = 0.001, mj_model=None):
        require()
        import pybullet as pb  # the optional `bench` extra: imported only when a PyBullet baseline is asked for

        robot = get_robot("leg")
        m = mj_model or robot.load(timestep_s=timestep_s)
        self.mj_model, self.layout = m, robot.layout(m)
        self.pb, self.cid = pb, pb.connect(pb.DIRECT)
        new_world(pb, self.cid, m)
        self.leg, self.map = body_from_mjcf(pb, self.cid, m, self.layout)
        add_gears(pb, self.cid, self.leg, self.map)
        self.rail = self.map.joints[self.map.qpos.index(self.layout.height_qpos)]
        self.knee = self.map.knee_joints[0]

    def drop(self, *, lam: float, k_total: float, q_ref: float, delay: int, period: int, on: int,
             torque_limit: float, drop_height_m: float, n_steps: int) -> np.ndarray:
        """One landing; returns the hip heights (m) after each step, shape (n_steps,)."""
        pb, leg, cid = self.pb, self.leg, self.cid
        set_state(pb, cid, leg, self.map, get_robot("leg").release_qpos(self.mj_model, self.layout, drop_height_m, q_ref),
                  (0.0, 0.0))
        ctrl = QueueController((1.0 - lam) * k_total, q_ref, delay, period, on, torque_limit)
        k_passive = lam * k_total
        heights = np.empty(n_steps)
        state, motor, step, torque = pb.getJointState, pb.setJointMotorControl2, pb.stepSimulation, pb.TORQUE_CONTROL
        for i in range(n_steps):
            q = state(leg, self.knee, physicsClientId=cid)[0]
            tau = -k_passive * (q - q_ref) + ctrl.step(i, q)
            motor(leg, self.knee, torque, force=tau, physicsClientId=cid)
            step(physicsClientId=cid)
            heights[i] = state(leg, self.rail, physicsClientId=cid)[0]
        return heights

    def close(self) -> None:
        self.pb.disconnect(physicsClientId=self.cid)


def drop_many(rows: list[dict]) -> list[float]:
    """Run landings (keyword dicts for `PyBulletLeg.drop`) in one process; returns each run's final hip height (m)."""
    leg = PyBulletLeg()
    return [float(leg.drop(**r)[-1]) for r in rows]
