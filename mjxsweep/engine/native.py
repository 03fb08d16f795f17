"""The MuJoCo C backend: a chunk of configurations of any robot on `mujoco.rollout` (threads, one physics step
for the whole batch per call), with the controller and metric stages of rollout.py (jitted on the CPU).

It returns the same `RunOutput` as the MJX rollout, so the summary, storage and verdicts are shared. The model
gets a converged Newton solver (no solver warm start is needed between `mujoco.rollout` calls) and a touch
sensor on every geom that touches the floor (their sum is the vertical ground reaction force, since the state
that `mujoco.rollout` returns has no constraint forces).
"""

from __future__ import annotations

import copy
import os

import jax
import mujoco
import numpy as np
from mujoco import rollout as mj_rollout

from ..core.grid import FlatGrid
from .rollout import MAX_SPEED, ModelOptions, RunOutput, RunParams, RunSpec, hip_torques, initial_carry, knee_torques, \
    observe, restitution_ratio, spring_torque
from ..robots.base import Robot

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


def option_model(model: mujoco.MjModel, layout, knee_damping: float, floor_friction: float,
                 floor_restitution: float, hip_servo: bool, mass_scale: float = 1.0, damping_scale: float = 1.0
                 ) -> mujoco.MjModel:
    """A copy of `model` with one configuration's model options (NaN keeps the MJCF's value; rollout.with_options
    is the MJX twin). A hip servo disables the equalities (check_release ensures they are the hip couplings). The
    model spreads scale every body's mass and inertia and every joint's damping; the derived constants
    (mj_setConst's invweight0 and the like) stay the nominal model's, as in MJX."""
    m = copy.copy(model)
    kd, fp = list(layout.knee_dof), list(layout.floor_pairs)
    if not np.isnan(knee_damping):
        m.dof_damping[kd] = knee_damping
    if not np.isnan(floor_friction):
        m.pair_friction[fp, :2] = floor_friction
    if not np.isnan(floor_restitution):
        m.pair_solref[fp, 1] = restitution_ratio(np.float64(floor_restitution), np)
    if hip_servo:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EQUALITY
    if mass_scale != 1.0:
        m.body_mass[:] = m.body_mass * np.float32(mass_scale)  # float32 factors, as MJX multiplies them
        m.body_inertia[:] = m.body_inertia * np.float32(mass_scale)
    if damping_scale != 1.0:
        m.dof_damping[:] = m.dof_damping * np.float32(damping_scale)
    return m


