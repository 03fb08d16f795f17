"""ONE drop-landing run of any robot on MJX: `lax.scan` over physics steps, metrics reduced on the device.

`rollout` is written for a single configuration; the sweep adds the batch axis once with `jax.vmap`. Its
stages, `knee_torques` (controller) and `observe` (metrics), are shared with the MuJoCo C backend (native.py),
which only replaces the physics step.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from ._mjx import mjx
from ..core.controller import ControllerState, ControlParams, MotorOutput, controller_init, controller_step
from ..core.loop_noise import LoopNoise, NoisyState, noisy_init, noisy_step
from .fast_step import FastOptions, fast_step
from ..core.metrics import Accumulators, Criteria, accumulate, accumulators_init, reduce_init, reduce_step, status_of, \
    summarize
from ..robots.base import Layout, Robot

# A run is frozen (and flagged diverged) once a state is non-finite or a speed exceeds this (m/s or rad/s).
MAX_SPEED = 1e3
# The fields that carry a run from one step to the next (everything else mjx.step recomputes).
STATE_FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart", "qfrc_applied", "qfrc_constraint")


class ModelOptions(NamedTuple):
    """Per-configuration model options (config.MODEL_AXES; traced scalars). NaN = keep the MJCF's value."""

    one_way: jax.Array  # 1.0: the passive spring acts only while q > q_d (knee flexed beyond its rest angle)
    knee_damping: jax.Array  # Nms/rad of every knee joint
    floor_friction: jax.Array  # sliding friction of the floor contact pairs
    floor_restitution: jax.Array  # restitution e of the floor pairs (their solref damping ratio, restitution_ratio)
    hip_kp: jax.Array  # Nm/rad; 0: the hip equalities of the MJCF, > 0: they are off and a bounded PD servo holds
    # each hip at −knee/2
    hip_kd: jax.Array  # Nms/rad, the servo's velocity gain
    hip_limit: jax.Array  # Nm, the servo's torque bound
    mass_scale: jax.Array  # every body's mass and inertia times this (a model spread; applied when RunSpec.spreads)
    damping_scale: jax.Array  # every joint's damping times this (a model spread; applied when RunSpec.spreads)


