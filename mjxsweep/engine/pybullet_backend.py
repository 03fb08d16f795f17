"""The paper's engine as a third backend: any robot of mjxsweep in PyBullet, built from its MJCF.

`body_from_mjcf` turns the robot's MuJoCo model into one PyBullet multibody: every body becomes a link with its mass,
inertia (diagonal, its principal frame), position and orientation; hinge and slide joints become revolute and
prismatic joints with the MJCF's axis, damping and range; a free root joint becomes the multibody's free base; the
floor-contact geoms (spheres, boxes) become collision shapes and the floor plane the ground; each equality
hip = −knee/2 becomes a gear constraint. Contact and solver are PyBullet's defaults (rigid contact, 50 sequential-
impulse iterations, its ERP and split impulse) at the config's time step; docs/pybullet.md lists every choice.

`PyBulletBackend` runs a chunk like the MuJoCo C backend (native.py) and returns the same `RunOutput`: only the
physics step is PyBullet's. The knee law (the controller of core/controller.py, vmapped, float32), the spring and
the hip servo (float64), the metrics (rollout.observe) and the verdicts are the engine's. Rows run in worlds of
`WORLD_SIZE` robots each, spaced apart so that they never touch; a row's trajectory does not depend on its world
mates beyond rounding (tests/test_pybullet.py). Optional: needs the `bench` extra (`pip install "mjxsweep[bench]"`).
"""

from __future__ import annotations

import dataclasses
from importlib import metadata

import jax
import mujoco
import numpy as np

from ..core.config import ConfigError
from ..core.grid import FlatGrid
from ..robots.base import Layout, ModelError
from .native import _init, _post, _pre, option_model
from .rollout import MAX_SPEED, ModelOptions, RunOutput, RunParams, RunSpec, hip_torques, spring_torque

WORLD_SIZE = 32  # robots per PyBullet world: its step cost per robot grows with the world (4x at 300; measured)
POOL = 8  # PyBullet worlds kept per backend (each DIRECT client takes ≈ 29 MB); larger batches run in turns
SPACING_M = 3.0  # distance between neighbouring robots of a world
GEAR_MAX_FORCE, GEAR_ERP = 1e4, 0.8  # the hip gear constraint: effectively unbounded, stiff


def available() -> bool:
    try:
        import pybullet  # noqa: F401  (the optional `bench` extra)
    except ImportError:
        return False
    return True


def require() -> None:
    if not available():
        raise ConfigError("backend: 'pybullet' needs PyBullet, the optional bench extra: pip install "
                          "'mjxsweep[bench]' (or pybullet==3.2.7)")


def version() -> str:
    return metadata.version("pybullet")


def _xyzw(wxyz) -> list[float]:
    w, x, y, z = (float(v) for v in wxyz)
    return [x, y, z, w]


@dataclasses.dataclass(frozen=True)
class BodyMap:
    """How a PyBullet multibody built from an MJCF maps back to MuJoCo's qpos and qvel."""

    free_qpos: int  # qpos address of the free root joint (-1: the root hangs from the world on a joint)
    free_dof: int
    joints: tuple[int, ...]  # PyBullet joint index of each MuJoCo hinge or slide joint (in `qpos`, `dof` order)
    qpos: tuple[int, ...]
    dof: tuple[int, ...]
    knee_joints: tuple[int, ...]  # PyBullet joint index of each knee and hip (the layout's order)
    hip_joints: tuple[int, ...]
    gears: tuple[tuple[int, int, float], ...]  # (hip joint, knee joint, ratio r): the constraint hip + r·knee = 0
    collides: tuple[int, ...]  # PyBullet link indices with a collision shape (-1: the base)


def _collision(pb, client, m: mujoco.MjModel, geoms: list[int]) -> int:
    if not geoms:
        return -1
    if len(geoms) > 1:
        raise ModelError(f"model: body {m.geom_bodyid[geoms[0]]} has {len(geoms)} floor-contact geoms; the PyBullet "
                         "backend takes one per body")
    g = geoms[0]
    pos, orn = m.geom_pos[g].tolist(), _xyzw(m.geom_quat[g])
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_SPHERE:
        return pb.createCollisionShape(pb.GEOM_SPHERE, radius=float(m.geom_size[g, 0]), collisionFramePosition=pos,
                                       collisionFrameOrientation=orn, physicsClientId=client)
    if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
        return pb.createCollisionShape(pb.GEOM_BOX, halfExtents=m.geom_size[g].tolist(), collisionFramePosition=pos,
                                       collisionFrameOrientation=orn, physicsClientId=client)
    raise ModelError(f"model: geom {mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g)!r} touches the floor but is "
                     "neither a sphere nor a box (the PyBullet backend's shapes)")


