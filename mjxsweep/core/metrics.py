"""Landing metrics reduced on the device: running accumulators inside the scan, then a per-run summary.

Pure JAX on arrays; knows nothing of MuJoCo, so it is tested on synthetic signals and serves every robot: the
motor accumulators have one entry per knee, and a robot's extra reductions (`Tracked`) ride in `extra`.
"""

from __future__ import annotations

import enum
from typing import NamedTuple

import jax
import jax.numpy as jnp


class Status(enum.IntEnum):
    """Outcome of one configuration. When several apply, the first in PRECEDENCE wins."""

    OK = 0
    NOT_SETTLED = 1  # settling time above the limit
    FELL = 2  # final height below the limit
    DIVERGED = 3  # NaN/inf or an exploding state; the run was frozen at that step
    BASE_CONTACT = 4  # robots with a base: it touched the floor at some time
    TIPPED = 5  # robots with a base: |pitch| or |roll| over the final window above the limit
    KNEE_AT_LIMIT = 6  # a knee within the margin of its range limit over the final window (a folded leg)
    DEFLECTED = 7  # robots with a deflection rule: a knee flexed too far, or the base too low, at some time


PRECEDENCE = (Status.DIVERGED, Status.BASE_CONTACT, Status.FELL, Status.TIPPED, Status.KNEE_AT_LIMIT,
              Status.DEFLECTED, Status.NOT_SETTLED)
STATUS_TABLE = {s.value: s.name.lower() for s in Status}

# name -> (units, description), in the order they are written to files; a robot's extras follow these
METRICS = {
    "settling_time_s": ("s", "time from release until the height stays within the settling band (inf: never)"),
    "final_height_m": ("m", "mean height (leg: hip; quadruped: base) over the final window"),
    "min_height_m": ("m", "lowest height"),
    "peak_compression": ("1", "1 - (lowest height - foot radius) / straight leg length"),
    "peak_grf_n": ("N",
                   "peak vertical ground reaction force (the constraint force on the height coordinate)"),
    "peak_motor_torque_nm": ("Nm", "peak |motor torque| applied at any knee (after the bound)"),
    "rms_motor_torque_nm": ("Nm", "RMS motor torque per knee over the whole run"),
    "motor_energy_j": ("J",
                       "integral of |motor torque * knee velocity| dt, summed over the knees"),
    "saturation_fraction": ("1", "share of motor-on knee steps whose command exceeded the torque bound"),
    "diverged_at_s": ("s", "time at which the run diverged and was frozen (nan: never)"),
    "status": ("1",
               "0 ok, 1 not settled, 2 fell, 3 diverged, 4 base-floor contact, 5 tipped, 6 knee at limit, 7 deflected"),
    "viable": ("1", "status == ok: settled in time, high enough, and no rule of the robot failed"),
}


class Criteria(NamedTuple):
    """Thresholds of the verdict (traced, so changing them does not recompile)."""

    band_m: jax.Array  # half-width of the settling band (m)
    max_settling_s: jax.Array
    min_final_height_m: jax.Array
    thresholds: dict[str, jax.Array]  # the robot's own (Robot.thresholds)


class Accumulators(NamedTuple):
    """Running reductions over the physics steps of one run (motor fields: one entry per knee, (K,))."""

    step: jax.Array  # int32, physics steps taken
    min_height: jax.Array
    peak_grf: jax.Array
    peak_torque: jax.Array
    sum_torque_sq: jax.Array
    energy: jax.Array
    n_saturated: jax.Array
    n_active: jax.Array
    diverged_step: jax.Array  # int32, −1 while finite
    extra: dict[str, jax.Array]  # the robot's Tracked reductions, by metric name


def reduce_init(reduce: str, window: str, value: jax.Array) -> jax.Array:
    """Start of a Tracked reduction: the release value for the whole run, the identity for the final window."""
    if window == "run":
        return jnp.abs(value) if reduce == "max_abs" else value
    return jnp.float32({"max": -jnp.inf, "min": jnp.inf, "max_abs": 0.0}[reduce])


def reduce_step(reduce: str, acc: jax.Array, value: jax.Array) -> jax.Array:
    if reduce == "min":
        return jnp.minimum(acc, value)
    return jnp.maximum(acc, jnp.abs(value) if reduce == "max_abs" else value)