class RunParams(NamedTuple):
    """Per-configuration parameters of one run (traced scalars; batched by vmap). Every knee shares them."""

    k_passive: jax.Array  # Nm/rad, λ·K_total, the undelayed spring
    control: ControlParams  # the delayed active law
    drop_height: jax.Array  # m, the height signal at release
    options: ModelOptions  # the model options
    noise: LoopNoise  # the stochastic loop (used only when RunSpec.candidates > 0)
    q_spring: jax.Array  # rad, the passive spring's rest angle (the controller's q_ref but for a q_d spread)


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Static settings of a run: the robot, shapes and step counts. Changing one recompiles."""

    robot: Robot
    layout: Layout
    n_steps: int
    history_len: int
    final_steps: int
    dt: float
    record: tuple[str, ...] = ()  # robot signals returned per step besides the height (e.g. the cases' pitch)
    snapshot_steps: tuple[int, ...] = ()  # return qpos after this many physics steps
    unroll: int = 1  # physics steps per scan iteration (a GPU launch-overhead knob)
    fast: FastOptions | None = FastOptions()  # fast_step substitutions (None: plain MJX)
    candidates: int = 0  # > 0: the stochastic loop (loop_noise), with this many samples that can arrive per step
    spreads: bool = False  # apply ModelOptions' mass and damping scales (a model spread is on)


class RunOutput(NamedTuple):
    heights: jax.Array  # (n_steps,) height at t_j = (j+1)·dt (m)
    acc: Accumulators  # running reductions over the run
    records: dict[str, jax.Array]  # signal -> (n_steps,), the spec's `record`
    snapshots: jax.Array  # (len(snapshot_steps), nq) qpos


def restitution_ratio(e, xp=jnp):
    """The damping ratio ζ of a linear spring-damper contact whose rebound speed is e times its impact speed,
    e = exp(−πζ/√(1 − ζ²)); e = 0 -> 1 (critically damped: MuJoCo's default contact)."""
    log_e = xp.log(xp.maximum(e, 1e-12))
    return xp.where(e > 0, -log_e / xp.sqrt(np.pi ** 2 + log_e ** 2), 1.0)


def spring_torque(k_passive, q_ref, one_way, q, xp=jnp):
    """The undelayed passive spring −k (q − q_d): two-way, or one-way (zero while q < q_d); NumPy or JAX."""
    acts = xp.where((one_way > 0) & (q < q_ref), 0.0, 1.0)
    return -k_passive * (q - q_ref) * acts


def hip_torques(opts: ModelOptions, q_hip, qd_hip, q_knee, xp=jnp):
    """The hip servo: clip(kp (−q_knee/2 − q_hip) − kd q̇_hip, ±limit) where hip_kp > 0, else 0; NumPy or JAX."""
    tau = opts.hip_kp * (-0.5 * q_knee - q_hip) - opts.hip_kd * qd_hip
    return xp.where(opts.hip_kp > 0, xp.clip(tau, -opts.hip_limit, opts.hip_limit), 0.0)


def knee_torques(params: RunParams, ctrl: ControllerState | NoisyState, q: jax.Array, qd: jax.Array
                 ) -> tuple[ControllerState | NoisyState, MotorOutput, jax.Array]:
    """Controller stage for the K knee angles `q` and velocities `qd` (K,): the per-knee controller states, the
    motor output and the total knee torque (spring + motor) to apply this step."""
    if isinstance(ctrl, NoisyState):  # the stochastic loop: one encoder (sensor noise) per knee, one bus
        channels = jnp.arange(q.shape[0], dtype=jnp.int32)
        ctrl, motor = jax.vmap(noisy_step, in_axes=(None, None, 0, 0, 0, 0))(params.control, params.noise, ctrl, q,
                                                                             qd, channels)
    else:
        ctrl, motor = jax.vmap(controller_step, in_axes=(None, 0, 0, 0))(params.control, ctrl, q, qd)
    spring = spring_torque(params.k_passive, params.q_spring, params.options.one_way, q)
    return ctrl, motor, spring + motor.torque


def with_options(model: mjx.Model, data: mjx.Data, opts: ModelOptions, layout: Layout, spreads: bool = False
                 ) -> tuple[mjx.Model, mjx.Data]:
    """The model and release state with a configuration's options set (a NaN option keeps the MJCF's value), and
    with `spreads` its mass and damping scales (the derived constants, such as the constraints' invweight0, stay
    the nominal model's, as in native.option_model)."""
    keep = lambda option, new, old: jnp.where(jnp.isnan(option), old, new)
    kd, fp = np.array(layout.knee_dof), np.array(layout.floor_pairs, int)
    damping = model.dof_damping.at[kd].set(keep(opts.knee_damping, opts.knee_damping, model.dof_damping[kd]))
    friction = model.pair_friction.at[fp, :2].set(keep(opts.floor_friction, opts.floor_friction,
                                                       model.pair_friction[fp, :2]))
    solref = model.pair_solref.at[fp, 1].set(keep(opts.floor_restitution, restitution_ratio(opts.floor_restitution),
                                                  model.pair_solref[fp, 1]))
    model = model.replace(dof_damping=damping, pair_friction=friction, pair_solref=solref)
    if spreads:
        model = model.replace(body_mass=model.body_mass * opts.mass_scale,
                              body_inertia=model.body_inertia * opts.mass_scale,
                              dof_damping=model.dof_damping * opts.damping_scale)
    eq = np.array(layout.hip_equalities, int)
    data = data.replace(eq_active=data.eq_active.at[eq].set(data.eq_active[eq] & (opts.hip_kp <= 0)))
    return model, data


def initial_carry(spec: RunSpec, qpos0: jax.Array) -> tuple[ControllerState, Accumulators]:
    """Controller and accumulator state at release (qpos0 (nq,))."""
    lay, robot = spec.layout, spec.robot
    init = (lambda q: noisy_init(spec.history_len, q, spec.candidates)) if spec.candidates else \
        (lambda q: controller_init(spec.history_len, q))
    ctrl = jax.vmap(init)(qpos0[np.array(lay.knee_qpos)])
    sig = robot.signals(lay, qpos0)
    extra = {t.metric: reduce_init(t.reduce, t.window, sig[t.signal]) for t in robot.tracked}
    return ctrl, accumulators_init(qpos0[lay.height_qpos], lay.n_knees, extra)


def observe(spec: RunSpec, acc: Accumulators, qpos: jax.Array, qvel: jax.Array, grf: jax.Array, motor: MotorOutput,
            ok: jax.Array) -> tuple[Accumulators, jax.Array, dict[str, jax.Array]]:
    """Metrics stage of one step from the (frozen) state: accumulators, the height and the recorded signals."""
    lay, robot = spec.layout, spec.robot
    sig = robot.signals(lay, qpos)
    in_final = acc.step >= spec.n_steps - spec.final_steps  # acc.step: 0-based index of the step just taken
    extra = {t.metric: (reduce_step(t.reduce, acc.extra[t.metric], sig[t.signal]) if t.window == "run" else
                        jnp.where(in_final, reduce_step(t.reduce, acc.extra[t.metric], sig[t.signal]),
                                  acc.extra[t.metric])) for t in robot.tracked}
    height = qpos[lay.height_qpos]
    acc = accumulate(acc, height=height, grf=grf, torque=motor.torque, knee_vel=qvel[np.array(lay.knee_dof)],
                     active=motor.active, saturated=motor.saturated, ok=ok, extra=extra, dt=spec.dt)
    return acc, height, {k: sig[k] for k in spec.record}


def physics_step(model: mjx.Model, data: mjx.Data, spec: RunSpec) -> mjx.Data:
    """One MJX step with the spec's fast_step substitutions baked into the trace."""
    fast = spec.fast and dataclasses.replace(spec.fast, solver_iterations=spec.fast.solver_iterations
                                             or int(model.opt.iterations))
    with fast_step(fast):
        return mjx.step(model, data)


def rollout(model: mjx.Model, data0: mjx.Data, params: RunParams, spec: RunSpec) -> RunOutput:
    """Drop the robot from `data0` (its height signal replaced by `params.drop_height`) for spec.n_steps steps."""
    lay = spec.layout
    kq, kd = np.array(lay.knee_qpos), np.array(lay.knee_dof)
    hq, hd = np.array(lay.hip_qpos), np.array(lay.hip_dof)
    data0 = data0.replace(qpos=data0.qpos.at[lay.height_qpos].set(params.drop_height))
    model, data0 = with_options(model, data0, params.options, lay, spec.spreads)

    f32 = lambda x: x.astype(jnp.float32)  # the controller and metric stages are float32 (as on MuJoCo C); the
    # physics is in JAX's default float type (float64 under jax_enable_x64: a precision check of MJX itself)

    def step(carry, _):
        data, ctrl, acc, snaps = carry
        with jax.named_scope("controller"):
            ctrl, motor, tau = knee_torques(params, ctrl, f32(data.qpos[kq]), f32(data.qvel[kd]))
            tau_hip = hip_torques(params.options, data.qpos[hq], data.qvel[hd], data.qpos[kq])
            applied = data.qfrc_applied.at[kd].set(tau).at[hd].set(tau_hip)
        with jax.named_scope("physics"):
            stepped = physics_step(model, data.replace(qfrc_applied=applied), spec)
            # under x64 MJX's step returns some contact fields as int64 where the carry has int32; else a no-op
            stepped = jax.tree_util.tree_map(lambda new, old: new.astype(old.dtype), stepped, data)
        ok = (jnp.all(jnp.isfinite(stepped.qpos)) & jnp.all(jnp.isfinite(stepped.qvel))
              & jnp.all(jnp.abs(stepped.qvel) < MAX_SPEED))
        # Freeze a diverged run at its last finite state, so NaNs never reach its metrics or the solver. Only the
        # state is selected (the next step recomputes everything else from it): far less memory traffic per step.
        frozen = (acc.diverged_step >= 0) | ~ok
        data = stepped.replace(**{f: jnp.where(frozen, getattr(data, f), getattr(stepped, f)) for f in STATE_FIELDS})
        with jax.named_scope("metrics"):
            acc, height, rec = observe(spec, acc, f32(data.qpos), f32(data.qvel),
                                       f32(data.qfrc_constraint[lay.height_dof]), motor, ok)
        snaps = jnp.stack([jnp.where(acc.step == s, f32(data.qpos), snaps[k])
                           for k, s in enumerate(spec.snapshot_steps)]) if spec.snapshot_steps else snaps
        return (data, ctrl, acc, snaps), (height, rec)

    ctrl0, acc0 = initial_carry(spec, f32(data0.qpos))
    snaps0 = jnp.broadcast_to(f32(data0.qpos), (len(spec.snapshot_steps), data0.qpos.shape[0]))
    (_, _, acc, snaps), (heights, records) = jax.lax.scan(step, (data0, ctrl0, acc0, snaps0), None,
                                                          length=spec.n_steps, unroll=spec.unroll)
    return RunOutput(heights=heights, acc=acc, records=records, snapshots=snaps)


def run_metrics(out: RunOutput, criteria: Criteria, spec: RunSpec) -> dict[str, jax.Array]:
    """Every metric of one run (metrics.METRICS and the robot's extras) against the verdict criteria."""
    lay, robot = spec.layout, spec.robot
    metrics, failed = summarize(out.heights, out.acc, criteria, dt=spec.dt, final_steps=spec.final_steps,
                                leg_length=lay.leg_length_m, foot_radius=lay.foot_radius_m)
    metrics |= out.acc.extra
    flags = robot.failures(lay, metrics, criteria.thresholds)
    metrics |= flags
    failed |= {rule.status: flags[rule.metric] for rule in robot.failure_rules}
    status = status_of(failed)
    return metrics | {"status": status, "viable": status == 0}