def body_from_mjcf(pb, client: int, m: mujoco.MjModel, layout: Layout, position=(0.0, 0.0)) -> tuple[int, BodyMap]:
    """One multibody of the robot in world `client`, its root at (x, y) = `position`; joints at MuJoCo's qpos0."""
    if m.nbody < 2 or sum(m.body_parentid[b] == 0 for b in range(1, m.nbody)) != 1:
        raise ModelError("model: the PyBullet backend needs exactly one body tree under the world")
    contact = {mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, n) for n in layout.contact_geoms}
    geoms = {b: [g for g in sorted(contact) if m.geom_bodyid[g] == b] for b in range(1, m.nbody)}
    free = m.body_jntnum[1] == 1 and m.jnt_type[m.body_jntadr[1]] == mujoco.mjtJoint.mjJNT_FREE
    if free and ((m.body_ipos[1] != 0).any() or (m.body_iquat[1] != [1, 0, 0, 0]).any()):
        raise ModelError("model: a free root body needs its inertial frame at its origin (PyBullet's base frame)")
    links = list(range(2 if free else 1, m.nbody))
    index = {b: i for i, b in enumerate(links)}  # MuJoCo body -> PyBullet link index
    kinds = {int(mujoco.mjtJoint.mjJNT_HINGE): pb.JOINT_REVOLUTE, int(mujoco.mjtJoint.mjJNT_SLIDE): pb.JOINT_PRISMATIC}
    types, axes = [], []
    for b in links:
        if m.body_jntnum[b] > 1:
            raise ModelError(f"model: body {b} has {m.body_jntnum[b]} joints; the PyBullet backend takes at most one")
        j = m.body_jntadr[b]
        if m.body_jntnum[b] and (int(m.jnt_type[j]) not in kinds or (m.jnt_pos[j] != 0).any()):
            raise ModelError(f"model: joint {j} must be a hinge or slide at its body's origin for the PyBullet backend")
        types.append(kinds[int(m.jnt_type[j])] if m.body_jntnum[b] else pb.JOINT_FIXED)
        axes.append(m.jnt_axis[j].tolist() if m.body_jntnum[b] else [0, 0, 1])
    x, y = position
    body = pb.createMultiBody(
        baseMass=float(m.body_mass[1]) if free else 0.0,
        baseCollisionShapeIndex=_collision(pb, client, m, geoms[1]) if free else -1,
        basePosition=[x + float(m.body_pos[1, 0]), y + float(m.body_pos[1, 1]), float(m.body_pos[1, 2])] if free
        else [x, y, 0.0],
        baseOrientation=_xyzw(m.body_quat[1]) if free else [0, 0, 0, 1],
        linkMasses=[float(m.body_mass[b]) for b in links],
        linkCollisionShapeIndices=[_collision(pb, client, m, geoms[b]) for b in links],
        linkVisualShapeIndices=[-1] * len(links),
        linkPositions=[m.body_pos[b].tolist() for b in links],
        linkOrientations=[_xyzw(m.body_quat[b]) for b in links],
        linkInertialFramePositions=[m.body_ipos[b].tolist() for b in links],
        linkInertialFrameOrientations=[_xyzw(m.body_iquat[b]) for b in links],
        linkParentIndices=[index[m.body_parentid[b]] + 1 if m.body_parentid[b] in index else 0 for b in links],
        linkJointTypes=types, linkJointAxis=axes, physicsClientId=client)
    if free:
        pb.changeDynamics(body, -1, localInertiaDiagonal=m.body_inertia[1].tolist(), linearDamping=0,
                          angularDamping=0, physicsClientId=client)
    joint_of = {}
    for i, b in enumerate(links):
        pb.changeDynamics(body, i, localInertiaDiagonal=m.body_inertia[b].tolist(), linearDamping=0,
                          angularDamping=0, physicsClientId=client)
        if m.body_jntnum[b]:
            j = int(m.body_jntadr[b])
            joint_of[j] = i
            pb.changeDynamics(body, i, jointDamping=float(m.dof_damping[m.jnt_dofadr[j]]), physicsClientId=client)
            if m.jnt_limited[j]:
                lo, hi = (float(v) for v in m.jnt_range[j])
                pb.changeDynamics(body, i, jointLowerLimit=lo, jointUpperLimit=hi, physicsClientId=client)
            pb.setJointMotorControl2(body, i, pb.VELOCITY_CONTROL, force=0, physicsClientId=client)  # no default motor
    ordered = sorted(joint_of, key=lambda j: m.jnt_qposadr[j])
    by_qpos = {int(m.jnt_qposadr[j]): joint_of[j] for j in joint_of}
    gears = []
    for e in layout.hip_equalities:
        c = m.eq_data[e, :5]
        if abs(c[0]) > 1e-12 or (c[2:] != 0).any():
            raise ModelError(f"model: equality {e} must be hip = c·knee for the PyBullet backend's gear")
        gears.append((joint_of[int(m.eq_obj1id[e])], joint_of[int(m.eq_obj2id[e])], float(-c[1])))
    collides = tuple(([-1] if free and geoms[1] else []) + [index[b] for b in links if geoms[b]])
    bmap = BodyMap(free_qpos=int(m.jnt_qposadr[m.body_jntadr[1]]) if free else -1,
                   free_dof=int(m.jnt_dofadr[m.body_jntadr[1]]) if free else -1,
                   joints=tuple(joint_of[j] for j in ordered), qpos=tuple(int(m.jnt_qposadr[j]) for j in ordered),
                   dof=tuple(int(m.jnt_dofadr[j]) for j in ordered),
                   knee_joints=tuple(by_qpos[q] for q in layout.knee_qpos),
                   hip_joints=tuple(by_qpos[q] for q in layout.hip_qpos), gears=tuple(gears), collides=collides)
    return body, bmap


