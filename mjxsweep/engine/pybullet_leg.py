"""The paper's engine as a baseline: the same leg drop in PyBullet, controlled from a Python loop.

Masses, inertias, segment lengths, joint damping, knee range and foot radius are read from the shipped MJCF, the
hip is coupled to the knee (hip = −knee/2) by a gear constraint, and the knee torque comes from the same
plain-Python controller as the MuJoCo C reference (`oracle.QueueController`). Contact is PyBullet's own (rigid,
with its default ERP), so landings differ somewhat from MuJoCo's soft contact; the point is the cost per step.
Optional: needs `pip install -e ".[bench]"` (pybullet).
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..robots import get_robot
from .oracle import QueueController


class PyBulletLeg:
    """One PyBullet world (DIRECT mode) holding the leg; `drop(...)` resets it and runs one landing."""

    def __init__(self, timestep_s: float = 0.001, mj_model: mujoco.MjModel | None = None):
        import pybullet as pb  # the optional `bench` extra: imported only when a PyBullet baseline is asked for
        from pybullet_utils.bullet_client import BulletClient  # setup only; the step loop calls pybullet directly

        m = mj_model or get_robot("leg").load(timestep_s=timestep_s)
        self.layout = lay = get_robot("leg").layout(m)
        self.pb, self.client = pb, BulletClient(connection_mode=pb.DIRECT)
        c = self.client
        c.setGravity(0, 0, -9.81)
        c.setTimeStep(timestep_s)
        c.createMultiBody(0, c.createCollisionShape(pb.GEOM_PLANE))
        body = lambda name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, name)
        links = [body(n) for n in ("body", "thigh", "shank", "foot")]
        seg = float(m.body_pos[body("shank"), 2])  # −0.16 m
        foot = c.createCollisionShape(pb.GEOM_SPHERE, radius=lay.foot_radius_m)
        self.leg = c.createMultiBody(
            baseMass=0, basePosition=[0, 0, 0],
            linkMasses=[float(m.body_mass[b]) for b in links],
            linkCollisionShapeIndices=[-1, -1, -1, foot], linkVisualShapeIndices=[-1] * 4,
            linkPositions=[[0, 0, 0], [0, 0, 0], [0, 0, seg], [0, 0, seg]],
            linkOrientations=[[0, 0, 0, 1]] * 4,
            linkInertialFramePositions=[m.body_ipos[b].tolist() for b in links],
            linkInertialFrameOrientations=[[0, 0, 0, 1]] * 4,
            linkParentIndices=[0, 1, 2, 3],
            linkJointTypes=[pb.JOINT_PRISMATIC, pb.JOINT_REVOLUTE, pb.JOINT_REVOLUTE, pb.JOINT_FIXED],
            linkJointAxis=[[0, 0, 1], [0, 1, 0], [0, 1, 0], [0, 0, 1]])
        self.rail, self.hip, self.knee = 0, 1, 2
        for j, b in enumerate(links):
            c.changeDynamics(self.leg, j, localInertiaDiagonal=m.body_inertia[b].tolist(), linearDamping=0,
                             angularDamping=0, lateralFriction=1.0, restitution=0.0)
        for j, name in ((self.hip, "hip"), (self.knee, "knee")):
            jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            c.changeDynamics(self.leg, j, jointDamping=float(m.dof_damping[m.jnt_dofadr[jid]]))
        lo, hi = m.jnt_range[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "knee")]
        c.changeDynamics(self.leg, self.knee, jointLowerLimit=float(lo), jointUpperLimit=float(hi))
        gear = c.createConstraint(self.leg, self.hip, self.leg, self.knee, pb.JOINT_GEAR, [0, 1, 0], [0, 0, 0],
                                  [0, 0, 0])
        c.changeConstraint(gear, gearRatio=0.5, maxForce=1e4, erp=0.8)  # hip + 0.5·knee = 0 (checked)
        c.setJointMotorControlArray(self.leg, [0, 1, 2], pb.VELOCITY_CONTROL, forces=[0, 0, 0])  # no default motors

    def drop(self, *, lam: float, k_total: float, q_ref: float, delay: int, period: int, on: int,
             torque_limit: float, drop_height_m: float, n_steps: int) -> np.ndarray:
        """One landing; returns the hip heights (m) after each step, shape (n_steps,)."""
        c, pb, leg, cid = self.client, self.pb, self.leg, self.client._client
        c.resetJointState(leg, self.rail, drop_height_m, 0.0)
        c.resetJointState(leg, self.hip, -0.5 * q_ref, 0.0)
        c.resetJointState(leg, self.knee, q_ref, 0.0)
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
        self.client.disconnect()


def drop_many(rows: list[dict]) -> list[float]:
    """Run landings (keyword dicts for `PyBulletLeg.drop`) in one process; returns each run's final hip height (m)."""
    leg = PyBulletLeg()
    return [float(leg.drop(**r)[-1]) for r in rows]


def available() -> bool:
    try:
        import pybullet  # noqa: F401  (the optional `bench` extra)
    except ImportError:
        return False
    return True

