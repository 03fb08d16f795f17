"""Landing metrics reduced on the device: running accumulators inside the scan, then a per-run summary.

Pure JAX on arrays; knows nothing of MuJoCo, so it is tested on synthetic signals and serves any model.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp


class Status(enum.IntEnum):
    """Outcome of one configuration; the highest applicable code wins (diverged > fell > not settled)."""

    OK = 0
    NOT_SETTLED = 1  # settling time above the limit
    FELL = 2  # final hip height below the limit
    DIVERGED = 3  # NaN/inf or an exploding state; the run was frozen at that step


STATUS_TABLE = {s.value: s.name.lower() for s in Status}

# name -> (units, description), in the order they are written to files
METRICS = {
    "settling_time_s": ("s", "time from release until the hip height stays within the settling band (inf: never)"),
    "final_height_m": ("m", "mean hip height over the final window"),
    "min_height_m": ("m", "lowest hip height"),
    "peak_compression": ("1", "1 - (lowest hip height - foot radius) / straight leg length"),
    "peak_grf_n": ("N", "peak vertical ground reaction force"),
    "peak_motor_torque_nm": ("Nm", "peak |motor torque| applied (after the bound)"),
    "rms_motor_torque_nm": ("Nm", "RMS motor torque over the whole run"),
    "motor_energy_j": ("J", "integral of |motor torque * knee velocity| dt"),
    "saturation_fraction": ("1", "share of motor-on steps whose command exceeded the torque bound"),
    "diverged_at_s": ("s", "time at which the run diverged and was frozen (nan: never)"),
    "status": ("1", "0 ok, 1 not settled, 2 fell, 3 diverged"),
    "viable": ("1", "settled within max_settling_s and final height >= min_final_height_m"),
}


class Criteria(NamedTuple):
    """Thresholds of the verdict (traced scalars, so changing them does not recompile)."""

    band_m: jax.Array  # half-width of the settling band (m)
    max_settling_s: jax.Array
    min_final_height_m: jax.Array


class Accumulators(NamedTuple):
    """Running reductions over the physics steps of one run."""

    min_height: jax.Array
    peak_grf: jax.Array
    peak_torque: jax.Array
    sum_torque_sq: jax.Array
    energy: jax.Array
    n_saturated: jax.Array
    n_active: jax.Array
    diverged_step: jax.Array  # int32, −1 while finite


def accumulators_init(height0: jax.Array) -> Accumulators:
    z = jnp.zeros((), jnp.float32)
    return Accumulators(min_height=jnp.asarray(height0, jnp.float32), peak_grf=z, peak_torque=z, sum_torque_sq=z,
                        energy=z, n_saturated=jnp.zeros((), jnp.int32), n_active=jnp.zeros((), jnp.int32),
                        diverged_step=jnp.full((), -1, jnp.int32))


def accumulate(acc: Accumulators, *, height, grf, torque, knee_vel, active, saturated, dt: float) -> Accumulators:
    """Fold one physics step into the accumulators (all arguments scalars for one run)."""
    return Accumulators(
        min_height=jnp.minimum(acc.min_height, height),
        peak_grf=jnp.maximum(acc.peak_grf, grf),
        peak_torque=jnp.maximum(acc.peak_torque, jnp.abs(torque)),
        sum_torque_sq=acc.sum_torque_sq + torque * torque,
        energy=acc.energy + jnp.abs(torque * knee_vel) * dt,
        n_saturated=acc.n_saturated + saturated.astype(jnp.int32),
        n_active=acc.n_active + active.astype(jnp.int32),
        diverged_step=acc.diverged_step,
    )


def settling_time(heights: jax.Array, center: jax.Array, band: jax.Array, dt: float) -> jax.Array:
    """Time (s) from release at which `heights` (N,), sampled at t_j = (j+1)·dt, enters center ± band for good.

    0 if it never leaves the band; inf if it is outside at the last sample.
    """
    n = heights.shape[0]
    outside = jnp.abs(heights - center) > band
    last_out = jnp.max(jnp.where(outside, jnp.arange(n), -1))
    return jnp.where(last_out == n - 1, jnp.inf, (last_out + 2).astype(jnp.float32) * dt)


def summarize(heights: jax.Array, acc: Accumulators, criteria: Criteria, *, dt: float, final_steps: int,
              leg_length: float, foot_radius: float) -> dict[str, jax.Array]:
    """All metrics of one run from its hip heights (N,) and accumulators; keys as in METRICS."""
    n = heights.shape[0]
    final = jnp.mean(heights[n - final_steps:])
    settle = settling_time(heights, final, criteria.band_m, dt)
    diverged = acc.diverged_step >= 0
    fell = final < criteria.min_final_height_m
    unsettled = settle > criteria.max_settling_s
    status = jnp.where(diverged, Status.DIVERGED, jnp.where(fell, Status.FELL, jnp.where(unsettled, Status.NOT_SETTLED, Status.OK)))
    nan = jnp.float32(jnp.nan)
    return {
        "settling_time_s": jnp.where(diverged, nan, settle),
        "final_height_m": jnp.where(diverged, nan, final),
        "min_height_m": acc.min_height,
        "peak_compression": 1.0 - (acc.min_height - foot_radius) / leg_length,
        "peak_grf_n": acc.peak_grf,
        "peak_motor_torque_nm": acc.peak_torque,
        "rms_motor_torque_nm": jnp.sqrt(acc.sum_torque_sq / n),
        "motor_energy_j": acc.energy,
        "saturation_fraction": acc.n_saturated / jnp.maximum(acc.n_active, 1),
        "diverged_at_s": jnp.where(diverged, acc.diverged_step.astype(jnp.float32) * dt, nan),
        "status": status.astype(jnp.int8),
        "viable": status == Status.OK,
    }
