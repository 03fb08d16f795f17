"""The delayed, sampled, duty-cycled active knee law. Pure JAX on arrays; knows nothing of MuJoCo.

The law is a PD on the sampled knee state, `−K_a (q_fb − q_d) − D_a q̇_fb` (D_a = 0: the paper's virtual spring),
bounded to ±torque_limit; q_fb and q̇_fb are the same sample, delayed and held alike.

Timing rule, in whole physics steps i (t_i = i·dt): the knee angle is sampled at steps k·P (P = control
period); the command from sample k acts on steps [k·P + D, k·P + D + A) with D the delay and
A = max(min_on, duty·P) ≤ P the motor window; the torque is zero elsewhere (also before the first command
arrives). Since A ≤ P, at most one command is active at a time: at step i it is the one from the latest
sample whose delayed window has opened, k·P = (i − D) − ((i − D) mod P).
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp


class ControlParams(NamedTuple):
    """Per-configuration controller parameters (all traced; scalars for one configuration)."""

    k_active: jax.Array  # Nm/rad, active_gain·(1 − λ)·K_total
    d_active: jax.Array  # Nms/rad, (1 − λ)·active_kd (0: a pure virtual spring)
    q_ref: jax.Array  # rad, rest angle of the virtual spring
    delay_steps: jax.Array  # int32 D
    period_steps: jax.Array  # int32 P ≥ 1
    on_steps: jax.Array  # int32 A, 1 ≤ A ≤ P
    torque_limit: jax.Array  # Nm, |τ_motor| bound


class ControllerState(NamedTuple):
    history: jax.Array  # (history_len,) knee angle of every physics step, a ring buffer indexed by step
    vel_history: jax.Array  # (history_len,) knee velocity of every physics step, the same ring
    step: jax.Array  # int32, index of the current physics step


class MotorOutput(NamedTuple):
    torque: jax.Array  # Nm applied this step (bounded, zero outside the windows)
    active: jax.Array  # bool, a command window is open
    saturated: jax.Array  # bool, the command exceeded the torque bound


def controller_init(history_len: int, q0: jax.Array) -> ControllerState:
    """State at release (at rest). `history_len` (static) must exceed max delay + max period in steps."""
    dtype = jnp.result_type(q0, jnp.float32)
    return ControllerState(history=jnp.full((history_len,), q0, dtype=dtype),
                           vel_history=jnp.zeros((history_len,), dtype), step=jnp.zeros((), jnp.int32))


def controller_step(params: ControlParams, state: ControllerState, q: jax.Array, qd: jax.Array
                    ) -> tuple[ControllerState, MotorOutput]:
    """Record this step's knee angle `q` (rad) and velocity `qd` (rad/s); return the motor torque for the step
    [t_i, t_i + dt)."""
    i = state.step
    n = state.history.shape[0]
    history = state.history.at[i % n].set(q)
    vel_history = state.vel_history.at[i % n].set(qd)
    since_arrival = i - params.delay_steps
    phase = jnp.remainder(since_arrival, params.period_steps)
    active = (since_arrival >= 0) & (phase < params.on_steps)
    sample_step = since_arrival - phase  # step of the sample whose command is due now
    slot = jnp.remainder(sample_step, n)
    command = -params.k_active * (history[slot] - params.q_ref) - params.d_active * vel_history[slot]
    bounded = jnp.clip(command, -params.torque_limit, params.torque_limit)
    torque = jnp.where(active, bounded, 0.0)
    saturated = active & (jnp.abs(command) > params.torque_limit)
    return ControllerState(history=history, vel_history=vel_history, step=i + 1), MotorOutput(torque=torque, active=active, saturated=saturated)
