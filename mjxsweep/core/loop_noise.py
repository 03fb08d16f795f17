"""The delayed active knee law with a stochastic loop: per-sample delay jitter, sensor noise and quantisation, and
lost commands. Pure JAX on arrays; knows nothing of MuJoCo. With every effect off it is `controller.py`'s law.

Every random number of sample k comes from `draws(noise, k)`: the cell's key folded with k, so a sample's draws
depend on the cell's key and the sample index only, not on the batch, the chunking, the backend or the step at
which they are asked for.

Timing rule, in whole physics steps (the deterministic rule of controller.py with a delay of its own per sample):
- Sample k is taken at step k·P. Its delay is D_k = max(0, D + j_k), with j_k the jitter: uniform on the integers
  −J .. J, or round(σ·N(0, 1)) truncated to ±J. It arrives at step a_k = k·P + D_k.
- The measured angle is q(k·P) + σ_q·N(0, 1), rounded to the encoder resolution when one is given. The velocity is
  the sampled q̇(k·P), exact.
- Its command is lost with probability p_loss.
- Overlapping commands: the newest sample wins. At step i the motor follows the newest sample (largest k) that has
  arrived. A sample that arrives after a newer one, or in the same step as a newer one, is stale and never acts.
  The torque is on while i < a_k + A for that newest sample k.
- If that sample's command was lost, the motor holds the last command it was given (that of the newest sample
  delivered before) for that window; before any command is delivered, it is zero.

The state tracks the newest arrived sample and the newest delivered command, so it needs only the ring buffers
of controller.py, longer by the jitter bound.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp

from .controller import ControlParams, MotorOutput


class LoopNoise(NamedTuple):
    """Per-configuration stochastic loop effects (traced; scalars for one configuration)."""

    key: jax.Array  # uint32 (2,): the cell's key (jax.random.key_data of a threefry key)
    jitter_steps: jax.Array  # float: the uniform half-width J, or the normal σ, in physics steps
    jitter_normal: jax.Array  # bool: normal (σ = jitter_steps, truncated to ±jitter_max) instead of uniform
    jitter_max: jax.Array  # int32: the truncation bound J in steps (uniform: its half-width)
    noise_rad: jax.Array  # σ of the Gaussian noise on the sampled knee angle
    resolution_rad: jax.Array  # encoder resolution; 0: none
    loss: jax.Array  # probability that a sample's command is lost


class NoisyState(NamedTuple):
    history: jax.Array  # (n,) knee angle of every physics step, a ring buffer indexed by step
    vel_history: jax.Array  # (n,) knee velocity, the same ring
    step: jax.Array  # int32, the current physics step
    newest_k: jax.Array  # int32, the newest sample that has arrived (−1: none)
    newest_arrival: jax.Array  # int32, its arrival step
    held_k: jax.Array  # int32, the newest sample whose command was delivered (−1: none)
    held_command: jax.Array  # its unbounded command (Nm)
    offsets: jax.Array  # (C,) int32 0 .. C − 1: the samples that can arrive at one step (its shape is static)


def quiet(batch_shape=()) -> LoopNoise:
    """Every effect off (the deterministic law), with key 0."""
    z = jnp.zeros(batch_shape, jnp.float32)
    return LoopNoise(key=jnp.zeros((*batch_shape, 2), jnp.uint32), jitter_steps=z, jitter_normal=z > 0,
                     jitter_max=jnp.zeros(batch_shape, jnp.int32), noise_rad=z, resolution_rad=z, loss=z)


def cell_key(seed: int, cell: int) -> jax.Array:
    """The key of one cell: the sweep's seed folded with the cell's index (uint32 (2,))."""
    return jax.random.key_data(jax.random.fold_in(jax.random.key(seed, impl="threefry2x32"), cell))


def drop_keys(seed: int, cell: jax.Array, sample: jax.Array) -> tuple[jax.Array, jax.Array]:
    """The two keys of one drop (uint32 (2,) each): its loop's (every sample k's draws) and its model's (the spreads),
    from the seed, the cell's hash and the drop's sample index, nothing else."""
    key = jax.random.fold_in(jax.random.wrap_key_data(cell_key(seed, cell), impl="threefry2x32"), sample)
    loop, model = jax.random.split(key)
    return jax.random.key_data(loop), jax.random.key_data(model)


N_SPREADS = 4  # the model spreads' draws, in this order: mass, K_total, q_d, damping


def spread_draws(model_key: jax.Array) -> jax.Array:
    """A drop's standard normal draws of its model spreads, truncated to ±3 (N_SPREADS,): the relative change of
    each is its σ times its draw."""
    return jax.random.truncated_normal(jax.random.wrap_key_data(model_key, impl="threefry2x32"), -3.0, 3.0,
                                       (N_SPREADS,), jnp.float32)


def _keys(noise: LoopNoise, k: jax.Array) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Sample k's three keys: its jitter's, its angle noise's (before the channel) and its loss's."""
    key = jax.random.fold_in(jax.random.wrap_key_data(noise.key, impl="threefry2x32"), k)
    return tuple(jax.random.split(key, 3))