def add_gears(pb, client: int, body: int, bmap: BodyMap) -> None:
    """The hip couplings hip + r·knee = 0 as gear constraints (left out when hip servos hold the hips)."""
    for hip, knee, ratio in bmap.gears:
        gear = pb.createConstraint(body, hip, body, knee, pb.JOINT_GEAR, [0, 1, 0], [0, 0, 0], [0, 0, 0],
                                   physicsClientId=client)
        pb.changeConstraint(gear, gearRatio=ratio, maxForce=GEAR_MAX_FORCE, erp=GEAR_ERP, physicsClientId=client)


def new_world(pb, client: int, m: mujoco.MjModel) -> int:
    """Reset world `client`: gravity and time step of the model, the floor plane; returns the plane's id."""
    pb.resetSimulation(physicsClientId=client)
    pb.setGravity(*m.opt.gravity.tolist(), physicsClientId=client)
    pb.setTimeStep(float(m.opt.timestep), physicsClientId=client)
    floor = [g for g in range(m.ngeom) if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE and m.geom_bodyid[g] == 0]
    if len(floor) != 1 or (m.geom_quat[floor[0]] != [1, 0, 0, 0]).any():
        raise ModelError("model: the PyBullet backend needs one horizontal floor plane in the world body")
    plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client)
    return pb.createMultiBody(0, plane, basePosition=[0, 0, float(m.geom_pos[floor[0], 2])], physicsClientId=client)


def set_state(pb, client: int, body: int, bmap: BodyMap, qpos: np.ndarray, offset) -> None:
    """Put the multibody at MuJoCo state `qpos` (at rest), shifted by `offset` (x, y)."""
    if bmap.free_qpos >= 0:
        p = qpos[bmap.free_qpos:bmap.free_qpos + 7]
        pb.resetBasePositionAndOrientation(body, [p[0] + offset[0], p[1] + offset[1], p[2]], _xyzw(p[3:]),
                                           physicsClientId=client)
        pb.resetBaseVelocity(body, [0, 0, 0], [0, 0, 0], physicsClientId=client)
    for j, q in zip(bmap.joints, bmap.qpos):
        pb.resetJointState(body, j, float(qpos[q]), 0.0, physicsClientId=client)


