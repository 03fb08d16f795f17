"""The MuJoCo C backend: a chunk of configurations of any robot on `mujoco.rollout` (threads, one physics step
for the whole batch per call), with the controller and metric stages of rollout.py (jitted on the CPU).

It returns the same `RunOutput` as the MJX rollout, so the summary, storage and verdicts are shared. The model
gets a converged Newton solver (no solver warm start is needed between `mujoco.rollout` calls) and a touch
sensor on every geom that touches the floor (their sum is the vertical ground reaction force, since the state
that `mujoco.rollout` returns has no constraint forces).
"""

from __future__ import annotations

import functools
import os

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from .grid import FlatGrid
from .rollout import MAX_SPEED, RunOutput, RunParams, RunSpec, initial_carry, knee_torques, observe
from .robots.base import Robot

ROLLOUT_CHUNK = 256  # configurations per thread task: the default split left one of two cores idle (measured)


def native_model(robot: Robot, path=None, timestep_s: float | None = None) -> mujoco.MjModel:
    """The robot's MJCF with a converged Newton solver and a touch sensor per floor-contact geom."""
    spec = mujoco.MjSpec.from_file(str(robot.mjcf_path(path)))
    plain = spec.compile()
    for name in robot.layout(plain).contact_geoms:
        geom = spec.geom(name)
        body = geom.parent
        size = [1.05 * s for s in geom.size]
        body.add_site(name=f"{name}_grf", type=geom.type, size=size, pos=geom.pos, quat=geom.quat)
        spec.add_sensor(name=f"{name}_grf", type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"{name}_grf")
    m = spec.compile()
    if timestep_s is not None:
        m.opt.timestep = timestep_s
    m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance = 100, 50, 1e-8  # MuJoCo's defaults: converged
    return m


class NativeBackend:
    """`backend(params, points) -> RunOutput` for RunParams with leaves of shape (batch,) and the same rows' host
    values (their float64 drop heights), on MuJoCo C."""

    def __init__(self, model: mujoco.MjModel, qpos0: np.ndarray, spec: RunSpec, nthread: int | None = None):
        self.model, self.spec = model, spec
        data = mujoco.MjData(model)
        data.qpos[:] = qpos0
        mujoco.mj_forward(model, data)
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state0 = np.empty(mujoco.mj_stateSize(model, self.state_spec))
        mujoco.mj_getState(model, data, self.state0, self.state_spec)
        self.nthread = nthread or os.cpu_count() or 1
        self.datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._pre = jax.jit(jax.vmap(knee_torques), donate_argnums=(1,))  # in place: the ring buffers
        self._post = jax.jit(jax.vmap(functools.partial(observe, spec)), donate_argnums=(0,))
        self._init = jax.jit(jax.vmap(functools.partial(initial_carry, spec)))

    def __call__(self, params: RunParams, points: FlatGrid) -> RunOutput:
        m, lay, spec = self.model, self.spec.layout, self.spec
        batch = int(np.shape(params.k_passive)[0])
        nq, nv = m.nq, m.nv
        kq, kd = np.array(lay.knee_qpos), np.array(lay.knee_dof)
        state = np.tile(self.state0, (batch, 1))  # state = [time, qpos, qvel, ...]
        state[:, 1 + lay.height_qpos] = points.drop_height_m
        qpos = lambda s: s[:, 1:1 + nq]
        k_p = np.asarray(params.k_passive, np.float64)[:, None]
        q_ref = np.asarray(params.control.q_ref, np.float64)[:, None]
        ctrl, acc = self._init(jnp.asarray(qpos(state), jnp.float32))
        out = np.empty((batch, 1, state.shape[1]))
        sens = np.empty((batch, 1, m.nsensordata))
        force = np.zeros((batch, 1, nv))
        heights = np.empty((batch, spec.n_steps), np.float32)
        records = {k: np.empty((batch, spec.n_steps), np.float32) for k in spec.record}
        snaps = np.repeat(qpos(state)[:, None, :], len(spec.snapshot_steps), axis=1).astype(np.float32)
        live = np.ones(batch, bool)
        models = [m] * batch
        f32 = lambda x: jnp.asarray(x, jnp.float32)
        with mj_rollout.Rollout(nthread=self.nthread) as pool:
            for i in range(spec.n_steps):
                q = qpos(state)[:, kq]
                ctrl, motor, _ = self._pre(params, ctrl, jnp.asarray(q, jnp.float32))
                # the spring in float64 from the float64 state (MuJoCo C's precision); the motor from the controller
                force[:, 0, kd] = -k_p * (q - q_ref) + np.asarray(motor.torque, np.float64)
                pool.rollout(models, self.datas, state, force, control_spec=mujoco.mjtState.mjSTATE_QFRC_APPLIED,
                             nstep=1, skip_checks=True, state=out, sensordata=sens, chunk_size=ROLLOUT_CHUNK)
                new = out[:, 0, :]
                ok = np.isfinite(new).all(axis=1) & (np.abs(new[:, 1 + nq:1 + nq + nv]) < MAX_SPEED).all(axis=1)
                live &= ok
                state[live] = new[live]  # a diverged run stays frozen at its last finite state
                grf = np.where(live, sens[:, 0, :].sum(axis=1), 0.0)
                acc, h, rec = self._post(acc, f32(qpos(state)), f32(state[:, 1 + nq:1 + nq + nv]), f32(grf), motor,
                                         jnp.asarray(ok))
                heights[:, i] = np.asarray(h)
                for k in spec.record:
                    records[k][:, i] = np.asarray(rec[k])
                for j, s in enumerate(spec.snapshot_steps):
                    if s == i + 1:
                        snaps[:, j] = qpos(state)
        return RunOutput(heights=heights, acc=jax.tree_util.tree_map(np.asarray, acc), records=records,
                         snapshots=snaps)
