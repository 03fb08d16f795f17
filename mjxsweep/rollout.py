"""ONE drop-landing run of the leg on MJX: `lax.scan` over physics steps, metrics reduced on the device.

`rollout` is written for a single configuration; the sweep adds the batch axis once with `jax.vmap`.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
from ._mjx import mjx

from .controller import ControlParams, controller_init, controller_step
from .fast_step import fast_step
from .metrics import Accumulators, Criteria, accumulate, accumulators_init, summarize
from .model import LegLayout

# A run is frozen (and flagged diverged) once a state is non-finite or a speed exceeds this (m/s or rad/s).
MAX_SPEED = 1e3
# The fields that carry a run from one step to the next (everything else mjx.step recomputes).
STATE_FIELDS = ("time", "qpos", "qvel", "act", "qacc_warmstart", "qfrc_applied", "qfrc_constraint")


class LegParams(NamedTuple):
    """Per-configuration parameters of one leg run (traced scalars; batched by vmap)."""

    k_passive: jax.Array  # Nm/rad, λ·K_total, the undelayed spring
    control: ControlParams  # the delayed active spring


@dataclasses.dataclass(frozen=True)
class RunSpec:
    """Static settings of a run: shapes and step counts. Changing one recompiles."""

    layout: LegLayout
    n_steps: int
    history_len: int
    final_steps: int
    dt: float
    traj_stride: int = 10  # decimation of kept hip trajectories (steps); sweep.TRAJ_STRIDE
    unroll: int = 1  # physics steps per scan iteration (a GPU launch-overhead knob; benchmarks/gpu_ab.py)
    unrolled_cholesky: bool = True  # fast_step: unrolled Cholesky for MJX's small matrices (False: library calls)
    masked_solver_loop: bool = True  # fast_step: the solver loop as opt.iterations masked iterations (False: MJX's)
    unroll_line_search: bool = True  # fast_step: with masked_solver_loop, unroll MJX's line-search scan (GPU: 16 %
    # faster at batch 4725; CPU: 1.6x slower, so sweep.prepare turns it off there)
    static_gathers: bool = False  # fast_step: MJX's small trace-time gathers as static slices (CPU: 1.2x slower;
    # H100: 1.05x faster at batch 262 144 but 5-7 % slower at 4725 and 65 536, 2-4 s more compile; so off everywhere)


class RunOutput(NamedTuple):
    heights: jax.Array  # (n_steps,) hip height at t_j = (j+1)·dt (m)
    acc: Accumulators  # running reductions over the run


def rollout(model: mjx.Model, data0: mjx.Data, params: LegParams, spec: RunSpec) -> RunOutput:
    """Drop the leg from `data0`; return its hip-height trajectory and accumulators (see `run_metrics`)."""
    lay = spec.layout
    q_ref = params.control.q_ref
    iterations = model.opt.iterations if spec.masked_solver_loop else None  # static: fast_step's masked loop length

    def physics_step(carry, _):
        data, ctrl, acc = carry
        q = data.qpos[lay.knee_qpos]
        with jax.named_scope("controller"):
            ctrl, motor = controller_step(params.control, ctrl, q)
        spring = -params.k_passive * (q - q_ref)
        applied = data.qfrc_applied.at[lay.knee_dof].set(spring + motor.torque)
        with jax.named_scope("physics"), fast_step(spec.unrolled_cholesky, iterations, spec.unroll_line_search,
                                                          spec.static_gathers):
            stepped = mjx.step(model, data.replace(qfrc_applied=applied))
        ok = (jnp.all(jnp.isfinite(stepped.qpos)) & jnp.all(jnp.isfinite(stepped.qvel))
              & jnp.all(jnp.abs(stepped.qvel) < MAX_SPEED))
        frozen = (acc.diverged_step >= 0) | ~ok
        # Freeze a diverged run at its last finite state, so NaNs never reach its metrics or the solver. Only the
        # state is selected (the next step recomputes everything else from it): far less memory traffic per step.
        keep = lambda old, new: jnp.where(frozen, old, new)
        data = stepped.replace(**{f: keep(getattr(data, f), getattr(stepped, f)) for f in STATE_FIELDS})
        height = data.qpos[lay.rail_qpos]
        with jax.named_scope("metrics"):
            acc = accumulate(acc, height=height, grf=data.qfrc_constraint[lay.rail_dof], torque=motor.torque,
                             knee_vel=data.qvel[lay.knee_dof], active=motor.active, saturated=motor.saturated,
                             dt=spec.dt)
            acc = acc._replace(diverged_step=jnp.where((acc.diverged_step < 0) & ~ok, ctrl.step, acc.diverged_step))
        return (data, ctrl, acc), height

    ctrl0 = controller_init(spec.history_len, data0.qpos[lay.knee_qpos])
    acc0: Accumulators = accumulators_init(data0.qpos[lay.rail_qpos])
    (_, _, acc), heights = jax.lax.scan(physics_step, (data0, ctrl0, acc0), None, length=spec.n_steps,
                                        unroll=spec.unroll)
    return RunOutput(heights=heights, acc=acc)


def run_metrics(out: RunOutput, criteria: Criteria, spec: RunSpec) -> dict[str, jax.Array]:
    """The metrics (metrics.METRICS) of one run against the verdict criteria."""
    return summarize(out.heights, out.acc, criteria, dt=spec.dt, final_steps=spec.final_steps,
                     leg_length=spec.layout.leg_length_m, foot_radius=spec.layout.foot_radius_m)