def read_state(pb, client: int, body: int, bmap: BodyMap, qpos: np.ndarray, qvel: np.ndarray, offset) -> None:
    """MuJoCo's qpos and qvel of the multibody (in place): free joint [x, y, z, qw, qx, qy, qz] and [v_world,
    ω_body]; hinge and slide coordinates as they are."""
    if bmap.free_qpos >= 0:
        pos, orn = pb.getBasePositionAndOrientation(body, physicsClientId=client)
        lin, ang = pb.getBaseVelocity(body, physicsClientId=client)
        a, d = bmap.free_qpos, bmap.free_dof
        qpos[a:a + 3] = pos[0] - offset[0], pos[1] - offset[1], pos[2]
        qpos[a + 3:a + 7] = orn[3], orn[0], orn[1], orn[2]
        rot = np.asarray(pb.getMatrixFromQuaternion(orn), np.float64).reshape(3, 3)
        qvel[d:d + 3] = lin
        qvel[d + 3:d + 6] = rot.T @ np.asarray(ang)
    states = pb.getJointStates(body, bmap.joints, physicsClientId=client)
    for (pos, vel, _, _), q, v in zip(states, bmap.qpos, bmap.dof):
        qpos[q], qvel[v] = pos, vel


class PyBulletBackend:
    """`backend(params, points) -> RunOutput` on PyBullet, with the engine's controller and metric stages."""

    def __init__(self, model: mujoco.MjModel, qpos0: np.ndarray, spec: RunSpec):
        require()
        import pybullet as pb  # the optional `bench` extra: imported only when this backend is asked for

        self.pb, self.model, self.qpos0, self.spec = pb, model, qpos0, spec
        self.clients: list[int] = []

    def _clients(self, n: int) -> list[int]:
        while len(self.clients) < n:
            self.clients.append(self.pb.connect(self.pb.DIRECT))
        return self.clients[:n]

    def close(self) -> None:
        for c in self.clients:
            self.pb.disconnect(physicsClientId=c)
        self.clients = []

    def __del__(self):  # each world holds ≈ 29 MB: free them with the backend, not at exit
        try:
            self.close()
        except (AttributeError, TypeError):  # interpreter shutdown: the pybullet module may already be torn down
            return

    def __call__(self, params: RunParams, points: FlatGrid) -> RunOutput:
        batch = int(np.shape(params.k_passive)[0])
        turn = WORLD_SIZE * POOL
        outs = []
        drops = np.asarray(points.drop_height_m, np.float64)
        for lo in range(0, batch, turn):
            rows = slice(lo, min(batch, lo + turn))
            part = jax.tree_util.tree_map(lambda x, rows=rows: np.asarray(x)[rows], params)
            outs.append(self._run(part, drops[rows]))
        return jax.tree_util.tree_map(lambda *xs: np.concatenate(xs), *outs) if len(outs) > 1 else outs[0]

    def _run(self, params: RunParams, drop_height: np.ndarray) -> RunOutput:
        pb, m, spec = self.pb, self.model, self.spec
        lay = spec.layout
        batch = len(drop_height)
        col = lambda x: np.asarray(x, np.float64)[:, None]
        opts = ModelOptions(*(col(x) for x in params.options))
        k_p, q_ref = col(params.k_passive), col(params.q_spring)
        qpos = np.tile(self.qpos0.astype(np.float64), (batch, 1))
        qpos[:, lay.height_qpos] = drop_height
        qvel = np.zeros((batch, m.nv))
        kq, kd = np.array(lay.knee_qpos), np.array(lay.knee_dof)
        hq, hd = np.array(lay.hip_qpos), np.array(lay.hip_dof)
        worlds = self._build(params, opts, qpos, batch)
        f32 = lambda x: np.asarray(x, np.float32)
        ctrl, acc = _init(spec, f32(qpos))
        heights = np.empty((batch, spec.n_steps), np.float32)
        records = {k: np.empty((batch, spec.n_steps), np.float32) for k in spec.record}
        snaps = np.repeat(qpos[:, None, :], len(spec.snapshot_steps), axis=1).astype(np.float32)
        live = np.ones(batch, bool)
        grf = np.zeros(batch)
        new_q, new_v = qpos.copy(), qvel.copy()
        for i in range(spec.n_steps):
            q, qd = qpos[:, kq], qvel[:, kd]
            ctrl, motor, _ = _pre(params, ctrl, f32(q), f32(qd))
            knee = spring_torque(k_p, q_ref, opts.one_way, q, np) + np.asarray(motor.torque, np.float64)
            hip = hip_torques(opts, qpos[:, hq], qvel[:, hd], q, np)
            torque_ok = np.isfinite(knee).all(axis=1) & np.isfinite(hip).all(axis=1)
            grf[:] = 0.0
            forces = np.where(torque_ok[:, None], np.concatenate([knee, hip], axis=1), 0.0)  # knees, then hips
            for client, plane, rows, where in worlds:
                for r, body, bmap, offset, joints in rows:
                    if live[r]:
                        pb.setJointMotorControlArray(body, joints, pb.TORQUE_CONTROL,
                                                     forces=forces[r, :len(joints)].tolist(), physicsClientId=client)
                pb.stepSimulation(physicsClientId=client)
                for c in pb.getContactPoints(bodyA=plane, physicsClientId=client):
                    r = where.get(c[2])
                    if r is not None:
                        grf[r] += c[9]
                for r, body, bmap, offset, _ in rows:
                    if live[r]:
                        read_state(pb, client, body, bmap, new_q[r], new_v[r], offset)
            ok = (torque_ok & np.isfinite(new_q).all(axis=1) & np.isfinite(new_v).all(axis=1)
                  & (np.abs(new_v) < MAX_SPEED).all(axis=1))
            live &= ok
            qpos[live], qvel[live] = new_q[live], new_v[live]  # a diverged run stays frozen at its last finite state
            acc, h, rec = _post(spec, acc, f32(qpos), f32(qvel), f32(np.where(live, grf, 0.0)), motor, ok)
            heights[:, i] = np.asarray(h)
            for k in spec.record:
                records[k][:, i] = np.asarray(rec[k])
            for j, s in enumerate(spec.snapshot_steps):
                if s == i + 1:
                    snaps[:, j] = qpos
        return RunOutput(heights=heights, acc=jax.tree_util.tree_map(np.asarray, acc), records=records,
                         snapshots=snaps)

    def _build(self, params: RunParams, opts: ModelOptions, qpos: np.ndarray, batch: int) -> list:
        """Worlds of at most WORLD_SIZE robots, options applied: (client, plane, [(row, body, map, offset, torqued
        joints)], body -> row)."""
        pb, m, lay = self.pb, self.model, self.spec.layout
        worlds = []
        n_worlds = -(-batch // WORLD_SIZE)
        for w, client in enumerate(self._clients(n_worlds)):
            plane = new_world(pb, client, m)
            pb.changeDynamics(plane, -1, lateralFriction=1.0, restitution=1.0, physicsClientId=client)
            rows = []
            for k, r in enumerate(range(w * WORLD_SIZE, min(batch, (w + 1) * WORLD_SIZE))):
                offset = (SPACING_M * (k % 8), SPACING_M * (k // 8))
                mass_scale, damping_scale = float(opts.mass_scale[r, 0]), float(opts.damping_scale[r, 0])
                scaled = m if mass_scale == damping_scale == 1.0 else option_model(  # the model spreads
                    m, lay, np.nan, np.nan, np.nan, False, mass_scale, damping_scale)
                body, bmap = body_from_mjcf(pb, client, scaled, lay, offset)
                set_state(pb, client, body, bmap, qpos[r], offset)
                friction = float(m.pair_friction[lay.floor_pairs[0], 0]) if lay.floor_pairs else 1.0
                if not np.isnan(opts.floor_friction[r, 0]):
                    friction = float(opts.floor_friction[r, 0])
                e = 0.0 if np.isnan(opts.floor_restitution[r, 0]) else float(opts.floor_restitution[r, 0])
                for link in bmap.collides:  # PyBullet multiplies the two bodies' coefficients; the plane's are 1
                    pb.changeDynamics(body, link, lateralFriction=friction, restitution=e, physicsClientId=client)
                if not np.isnan(opts.knee_damping[r, 0]):
                    for j in bmap.knee_joints:
                        pb.changeDynamics(body, j, jointDamping=float(opts.knee_damping[r, 0]) * damping_scale,
                                          physicsClientId=client)
                if not opts.hip_kp[r, 0] > 0:
                    add_gears(pb, client, body, bmap)
                joints = bmap.knee_joints + (bmap.hip_joints if opts.hip_kp[r, 0] > 0 else ())  # the torqued ones
                rows.append((r, body, bmap, offset, joints))
            worlds.append((client, plane, rows, {body: r for r, body, *_ in rows}))
        return worlds