# The controller and metric stages, batched; compiled once per spec and batch size in a process (not per backend)
_pre = jax.jit(jax.vmap(knee_torques), donate_argnums=(1,))  # in place: the ring buffers
_post = jax.jit(jax.vmap(observe, in_axes=(None, 0, 0, 0, 0, 0, 0)), static_argnums=(0,), donate_argnums=(1,))
_init = jax.jit(jax.vmap(initial_carry, in_axes=(None, 0)), static_argnums=(0,))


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

    def __call__(self, params: RunParams, points: FlatGrid) -> RunOutput:
        m, lay, spec = self.model, self.spec.layout, self.spec
        batch = int(np.shape(params.k_passive)[0])
        nq, nv = m.nq, m.nv
        kq, kd = np.array(lay.knee_qpos), np.array(lay.knee_dof)
        hq, hd = np.array(lay.hip_qpos), np.array(lay.hip_dof)
        state = np.tile(self.state0, (batch, 1))  # state = [time, qpos, qvel, ...]
        state[:, 1 + lay.height_qpos] = points.drop_height_m
        qpos = lambda s: s[:, 1:1 + nq]
        qvel = lambda s: s[:, 1 + nq:1 + nq + nv]
        col = lambda x: np.asarray(x, np.float64)[:, None]
        k_p, q_ref = col(params.k_passive), col(params.q_spring)
        opts = ModelOptions(*(col(x) for x in params.options))
        models = self._models(opts)
        hip_servo = bool((opts.hip_kp > 0).any())
        f32 = lambda x: np.asarray(x, np.float32)  # cast on the host; jit takes NumPy arrays (jnp.asarray dispatches)
        ctrl, acc = _init(spec, f32(qpos(state)))
        out = np.empty((batch, 1, state.shape[1]))
        sens = np.empty((batch, 1, m.nsensordata))
        force = np.zeros((batch, 1, nv))
        heights = np.empty((batch, spec.n_steps), np.float32)
        records = {k: np.empty((batch, spec.n_steps), np.float32) for k in spec.record}
        snaps = np.repeat(qpos(state)[:, None, :], len(spec.snapshot_steps), axis=1).astype(np.float32)
        live = np.ones(batch, bool)
        with mj_rollout.Rollout(nthread=self.nthread) as pool:
            for i in range(spec.n_steps):
                q, qd = qpos(state)[:, kq], qvel(state)[:, kd]
                ctrl, motor, _ = _pre(params, ctrl, f32(q), f32(qd))
                # the spring and the hip servo in float64 from the float64 state (MuJoCo C's precision); the motor
                # from the controller
                force[:, 0, kd] = spring_torque(k_p, q_ref, opts.one_way, q, np) + np.asarray(motor.torque, np.float64)
                if hip_servo:
                    force[:, 0, hd] = hip_torques(opts, qpos(state)[:, hq], qvel(state)[:, hd], q, np)
                pool.rollout(models, self.datas, state, force, control_spec=mujoco.mjtState.mjSTATE_QFRC_APPLIED,
                             nstep=1, skip_checks=True, state=out, sensordata=sens, chunk_size=ROLLOUT_CHUNK)
                new = out[:, 0, :]
                # a non-finite torque is a divergence even when MuJoCo C, finding a bad acceleration, resets the row's
                # state to the model's initial one (finite, and so not caught by the state check alone)
                ok = (np.isfinite(force[:, 0, :]).all(axis=1) & np.isfinite(new).all(axis=1)
                      & (np.abs(qvel(new)) < MAX_SPEED).all(axis=1))
                live &= ok
                state[live] = new[live]  # a diverged run stays frozen at its last finite state
                grf = np.where(live, sens[:, 0, :].sum(axis=1), 0.0)
                acc, h, rec = _post(spec, acc, f32(qpos(state)), f32(qvel(state)), f32(grf), motor, ok)
                heights[:, i] = np.asarray(h)
                for k in spec.record:
                    records[k][:, i] = np.asarray(rec[k])
                for j, s in enumerate(spec.snapshot_steps):
                    if s == i + 1:
                        snaps[:, j] = qpos(state)
        return RunOutput(heights=heights, acc=jax.tree_util.tree_map(np.asarray, acc), records=records,
                         snapshots=snaps)

    def _models(self, opts: ModelOptions) -> list[mujoco.MjModel]:
        """One MjModel per configuration: the shared one, or a copy per distinct set of model options."""
        keys = np.nan_to_num(np.concatenate([opts.knee_damping, opts.floor_friction, opts.floor_restitution,
                                             opts.hip_kp > 0, opts.mass_scale, opts.damping_scale], axis=1), nan=-1.0)
        made: dict[tuple, mujoco.MjModel] = {(-1.0, -1.0, -1.0, 0.0, 1.0, 1.0): self.model}  # every option the MJCF's
        out = []
        for row, key in enumerate(map(tuple, keys)):
            if key not in made:
                made[key] = option_model(self.model, self.spec.layout, float(opts.knee_damping[row, 0]),
                                         float(opts.floor_friction[row, 0]), float(opts.floor_restitution[row, 0]),
                                         bool(opts.hip_kp[row, 0] > 0), float(opts.mass_scale[row, 0]),
                                         float(opts.damping_scale[row, 0]))
            out.append(made[key])
        return out