def accumulators_init(height0: jax.Array, n_knees: int, extra: dict[str, jax.Array]) -> Accumulators:
    z = jnp.zeros((n_knees,), jnp.float32)
    zi = jnp.zeros((n_knees,), jnp.int32)
    return Accumulators(step=jnp.zeros((), jnp.int32), min_height=jnp.asarray(height0, jnp.float32),
                        peak_grf=jnp.zeros((), jnp.float32), peak_torque=z, sum_torque_sq=z, energy=z,
                        n_saturated=zi, n_active=zi, diverged_step=jnp.full((), -1, jnp.int32),
                        extra={k: jnp.asarray(v, jnp.float32) for k, v in extra.items()})


def accumulate(acc: Accumulators, *, height, grf, torque, knee_vel, active, saturated, ok, extra,
               dt: float) -> Accumulators:
    """Fold one physics step into the accumulators (height, grf, ok: scalars; the knee arrays: (K,); extra: the
    updated Tracked values). `ok` False marks the step at which the run diverged."""
    step = acc.step + 1
    return Accumulators(
        step=step,
        min_height=jnp.minimum(acc.min_height, height),
        peak_grf=jnp.maximum(acc.peak_grf, grf),
        peak_torque=jnp.maximum(acc.peak_torque, jnp.abs(torque)),
        sum_torque_sq=acc.sum_torque_sq + torque * torque,
        energy=acc.energy + jnp.abs(torque * knee_vel) * dt,
        n_saturated=acc.n_saturated + saturated.astype(jnp.int32),
        n_active=acc.n_active + active.astype(jnp.int32),
        diverged_step=jnp.where((acc.diverged_step < 0) & ~ok, step, acc.diverged_step),
        extra=extra,
    )


def settling_time(heights: jax.Array, center: jax.Array, band: jax.Array, dt: float) -> jax.Array:
    """Time (s) from release at which `heights` (N,), sampled at t_j = (j+1)·dt, enters center ± band for good.

    dt (the first sample) if it never leaves the band; inf if it is outside at the last sample.
    """
    n = heights.shape[0]
    outside = jnp.abs(heights - center) > band
    last_out = jnp.max(jnp.where(outside, jnp.arange(n), -1))
    return jnp.where(last_out == n - 1, jnp.inf, (last_out + 2).astype(jnp.float32) * dt)


def status_of(failed: dict[int, jax.Array]) -> jax.Array:
    """The status code (int8) from the failures that apply ({Status: bool}), by PRECEDENCE; OK when none."""
    order = [s for s in PRECEDENCE if s in failed]
    return jnp.select([failed[s] for s in order], [jnp.int8(s) for s in order], jnp.int8(Status.OK))


def summarize(heights: jax.Array, acc: Accumulators, criteria: Criteria, *, dt: float, final_steps: int,
              leg_length: float, foot_radius: float) -> tuple[dict[str, jax.Array], dict[int, jax.Array]]:
    """The common metrics (METRICS less status and viable) of one run from its heights (N,) and accumulators,
    and the common failures {Status: bool} (diverged, fell, not settled)."""
    n = heights.shape[0]
    final = jnp.mean(heights[n - final_steps:])
    settle = settling_time(heights, final, criteria.band_m, dt)
    diverged = acc.diverged_step >= 0
    nan = jnp.float32(jnp.nan)
    metrics = {
        "settling_time_s": jnp.where(diverged, nan, settle),
        "final_height_m": jnp.where(diverged, nan, final),
        "min_height_m": acc.min_height,
        "peak_compression": 1.0 - (acc.min_height - foot_radius) / leg_length,
        "peak_grf_n": acc.peak_grf,
        "peak_motor_torque_nm": jnp.max(acc.peak_torque),
        "rms_motor_torque_nm": jnp.sqrt(jnp.mean(acc.sum_torque_sq) / n),
        "motor_energy_j": jnp.sum(acc.energy),
        "saturation_fraction": jnp.sum(acc.n_saturated) / jnp.maximum(jnp.sum(acc.n_active), 1),
        "diverged_at_s": jnp.where(diverged, acc.diverged_step.astype(jnp.float32) * dt, nan),
    }
    failed = {Status.DIVERGED: diverged, Status.FELL: final < criteria.min_final_height_m,
              Status.NOT_SETTLED: settle > criteria.max_settling_s}
    return metrics, failed
