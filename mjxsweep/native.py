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


def native_model(path=None, timestep_s: float | None = None) -> mujoco.MjModel:
    """The leg for the MuJoCo C backend: a converged Newton solver (so no solver warm start is needed between
    `mujoco.rollout` calls) and a touch sensor at the foot that reports the ground reaction force."""
    from .model import model_path

    spec = mujoco.MjSpec.from_file(str(path or model_path()))
    foot = spec.body("foot")
    foot.add_site(name="grf_site", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[1.05 * spec.geom("foot").size[0], 0, 0])
    spec.add_sensor(name="grf", type=mujoco.mjtSensor.mjSENS_TOUCH, objtype=mujoco.mjtObj.mjOBJ_SITE, objname="grf_site")
    m = spec.compile()
    if timestep_s is not None:
        m.opt.timestep = timestep_s
    m.opt.solver = mujoco.mjtSolver.mjSOL_NEWTON
    m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance = 100, 50, 1e-8  # MuJoCo's defaults: converged
    return m


ROLLOUT_CHUNK = 256  # configurations per thread task: the default split left one of two cores idle (measured)


class NativeBackend:
    """A chunk of configurations on MuJoCo C: one threaded `mujoco.rollout` call per physics step for the whole
    batch, the knee torques from the same JAX controller as the MJX backend (jitted on the CPU).

    Returns the same `RunOutput` (hip heights + accumulators) as `simulate_chunk`, so the metrics are shared.
    """

    def __init__(self, config, history_len: int, nthread: int | None = None):
        import os

        from .rollout import RunSpec

        self.model = native_model(config.model or None, config.timestep_s)
        self.layout = leg_layout(self.model)
        self.spec = RunSpec(layout=self.layout, n_steps=config.n_steps, history_len=history_len,
                            final_steps=max(1, int(round(config.final_window_s / config.timestep_s))),
                            dt=config.timestep_s)
        data = mujoco.MjData(self.model)
        data.qpos[:] = initial_qpos(self.model, self.layout, config.drop_height_m, math.radians(config.knee_rest_deg))
        mujoco.mj_forward(self.model, data)
        self.state_spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
        self.state0 = np.empty(mujoco.mj_stateSize(self.model, self.state_spec))
        mujoco.mj_getState(self.model, data, self.state0, self.state_spec)
        self.nthread = nthread or os.cpu_count() or 1
        self.datas = [mujoco.MjData(self.model) for _ in range(self.nthread)]

    def __call__(self, params):
        """params: LegParams with leaves of shape (batch,). Returns RunOutput with NumPy leaves."""
        import jax
        import jax.numpy as jnp
        from mujoco import rollout

        from .controller import controller_init, controller_step
        from .metrics import Accumulators
        from .rollout import MAX_SPEED, RunOutput

        m, lay, n_steps, dt = self.model, self.layout, self.spec.n_steps, self.spec.dt
        batch = int(np.shape(params.k_passive)[0])
        q_i, v_i = 1 + lay.knee_qpos, 1 + m.nq + lay.knee_dof  # state = [time, qpos, qvel, ...]
        h_i = 1 + lay.rail_qpos
        k_p = np.asarray(params.k_passive, np.float64)
        q_ref = np.asarray(params.control.q_ref, np.float64)
        step_ctrl = jax.jit(jax.vmap(controller_step, in_axes=(0, 0, 0)), donate_argnums=(1,))  # in-place ring buffer
        ctrl = jax.vmap(controller_init, in_axes=(None, 0))(self.spec.history_len, jnp.asarray(q_ref, jnp.float32))
        state = np.tile(self.state0, (batch, 1))
        out = np.empty((batch, 1, state.shape[1]))
        sens = np.empty((batch, 1, m.nsensordata))
        force = np.zeros((batch, 1, m.nv))
        heights = np.empty((batch, n_steps), np.float32)
        min_h = state[:, h_i].copy()
        peak_grf, peak_tau, sum_tau2, energy = (np.zeros(batch) for _ in range(4))
        n_sat, n_act = np.zeros(batch, np.int64), np.zeros(batch, np.int64)
        diverged = np.full(batch, -1, np.int64)
        models = [m] * batch
        with rollout.Rollout(nthread=self.nthread) as pool:
            for i in range(n_steps):
                q = state[:, q_i]
                ctrl, motor = step_ctrl(params.control, ctrl, jnp.asarray(q, jnp.float32))
                tau = np.asarray(motor.torque, np.float64)
                force[:, 0, lay.knee_dof] = -k_p * (q - q_ref) + tau
                pool.rollout(models, self.datas, state, force, control_spec=mujoco.mjtState.mjSTATE_QFRC_APPLIED,
                             nstep=1, skip_checks=True, state=out, sensordata=sens, chunk_size=ROLLOUT_CHUNK)
                new = out[:, 0, :]
                ok = np.isfinite(new).all(axis=1) & (np.abs(new[:, 1 + m.nq:1 + m.nq + m.nv]) < MAX_SPEED).all(axis=1)
                newly = ~ok & (diverged < 0)
                diverged[newly] = i + 1
                live = diverged < 0
                state[live] = new[live]  # a diverged run stays frozen at its last finite state
                heights[:, i] = state[:, h_i]
                np.minimum(min_h, state[:, h_i], out=min_h)
                np.maximum(peak_grf, np.where(live, sens[:, 0, 0], 0.0), out=peak_grf)
                np.maximum(peak_tau, np.abs(tau), out=peak_tau)
                sum_tau2 += tau * tau
                energy += np.abs(tau * state[:, v_i]) * dt
                n_sat += np.asarray(motor.saturated)
                n_act += np.asarray(motor.active)
        f32 = lambda x: np.asarray(x, np.float32)
        acc = Accumulators(min_height=f32(min_h), peak_grf=f32(peak_grf), peak_torque=f32(peak_tau),
                           sum_torque_sq=f32(sum_tau2), energy=f32(energy), n_saturated=n_sat.astype(np.int32),
                           n_active=n_act.astype(np.int32), diverged_step=diverged.astype(np.int32))
        return RunOutput(heights=heights, acc=acc)