def _jitter(noise: LoopNoise, kj: jax.Array) -> jax.Array:
    j_max = noise.jitter_max
    uniform = jnp.floor(jax.random.uniform(kj) * (2 * j_max + 1)).astype(jnp.int32) - j_max
    normal = jnp.clip(jnp.round(noise.jitter_steps * jax.random.normal(kj)), -j_max, j_max).astype(jnp.int32)
    return jnp.where(noise.jitter_normal, normal, jnp.minimum(uniform, j_max))


def draws(noise: LoopNoise, k: jax.Array, channel: jax.Array | int = 0) -> tuple[jax.Array, jax.Array, jax.Array]:
    """Sample k's jitter (int32 steps), angle noise (rad) and whether its command is lost, from its own key. The
    jitter and the loss belong to the sample (one bus for every knee); the noise to its `channel` (one encoder per
    knee)."""
    kj, kn, kl = _keys(noise, k)
    noise_q = noise.noise_rad * jax.random.normal(jax.random.fold_in(kn, channel))
    return _jitter(noise, kj), noise_q, jax.random.uniform(kl) < noise.loss


def noisy_init(history_len: int, q0: jax.Array, candidates: int) -> NoisyState:
    """State at release (at rest). `history_len` (static) must exceed max delay + jitter bound + max period;
    `candidates` (static): how many samples can arrive at one step, at least 2·J // P + 2 for every row."""
    dtype = jnp.result_type(q0, jnp.float32)
    none = jnp.int32(-1)
    return NoisyState(history=jnp.full((history_len,), q0, dtype), vel_history=jnp.zeros((history_len,), dtype),
                      step=jnp.zeros((), jnp.int32), newest_k=none, newest_arrival=none, held_k=none,
                      held_command=jnp.zeros((), dtype), offsets=jnp.arange(candidates, dtype=jnp.int32))


def noisy_step(params: ControlParams, noise: LoopNoise, state: NoisyState, q: jax.Array, qd: jax.Array,
               channel: jax.Array | int = 0) -> tuple[NoisyState, MotorOutput]:
    """Record this step's knee angle and velocity; return the motor torque for the step [t_i, t_i + dt). `channel`:
    the knee's encoder (its own sensor noise)."""
    i = state.step
    n = state.history.shape[0]
    history = state.history.at[i % n].set(q)
    vel_history = state.vel_history.at[i % n].set(qd)
    d, p = params.delay_steps, params.period_steps
    # samples that can arrive now have k·P in [i − D − J, i − D + J]: the newest first
    k_hi = jnp.floor_divide(i - jnp.maximum(d - noise.jitter_max, 0), p)
    ks = k_hi - state.offsets
    # only the jitter of every candidate is needed (for its arrival); the noise and loss of the one that takes over
    arrival = ks * p + jnp.maximum(d + jax.vmap(lambda k: _jitter(noise, _keys(noise, k)[0]))(ks), 0)
    arrives = (ks >= 0) & (arrival == i)
    # the newest of the samples arriving now, if newer than the newest so far; every other one is stale
    k = ks[jnp.argmax(arrives)]  # ks descend: the first arriving one is the newest
    newer = arrives.any() & (k > state.newest_k)
    _, noise_q, lost = draws(noise, k, channel)
    slot = jnp.remainder(k * p, n)
    measured = history[slot] + noise_q
    step_q = jnp.where(noise.resolution_rad > 0, noise.resolution_rad, 1.0)
    measured = jnp.where(noise.resolution_rad > 0, jnp.round(measured / step_q) * step_q, measured)
    command = -params.k_active * (measured - params.q_ref) - params.d_active * vel_history[slot]
    newest_k = jnp.where(newer, k, state.newest_k)
    newest_arrival = jnp.where(newer, i, state.newest_arrival)
    deliver = newer & ~lost
    held_k = jnp.where(deliver, k, state.held_k)
    held_command = jnp.where(deliver, command, state.held_command)
    active = (newest_k >= 0) & (held_k >= 0) & (i < newest_arrival + params.on_steps)
    bounded = jnp.clip(held_command, -params.torque_limit, params.torque_limit)
    torque = jnp.where(active, bounded, 0.0)
    saturated = active & (jnp.abs(held_command) > params.torque_limit)
    new = NoisyState(history=history, vel_history=vel_history, step=i + 1, newest_k=newest_k,
                     newest_arrival=newest_arrival, held_k=held_k, held_command=held_command, offsets=state.offsets)
    return new, MotorOutput(torque=torque, active=active, saturated=saturated)
