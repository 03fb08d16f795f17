"""The quadruped drop test on MJX: ONE configuration's rollout and verdict, the paper's seven cases, and a grid sweep.

Each knee is the single leg's hybrid joint: the undelayed spring λ·K_total (never delayed) plus the delayed,
sampled, duty-cycled virtual spring (1 − λ)·K_total of `controller.controller_step`, vmapped over the four
knees (they share one ControlParams; each keeps its own delay line). Hips follow hip = −knee/2 through the
model's equality constraints. `quad_rollout` is written for one configuration; the batch axis is added once
(`simulate_quad`). K_total, λ, frequency, delay, duty and drop height are traced, so one compile serves any
grid of the same batch size.

    run_cases()         the paper's cases (models/quadruped_cases.toml) as ONE vmapped batch -> HDF5, figures, images
    sweep_quadruped()   drop height × λ × delay × frequency × duty × K_total -> metric arrays of the grid's shape
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
from ._mjx import mjx

from .config import K_TOTAL_PAPER, ConfigError, unknown_key_error
from .controller import ControlParams, controller_init, controller_step
from .fast_step import fast_step
from .grid import delay_steps as _delay_steps, on_steps as _on_steps, period_steps as _period_steps
from .metrics import Accumulators, accumulate, accumulators_init, settling_time
from .quadruped_cases import CaseFile, QuadCriteria, QuadSettings, check_value, load_cases, min_drop_height_m
from .quadruped_model import QuadLayout, load_quadruped, quad_layout, release_qpos
from .storage import check_writable, now, write_gridded
from .sweep import auto_chunk_limit, chunk_plan, describe_device, pick_device

MAX_SPEED = 1e3  # m/s or rad/s: a run is frozen (and flagged diverged) above this, as in rollout.py
HISTORY_BUCKET = 128  # physics steps; the knee delay line's length is a multiple of this
FORMAT_CASES = "mjxsweep.quadruped_cases/1"
FORMAT_SWEEP = "mjxsweep.quadruped_sweep/1"


class QuadStatus(enum.IntEnum):
    """Outcome of one quadruped drop. Codes 0–3 mean what they mean for the leg (metrics.Status).

    When several apply, the first in this order wins: diverged, base contact, fell, tipped, knee at limit, not settled.
    """

    OK = 0
    NOT_SETTLED = 1  # base height still outside the settling band after max_settling_s
    FELL = 2  # final base height below min_final_height_m
    DIVERGED = 3  # NaN/inf or an exploding state; the run was frozen at that step
    BASE_CONTACT = 4  # the base touched the floor at some time
    TIPPED = 5  # |pitch| or |roll| over the final window above max_final_tilt_deg
    KNEE_AT_LIMIT = 6  # a knee within the margin of its range limit over the final window (folded leg)


QUAD_STATUS_TABLE = {s.value: s.name.lower() for s in QuadStatus}

# name -> (units, description); leg names (metrics.METRICS) where they apply, in the order they are written
QUAD_METRICS = {
    "settling_time_s": ("s", "time from release until the base height stays within the settling band (inf: never)"),
    "final_height_m": ("m", "mean base height over the final window"),
    "min_height_m": ("m", "lowest base height"),
    "peak_compression": ("1", "1 - (lowest base height - foot radius) / straight leg length"),
    "peak_grf_n": ("N", "peak total vertical ground reaction force (all contacts)"),
    "peak_pitch_deg": ("deg", "peak |pitch| of the base"),
    "peak_roll_deg": ("deg", "peak |roll| of the base"),
    "final_tilt_deg": ("deg", "largest |pitch| or |roll| over the final window"),
    "peak_knee_deg": ("deg", "largest knee flexion of any knee"),
    "final_knee_deg": ("deg", "largest knee flexion of any knee over the final window"),
    "min_base_clearance_m": ("m", "lowest height of the base box's lowest corner"),
    "base_floor_contact": ("1", "the base box reached the floor (clearance <= base_contact_clearance_m) at some time"),
    "knee_at_limit": ("1", "a knee within knee_limit_margin_deg of its range limit over the final window"),
    "peak_motor_torque_nm": ("Nm", "peak |motor torque| applied at any knee (after the bound)"),
    "rms_motor_torque_nm": ("Nm", "RMS motor torque per knee over the whole run"),
    "motor_energy_j": ("J", "integral of |motor torque * knee velocity| dt, summed over the four knees"),
    "saturation_fraction": ("1", "share of motor-on knee steps whose command exceeded the torque bound"),
    "diverged_at_s": ("s", "time at which the run diverged and was frozen (nan: never)"),
    "status": ("1", "0 ok, 1 not settled, 2 fell, 3 diverged, 4 base-floor contact, 5 tipped, 6 knee at limit"),
    "viable": ("1", "status == ok: the landing is a success"),
}


# ----------------------------------------------------------------------------------------------- traced rollout


class QuadParams(NamedTuple):
    """Per-configuration parameters (traced scalars for one configuration; batched by vmap)."""

    k_passive: jax.Array  # Nm/rad, λ·K_total, the undelayed spring of every knee
    control: ControlParams  # the delayed active spring, shared by the four knees
    drop_height: jax.Array  # m, base height at release


class Verdict(NamedTuple):
    """Thresholds of the verdict (traced scalars, so changing them does not recompile)."""

    band_m: jax.Array
    max_settling_s: jax.Array
    min_final_height_m: jax.Array
    max_tilt_deg: jax.Array
    knee_limit_rad: jax.Array  # range limit minus the margin
    clearance_m: jax.Array


@dataclasses.dataclass(frozen=True)
class QuadSpec:
    """Static settings of a run: shapes and step counts. Changing one recompiles."""

    layout: QuadLayout
    n_steps: int
    history_len: int
    final_steps: int
    dt: float
    keep_traj: bool = False  # also return per-step pitch and roll (the cases do; the sweep does not)
    snapshot_steps: tuple[int, ...] = ()  # return qpos after this many physics steps
    static_gathers: bool = False  # fast_step: MJX's small trace-time gathers as static slices (see RunSpec)


class QuadAcc(NamedTuple):
    """Running reductions of one run: the leg's accumulators (motor fields of shape (4,), one per knee) and more."""

    leg: Accumulators
    peak_pitch: jax.Array  # deg
    peak_roll: jax.Array  # deg
    peak_knee: jax.Array  # rad
    min_clearance: jax.Array  # m
    final_tilt: jax.Array  # deg, over the final window
    final_knee: jax.Array  # rad, over the final window


class QuadOutput(NamedTuple):
    heights: jax.Array  # (n_steps,) base height at t_j = (j+1)·dt (m)
    pitch: jax.Array  # (n_steps,) deg, or (0,) without keep_traj
    roll: jax.Array  # (n_steps,) deg, or (0,)
    acc: QuadAcc
    snapshots: jax.Array  # (len(snapshot_steps), nq) qpos


def pitch_roll(quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Pitch (about y) and roll (about x) in degrees of a unit quaternion (w, x, y, z), ZYX convention."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    roll = jnp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return jnp.degrees(pitch), jnp.degrees(roll)


def quad_rollout(model: mjx.Model, data0: mjx.Data, params: QuadParams, spec: QuadSpec) -> QuadOutput:
    """Drop the quadruped (release pose `data0`, its base height replaced by `params.drop_height`)."""
    lay = spec.layout
    kq, kd, b = np.array(lay.knee_qpos), np.array(lay.knee_dof), lay.base_qpos
    half = jnp.asarray(lay.base_half_size_m, jnp.float32)
    q_ref = params.control.q_ref
    knees_step = jax.vmap(controller_step, in_axes=(None, 0, 0))
    final_from = spec.n_steps - spec.final_steps
    data0 = data0.replace(qpos=data0.qpos.at[b + 2].set(params.drop_height))

    def physics_step(carry, i):
        data, ctrl, acc, snaps = carry
        q = data.qpos[kq]
        with jax.named_scope("controller"):
            ctrl, motor = knees_step(params.control, ctrl, q)
        spring = -params.k_passive * (q - q_ref)
        applied = data.qfrc_applied.at[kd].set(spring + motor.torque)
        with jax.named_scope("physics"), fast_step(static_gathers=spec.static_gathers):
            stepped = mjx.step(model, data.replace(qfrc_applied=applied))
        ok = (jnp.all(jnp.isfinite(stepped.qpos)) & jnp.all(jnp.isfinite(stepped.qvel))
              & jnp.all(jnp.abs(stepped.qvel) < MAX_SPEED))
        frozen = (acc.leg.diverged_step >= 0) | ~ok
        # Freeze a diverged run at its last finite state, so NaNs never reach its metrics or the solver.
        data = jax.tree_util.tree_map(lambda old, new: jnp.where(frozen, old, new), data, stepped)
        with jax.named_scope("metrics"):
            height = data.qpos[b + 2]
            pitch, roll = pitch_roll(data.qpos[b + 3:b + 7])
            knees = data.qpos[kq]
            # Lowest corner of the base box = its distance to the floor plane (the base-floor pair's distance).
            clearance = height - jnp.sum(jnp.abs(data.xmat[lay.base_body][2]) * half)
            tilt = jnp.maximum(jnp.abs(pitch), jnp.abs(roll))
            in_final = i >= final_from
            leg = accumulate(acc.leg, height=height, grf=data.qfrc_constraint[lay.base_dof + 2], torque=motor.torque,
                             knee_vel=data.qvel[kd], active=motor.active, saturated=motor.saturated, dt=spec.dt)
            leg = leg._replace(diverged_step=jnp.where((leg.diverged_step < 0) & ~ok, i + 1, leg.diverged_step))
            acc = QuadAcc(leg=leg, peak_pitch=jnp.maximum(acc.peak_pitch, jnp.abs(pitch)),
                          peak_roll=jnp.maximum(acc.peak_roll, jnp.abs(roll)),
                          peak_knee=jnp.maximum(acc.peak_knee, jnp.max(knees)),
                          min_clearance=jnp.minimum(acc.min_clearance, clearance),
                          final_tilt=jnp.where(in_final, jnp.maximum(acc.final_tilt, tilt), acc.final_tilt),
                          final_knee=jnp.where(in_final, jnp.maximum(acc.final_knee, jnp.max(knees)), acc.final_knee))
        for k, s in enumerate(spec.snapshot_steps):
            if s > 0:
                snaps = snaps.at[k].set(jnp.where(i + 1 == s, data.qpos, snaps[k]))
        ys = (height, pitch, roll) if spec.keep_traj else (height,)
        return (data, ctrl, acc, snaps), ys

    q0 = data0.qpos[kq]
    ctrl0 = jax.vmap(functools.partial(controller_init, spec.history_len))(q0)
    leg0 = accumulators_init(params.drop_height)
    z4, i4 = jnp.zeros(4, jnp.float32), jnp.zeros(4, jnp.int32)
    leg0 = leg0._replace(peak_torque=z4, sum_torque_sq=z4, energy=z4, n_saturated=i4, n_active=i4)
    zero = jnp.zeros((), jnp.float32)
    acc0 = QuadAcc(leg=leg0, peak_pitch=zero, peak_roll=zero, peak_knee=jnp.max(q0).astype(jnp.float32),
                   min_clearance=jnp.full((), jnp.inf, jnp.float32), final_tilt=zero, final_knee=zero)
    snaps0 = jnp.broadcast_to(data0.qpos, (len(spec.snapshot_steps), data0.qpos.shape[0]))
    (_, _, acc, snaps), ys = jax.lax.scan(physics_step, (data0, ctrl0, acc0, snaps0),
                                          jnp.arange(spec.n_steps, dtype=jnp.int32))
    empty = jnp.zeros((0,), jnp.float32)
    pitch, roll = (ys[1], ys[2]) if spec.keep_traj else (empty, empty)
    return QuadOutput(heights=ys[0], pitch=pitch, roll=roll, acc=acc, snapshots=snaps)


def quad_metrics(out: QuadOutput, verdict: Verdict, spec: QuadSpec) -> dict[str, jax.Array]:
    """All metrics (QUAD_METRICS) of one run against the verdict thresholds."""
    h, acc, leg = out.heights, out.acc, out.acc.leg
    n = h.shape[0]
    final = jnp.mean(h[n - spec.final_steps:])
    settle = settling_time(h, final, verdict.band_m, spec.dt)
    diverged = leg.diverged_step >= 0
    contact = acc.min_clearance <= verdict.clearance_m
    fell = final < verdict.min_final_height_m
    tipped = acc.final_tilt > verdict.max_tilt_deg
    folded = acc.final_knee >= verdict.knee_limit_rad
    unsettled = settle > verdict.max_settling_s
    status = jnp.select([diverged, contact, fell, tipped, folded, unsettled],
                        [QuadStatus.DIVERGED, QuadStatus.BASE_CONTACT, QuadStatus.FELL, QuadStatus.TIPPED,
                         QuadStatus.KNEE_AT_LIMIT, QuadStatus.NOT_SETTLED], QuadStatus.OK)
    nan = jnp.float32(jnp.nan)
    lay = spec.layout
    return {
        "settling_time_s": jnp.where(diverged, nan, settle),
        "final_height_m": jnp.where(diverged, nan, final),
        "min_height_m": leg.min_height,
        "peak_compression": 1.0 - (leg.min_height - lay.foot_radius_m) / lay.leg_length_m,
        "peak_grf_n": leg.peak_grf,
        "peak_pitch_deg": acc.peak_pitch,
        "peak_roll_deg": acc.peak_roll,
        "final_tilt_deg": acc.final_tilt,
        "peak_knee_deg": jnp.degrees(acc.peak_knee),
        "final_knee_deg": jnp.degrees(acc.final_knee),
        "min_base_clearance_m": acc.min_clearance,
        "base_floor_contact": contact,
        "knee_at_limit": folded,
        "peak_motor_torque_nm": jnp.max(leg.peak_torque),
        "rms_motor_torque_nm": jnp.sqrt(jnp.mean(leg.sum_torque_sq) / n),
        "motor_energy_j": jnp.sum(leg.energy),
        "saturation_fraction": jnp.sum(leg.n_saturated) / jnp.maximum(jnp.sum(leg.n_active), 1),
        "diverged_at_s": jnp.where(diverged, leg.diverged_step.astype(jnp.float32) * spec.dt, nan),
        "status": status.astype(jnp.int8),
        "viable": status == QuadStatus.OK,
    }


@functools.partial(jax.jit, static_argnames=("spec",))
def simulate_quad(model: mjx.Model, data0: mjx.Data, params: QuadParams, spec: QuadSpec) -> QuadOutput:
    """Run a batch of configurations (params leaves of shape (batch,)); the outputs stay on the device."""
    return jax.vmap(quad_rollout, in_axes=(None, None, 0, None))(model, data0, params, spec)


@functools.partial(jax.jit, static_argnames=("spec",))
def summarize_quad(out: QuadOutput, verdict: Verdict, spec: QuadSpec) -> dict[str, jax.Array]:
    """Metrics of a simulated batch, each of shape (batch,)."""
    return jax.vmap(quad_metrics, in_axes=(0, None, None))(out, verdict, spec)


# ----------------------------------------------------------------------------------------- host preparation


@dataclasses.dataclass(frozen=True)
class QuadSimulator:
    """The placed MJX model, a release state and the static spec of one run length."""

    mj_model: mujoco.MjModel
    model: mjx.Model
    data0: mjx.Data
    spec: QuadSpec

    @property
    def layout(self) -> QuadLayout:
        return self.spec.layout


def prepare_quadruped(settings: QuadSettings, criteria: QuadCriteria, history_len: int, *, keep_traj: bool = False,
                      device: jax.Device | None = None) -> QuadSimulator:
    """Load and place the model; the release pose has the knees at the spring's rest angle (height set per run)."""
    mj_model = load_quadruped(settings.model or None, timestep_s=settings.timestep_s)
    layout = quad_layout(mj_model)
    mj_data = mujoco.MjData(mj_model)
    q_ref = math.radians(settings.knee_rest_deg)
    mj_data.qpos[:] = release_qpos(mj_model, layout, layout.feet_clear_height(q_ref) + 0.1, q_ref)
    mujoco.mj_forward(mj_model, mj_data)
    dt = settings.timestep_s
    spec = QuadSpec(layout=layout, n_steps=settings.n_steps, history_len=history_len,
                    final_steps=max(1, int(round(criteria.final_window_s / dt))), dt=dt, keep_traj=keep_traj,
                    snapshot_steps=tuple(int(round(t / dt)) for t in settings.snapshot_s) if keep_traj else ())
    return QuadSimulator(mj_model=mj_model, model=mjx.put_model(mj_model, device=device),
                         data0=mjx.put_data(mj_model, mj_data, device=device), spec=spec)


@dataclasses.dataclass(frozen=True)
class QuadBatch:
    """Per-configuration values of a flat batch on the host (each (n,)); delays, periods, windows in physics steps."""

    k_total: np.ndarray
    lam: np.ndarray
    delay_steps: np.ndarray
    period_steps: np.ndarray
    on_steps: np.ndarray
    drop_height_m: np.ndarray

    @property
    def size(self) -> int:
        return int(self.lam.shape[0])

    @property
    def history_len(self) -> int:
        """Ring-buffer length (static) covering the longest delay plus the longest hold, rounded up to a multiple
        of HISTORY_BUCKET so that grids with slightly different delays share one compiled program."""
        need = int(self.delay_steps.max() + self.period_steps.max() + 1)
        return -(-need // HISTORY_BUCKET) * HISTORY_BUCKET

    def take(self, rows: np.ndarray) -> QuadBatch:
        return QuadBatch(**{f.name: getattr(self, f.name)[rows] for f in dataclasses.fields(self)})


def make_batch(settings: QuadSettings, *, k_total, lam, freq_hz, delay_ms, duty, drop_height_m) -> QuadBatch:
    """Round delays, periods and motor windows to whole physics steps (grid.py's rules, with its warnings)."""
    dt = settings.timestep_s
    per = _period_steps(np.asarray(freq_hz, float), dt)
    return QuadBatch(k_total=np.asarray(k_total, np.float32), lam=np.asarray(lam, np.float32),
                     delay_steps=_delay_steps(np.asarray(delay_ms, float) * 1e-3, dt), period_steps=per,
                     on_steps=_on_steps(per, np.asarray(duty, float), settings.min_on_ms * 1e-3, dt),
                     drop_height_m=np.asarray(drop_height_m, np.float32))


def quad_params(settings: QuadSettings, batch: QuadBatch) -> QuadParams:
    """Traced parameters (leaves of shape (batch,)) of a host batch."""
    full = lambda x: jnp.full(batch.lam.shape, x, jnp.float32)
    return QuadParams(
        k_passive=jnp.asarray(batch.lam * batch.k_total),
        control=ControlParams(k_active=jnp.asarray((1.0 - batch.lam) * batch.k_total),
                              q_ref=full(math.radians(settings.knee_rest_deg)),
                              delay_steps=jnp.asarray(batch.delay_steps, jnp.int32),
                              period_steps=jnp.asarray(batch.period_steps, jnp.int32),
                              on_steps=jnp.asarray(batch.on_steps, jnp.int32), torque_limit=full(settings.torque_limit_nm)),
        drop_height=jnp.asarray(batch.drop_height_m))


def make_verdict(criteria: QuadCriteria, layout: QuadLayout) -> Verdict:
    f = jnp.float32
    return Verdict(band_m=f(criteria.settle_band_m), max_settling_s=f(criteria.max_settling_s),
                   min_final_height_m=f(criteria.min_final_height_m), max_tilt_deg=f(criteria.max_final_tilt_deg),
                   knee_limit_rad=f(layout.knee_range_rad[1] - math.radians(criteria.knee_limit_margin_deg)),
                   clearance_m=f(criteria.base_contact_clearance_m))


# ------------------------------------------------------------------------------------------------ the cases


def simulate_cases(case_file: CaseFile, *, device: jax.Device | None = None) -> dict[str, Any]:
    """All cases of a case file as ONE vmapped batch. Returns host arrays (leading axis: case) and timings."""
    device = device or jax.devices()[0]
    s, c = case_file.settings, case_file.cases
    col = lambda name: np.array([getattr(x, name) for x in c], float)
    batch = make_batch(s, k_total=col("k_total"), lam=col("lam"), freq_hz=col("freq_hz"), delay_ms=col("delay_ms"),
                       duty=col("duty"), drop_height_m=col("drop_height_m"))
    timings: dict[str, float] = {}
    with jax.default_device(device):
        sim = prepare_quadruped(s, case_file.criteria, batch.history_len, keep_traj=True, device=device)
        params = quad_params(s, batch)
        t0 = time.perf_counter()
        exe = simulate_quad.lower(sim.model, sim.data0, params, sim.spec).compile()
        timings["compile_s"] = time.perf_counter() - t0
        t1 = time.perf_counter()
        out = jax.block_until_ready(exe(sim.model, sim.data0, params))
        timings["run_s"] = time.perf_counter() - t1
        metrics = summarize_quad(out, make_verdict(case_file.criteria, sim.layout), sim.spec)
        metrics = {k: np.asarray(v) for k, v in metrics.items()}
    timings["config_steps_per_s"] = batch.size * s.n_steps / timings["run_s"]
    return {"metrics": metrics, "batch": batch, "base_height_m": np.asarray(out.heights),
            "pitch_deg": np.asarray(out.pitch), "roll_deg": np.asarray(out.roll),
            "snapshot_qpos": np.asarray(out.snapshots), "timings": timings, "device": describe_device(device),
            "mj_model": sim.mj_model}


def _tri(v: bool | None) -> int:
    return -1 if v is None else int(bool(v))


def run_cases(cases_path: str | os.PathLike | None = None, out_path: str | os.PathLike = "outputs/quadruped_cases.h5",
              images: bool = True, *, device: str | None = None) -> dict[str, Any]:
    """Simulate the paper's quadruped cases (or a case file) as one MJX batch; write HDF5, figures and snapshots.

    Writes `out_path` (atomically), `quadruped_case{N}.png` (base height, pitch, roll over the run) and, when
    `images`, `quadruped_case{N}_t{T}.png` rendered by MuJoCo C from the MJX qpos at each snapshot time, next to
    it. Returns a dict: path, rows (one dict per case: inputs, verdict, metrics, paper verdict, agreement),
    metrics (arrays (n_cases,)), timings, device, figures, images, images_note (why images were skipped, or '').
    """
    case_file = load_cases(cases_path)  # validated before anything compiles
    out = Path(out_path)
    check_writable(out, force=True)
    dev = pick_device(device)
    started, t0 = now(), time.perf_counter()
    res = simulate_cases(case_file, device=dev)
    metrics = res["metrics"]
    numbers = np.array([c.case for c in case_file.cases], np.int64)
    paper = np.array([_tri(c.paper_success) for c in case_file.cases], np.int8)
    agrees = np.where(paper < 0, -1, (paper == metrics["viable"].astype(np.int8)).astype(np.int8)).astype(np.int8)
    figures = [plot_case(out.parent / f"quadruped_case{n}.png", case_file, i, res) for i, n in enumerate(numbers)]
    image_paths, note = [], ""
    if images:
        names = [[out.parent / f"quadruped_case{n}_t{t:g}.png" for t in case_file.settings.snapshot_s]
                 for n in numbers]
        image_paths, note = render_snapshots(res["mj_model"], res["snapshot_qpos"], names,
                                             titles=[[f"case {n}, t = {t:g} s" for t in case_file.settings.snapshot_s]
                                                     for n in numbers])
    res["timings"]["wall_s"] = time.perf_counter() - t0
    write_cases_file(out, case_file, res, paper, agrees, attrs={"start_time": started})
    rows = []
    for i, c in enumerate(case_file.cases):
        row = dataclasses.asdict(c) | {k: v[i].item() for k, v in metrics.items()}
        row["status_name"] = QUAD_STATUS_TABLE[int(metrics["status"][i])]
        row["agrees_with_paper"] = None if agrees[i] < 0 else bool(agrees[i])
        rows.append(row)
    return {"path": str(out), "rows": rows, "metrics": metrics, "timings": res["timings"], "device": res["device"],
            "figures": [str(p) for p in figures], "images": [str(p) for p in image_paths], "images_note": note,
            "case_file": case_file}


def format_case_table(result: dict[str, Any]) -> str:
    """The verdict table of `run_cases` as Markdown (one row per case)."""
    head = ("| case | K_total | λ | Hz | delay ms | drop m | ours | paper | agree | status | final h m | settle s "
            "| peak pitch ° | peak roll ° | peak knee ° | base-floor | peak GRF N |")
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    verdict = lambda v: "success" if v else "failure"
    for r in result["rows"]:
        paper = "—" if r["paper_success"] is None else verdict(r["paper_success"])
        agree = "—" if r["agrees_with_paper"] is None else ("yes" if r["agrees_with_paper"] else "**no**")
        lines.append(f"| {r['case']} | {r['k_total']:.4f} | {r['lam']:.2f} | {r['freq_hz']:g} | {r['delay_ms']:g} "
                     f"| {r['drop_height_m']:g} | {verdict(r['viable'])} | {paper} | {agree} | {r['status_name']} "
                     f"| {r['final_height_m']:.3f} | {r['settling_time_s']:.2f} | {r['peak_pitch_deg']:.1f} "
                     f"| {r['peak_roll_deg']:.1f} | {r['peak_knee_deg']:.1f} | {'yes' if r['base_floor_contact'] else 'no'} "
                     f"| {r['peak_grf_n']:.0f} |")
    return "\n".join(lines)


# -------------------------------------------------------------------------------------------------- the sweep

QUAD_AXES = ("drop_height_m", "lam", "delay_ms", "freq_hz", "duty", "k_total")
QUAD_AXIS_DEFAULTS = {"drop_height_m": 1.0, "lam": 1.0, "delay_ms": 0.0, "freq_hz": 1000.0, "duty": 1.0,
                      "k_total": K_TOTAL_PAPER}
STORED_AXES = ("drop_height_m", "lam", "delay_s", "freq_hz", "duty", "k_total")  # as written to files
AXIS_UNITS = {"drop_height_m": "m", "lam": "1", "delay_s": "s", "freq_hz": "Hz", "duty": "1", "k_total": "Nm/rad"}
CPU_MAX_CHUNK = 1024
GPU_MAX_CHUNK = 131_072


def normalize_axes(axes: dict[str, Any], settings: QuadSettings) -> dict[str, tuple[float, ...]]:
    """All six axes as tuples, in QUAD_AXES order; a missing axis takes its single default value. Validated."""
    for key in axes:
        if key not in QUAD_AXES:
            raise ConfigError(f"axes: {unknown_key_error(key, list(QUAD_AXES))}")
    min_drop = min_drop_height_m(settings)
    out = {}
    for name in QUAD_AXES:
        raw = axes.get(name, QUAD_AXIS_DEFAULTS[name])
        seq = list(raw) if isinstance(raw, (list, tuple, np.ndarray)) else [raw]
        if not seq:
            raise ConfigError(f"axes: {name}: the axis is empty; give at least one value")
        try:
            values = tuple(float(v) for v in seq)
        except (TypeError, ValueError):
            raise ConfigError(f"axes: {name}: expected numbers, got {raw!r}") from None
        if len(set(values)) != len(values):
            raise ConfigError(f"axes: {name}: values must be distinct, got {list(values)}")
        for v in values:
            check_value("axes: ", name, v, settings, min_drop)
        out[name] = values
    return out


def quad_axis_values(axes: dict[str, tuple[float, ...]], timestep_s: float) -> dict[str, np.ndarray]:
    """Axis coordinates as stored: delays in seconds and frequencies after rounding to whole physics steps."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # already warned when the batch was built
        return {"drop_height_m": np.array(axes["drop_height_m"]), "lam": np.array(axes["lam"]),
                "delay_s": _delay_steps(np.array(axes["delay_ms"]) * 1e-3, timestep_s) * timestep_s,
                "freq_hz": 1.0 / (_period_steps(np.array(axes["freq_hz"]), timestep_s) * timestep_s),
                "duty": np.array(axes["duty"]), "k_total": np.array(axes["k_total"])}


def _chunk_limit(device: jax.Device, n_steps: int) -> int:
    """The sweep's memory-based limit, with the quadruped's larger working set (≈ 32 KB per configuration)."""
    return auto_chunk_limit(device, n_steps, per_config_bytes=4 * n_steps + 32_768)


def sweep_quadruped(axes: dict[str, Any], duration_s: float, chunk: int = 0, device: str | None = None, *,
                    settings: QuadSettings | None = None, criteria: QuadCriteria | None = None,
                    progress: bool = False, timings: dict[str, float] | None = None) -> dict[str, np.ndarray]:
    """Drop the quadruped over drop_height_m × lam × delay_ms × freq_hz × duty × k_total (C order, QUAD_AXES).

    `axes` maps axis names to value lists (a missing axis takes its QUAD_AXIS_DEFAULTS value); `chunk` is the
    number of configurations per device call (0: automatic). Returns QUAD_METRICS, each an array of the grid's
    shape (len(drop_height_m), len(lam), len(delay_ms), len(freq_hz), len(duty), len(k_total)). `settings` and
    `criteria` default to the shipped case file's; `timings`, when given, receives run_s, first_chunk_s (with the
    compile, if one was needed), compiled (bool), chunk_size, n_chunks and device. Delays and control periods are
    rounded to whole physics steps (grid.py warns when a value had to be).
    """
    base = load_cases()
    settings = dataclasses.replace(settings or base.settings, duration_s=float(duration_s))
    criteria = criteria or base.criteria
    if not (math.isfinite(settings.duration_s) and 0.1 <= settings.duration_s <= 600.0):
        raise ConfigError(f"duration_s: {duration_s!r} is out of range; allowed: 0.1 .. 600 s")
    if not criteria.final_window_s < settings.duration_s:
        raise ConfigError(f"duration_s: {duration_s!r} is out of range; allowed: longer than the final window "
                          f"({criteria.final_window_s:g} s)")
    if not (isinstance(chunk, int) and 0 <= chunk <= 10**8):
        raise ConfigError(f"chunk: {chunk!r} is out of range; allowed: 0 (automatic) or 1 .. 1e8 configurations")
    axes_t = normalize_axes(axes, settings)
    shape = tuple(len(axes_t[a]) for a in QUAD_AXES)
    mesh = np.meshgrid(*[np.array(axes_t[a]) for a in QUAD_AXES], indexing="ij")
    flat = {a: m.ravel() for a, m in zip(QUAD_AXES, mesh)}
    batch = make_batch(settings, **flat)
    timings = timings if timings is not None else {}
    dev = pick_device(device)
    plan = chunk_plan(batch.size, chunk, _chunk_limit(dev, settings.n_steps))
    result: dict[str, np.ndarray] = {}
    from tqdm import tqdm

    with jax.default_device(dev), tqdm(total=batch.size, unit="cfg", disable=not progress, desc="quadruped") as bar:
        sim = prepare_quadruped(settings, criteria, batch.history_len, device=dev)
        verdict = make_verdict(criteria, sim.layout)
        # Through jit's own cache (not lower().compile()): a second sweep of the same chunk size, duration and
        # ring-buffer length in this process reuses the program; `compiled` says whether this one had to compile.
        before = simulate_quad._cache_size()
        timings["run_s"] = 0.0
        for i in range(plan.n_chunks):
            start, stop = plan.rows(i)
            rows = np.minimum(np.arange(start, start + plan.chunk_size), stop - 1)  # pad by repeating the last row
            t1 = time.perf_counter()
            out = simulate_quad(sim.model, sim.data0, quad_params(settings, batch.take(rows)), sim.spec)
            m = summarize_quad(out, verdict, sim.spec)
            m = {k: np.asarray(v)[: stop - start] for k, v in m.items()}
            elapsed = time.perf_counter() - t1
            if i == 0:
                timings["first_chunk_s"] = elapsed  # includes the compile when one was needed
            timings["run_s"] += elapsed
            for k, v in m.items():
                result.setdefault(k, np.empty(batch.size, v.dtype))[start:stop] = v
            bar.update(stop - start)
    timings.update(compiled=simulate_quad._cache_size() > before, chunk_size=plan.chunk_size, n_chunks=plan.n_chunks,
                   device=describe_device(dev))
    return {k: result[k].reshape(shape) for k in QUAD_METRICS}


def write_quadruped_sweep(path: str | os.PathLike, axes: dict[str, Any], metrics: dict[str, np.ndarray], *,
                          duration_s: float, settings: QuadSettings | None = None,
                          criteria: QuadCriteria | None = None, attrs: dict[str, Any] | None = None) -> Path:
    """Write the result of `sweep_quadruped` like the leg's file: axes as dimension scales, `units`, provenance.

    Written to a `.tmp` sibling and renamed into place, so a file at `path` is always complete.
    """
    base = load_cases()
    settings = dataclasses.replace(settings or base.settings, duration_s=float(duration_s))
    criteria = criteria or base.criteria
    axes_t = normalize_axes(axes, settings)
    values = quad_axis_values(axes_t, settings.timestep_s)
    config = {"model": "quadruped", "axes": {k: list(v) for k, v in axes_t.items()},
              "settings": _as_dict(settings), "criteria": _as_dict(criteria)}
    return _write_h5(Path(path), FORMAT_SWEEP, STORED_AXES, values, AXIS_UNITS, metrics, config, attrs or {})


def _as_dict(obj) -> dict[str, Any]:
    return {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(obj).items()}


# --------------------------------------------------------------------------------------------------- storage


def _write_h5(path: Path, fmt: str, dims: tuple[str, ...], axis_values: dict[str, np.ndarray],
              axis_units: dict[str, str], metrics: dict[str, np.ndarray], config: dict[str, Any], attrs: dict[str, Any],
              extra=None) -> Path:
    """The quadruped's files in storage.py's one layout (dimension scales, units, provenance, atomic write)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    scales_first = None if extra is None else (lambda fh: extra(fh, [fh[d] for d in dims]))
    return write_gridded(path, fmt, {d: axis_values[d] for d in dims}, axis_units, metrics, QUAD_METRICS,
                         QUAD_STATUS_TABLE, config, attrs, extra=scales_first)


CASE_INPUTS = {"k_total": ("Nm/rad", "total knee stiffness per knee (passive + active)"),
               "lam": ("1", "passive fraction of the knee stiffness"),
               "freq_hz": ("Hz", "control rate after rounding the period to whole physics steps"),
               "delay_s": ("s", "sensorimotor delay after rounding to whole physics steps"),
               "duty": ("1", "motor window as a fraction of the control period"),
               "drop_height_m": ("m", "base height above the floor at release")}


def write_cases_file(path: Path, case_file: CaseFile, res: dict[str, Any], paper: np.ndarray, agrees: np.ndarray,
                     attrs: dict[str, Any]) -> Path:
    """The cases file: a `case` axis (dimension scale), inputs, metrics, paper verdicts, trajectories, snapshots."""
    s = case_file.settings
    numbers = np.array([c.case for c in case_file.cases], np.int64)
    batch: QuadBatch = res["batch"]
    dt = s.timestep_s
    inputs = {"k_total": batch.k_total.astype(np.float64), "lam": batch.lam.astype(np.float64),
              "freq_hz": 1.0 / (batch.period_steps * dt), "delay_s": batch.delay_steps * dt,
              "duty": np.array([c.duty for c in case_file.cases]), "drop_height_m": batch.drop_height_m.astype(np.float64)}

    def extra(fh, scales):
        case_scale = scales[0]
        codes = json.dumps({"1": "success", "0": "failure", "-1": "not reported"})
        for name, data, units, desc in [
            *[(k, v, *CASE_INPUTS[k]) for k, v in inputs.items()],
            ("paper_success", paper, "1", "the paper's verdict: 1 success, 0 failure, -1 not reported"),
            ("agrees_with_paper", agrees, "1", "our verdict (viable) equals the paper's: 1 yes, 0 no, -1 not reported"),
        ]:
            ds = fh.create_dataset(name, data=data)
            ds.attrs["units"], ds.attrs["description"] = units, desc
            if name in ("paper_success", "agrees_with_paper"):
                ds.attrs["codes"] = codes
            ds.dims[0].attach_scale(case_scale)
        n = res["base_height_m"].shape[1]
        t = fh.create_dataset("time_s", data=(np.arange(n) + 1) * dt)
        t.attrs["units"] = "s"
        t.make_scale("time_s")
        for name, units, desc in [("base_height_m", "m", "base height at t_j = (j+1) dt"),
                                  ("pitch_deg", "deg", "base pitch (about y)"), ("roll_deg", "deg", "base roll (about x)")]:
            ds = fh.create_dataset(name, data=res[name].astype(np.float32), compression="gzip", shuffle=True)
            ds.attrs["units"], ds.attrs["description"] = units, desc
            ds.dims[0].attach_scale(case_scale)
            ds.dims[1].attach_scale(t)
        st = fh.create_dataset("snapshot_time_s", data=np.array(s.snapshot_s))
        st.attrs["units"] = "s"
        st.make_scale("snapshot_time_s")
        qi = fh.create_dataset("qpos_index", data=np.arange(res["snapshot_qpos"].shape[-1]))
        qi.attrs["units"] = "1"
        qi.make_scale("qpos_index")
        ds = fh.create_dataset("snapshot_qpos", data=res["snapshot_qpos"])
        ds.attrs["units"] = "m, quaternion, rad (MuJoCo qpos of models/quadruped.xml)"
        ds.attrs["description"] = "qpos of the MJX rollout at the snapshot times (replayed by MuJoCo C for the images)"
        for k, sc in enumerate((case_scale, st, qi)):
            ds.dims[k].attach_scale(sc)

    all_attrs = {"device": res["device"], "timings": res["timings"], "n_cases": len(numbers), **attrs}
    return _write_h5(Path(path), FORMAT_CASES, ("case",), {"case": numbers}, {"case": "1"}, res["metrics"],
                     case_file.to_dict(), all_attrs, extra=extra)


def read_cases_file(path: str | os.PathLike) -> dict[str, Any]:
    """Load a cases file into plain NumPy: every dataset, and the attributes (config decoded)."""
    import h5py

    with h5py.File(path, "r") as fh:
        if fh.attrs.get("format") != FORMAT_CASES:
            raise ValueError(f"file: {path} is not an mjxsweep quadruped cases file")
        data = {k: fh[k][...] for k in fh}
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in fh.attrs.items()}
    return {"data": data, "attrs": attrs, "config": json.loads(attrs["config"])}


# ---------------------------------------------------------------------------------------------------- figures


def plot_case(path: Path, case_file: CaseFile, i: int, res: dict[str, Any]) -> Path:
    """Base height and pitch/roll of case i over the run, with the verdict in the title."""
    from matplotlib.figure import Figure

    c, crit = case_file.cases[i], case_file.criteria
    m = {k: v[i] for k, v in res["metrics"].items()}
    h, pitch, roll = res["base_height_m"][i], res["pitch_deg"][i], res["roll_deg"][i]
    t = (np.arange(h.shape[0]) + 1) * case_file.settings.timestep_s
    fig = Figure(figsize=(7.5, 5.0), constrained_layout=True)
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, h, color="k", lw=1.0)
    ax1.axhline(crit.min_final_height_m, color="crimson", ls="--", lw=0.8, label="min final height")
    if np.isfinite(m["final_height_m"]):
        ax1.axhspan(m["final_height_m"] - crit.settle_band_m, m["final_height_m"] + crit.settle_band_m,
                    color="tab:green", alpha=0.25, label="settling band")
    if np.isfinite(m["settling_time_s"]):
        ax1.axvline(m["settling_time_s"], color="tab:green", lw=0.8)
    ax1.set_ylabel("base height (m)")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, pitch, lw=1.0, label="pitch")
    ax2.plot(t, np.degrees(np.unwrap(np.radians(roll))), lw=1.0, label="roll")  # unwrapped: an upturned base reads 180°
    ax2.axhspan(-crit.max_final_tilt_deg, crit.max_final_tilt_deg, color="tab:green", alpha=0.15)
    ax2.set_ylabel("angle (deg)")
    ax2.set_xlabel("time since release (s)")
    ax2.legend(loc="upper right", fontsize=8)
    verdict = "success" if m["viable"] else f"failure ({QUAD_STATUS_TABLE[int(m['status'])].replace('_', ' ')})"
    paper = "" if c.paper_success is None else f"; paper: {'success' if c.paper_success else 'failure'}"
    fig.suptitle(f"case {c.case}: K = {c.k_total:g} Nm/rad, λ = {c.lam:g}, {c.freq_hz:g} Hz, {c.delay_ms:g} ms, "
                 f"drop {c.drop_height_m:g} m — ours: {verdict}{paper}", fontsize=9)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    return path


# ------------------------------------------------------------------------------------------------- rendering

GL_BACKENDS = ("egl", "osmesa")


def render_snapshots(mj_model: mujoco.MjModel, qpos: np.ndarray, paths: list[list[Path]],
                     titles: list[list[str]] | None = None, *, width: int = 640, height: int = 480,
                     timeout_s: float = 300.0) -> tuple[list[Path], str]:
    """Render qpos snapshots (cases, snapshots, nq) with MuJoCo's offscreen renderer, one PNG per entry of `paths`.

    MuJoCo picks its GL backend when it is imported, so rendering runs in a child Python with MUJOCO_GL set
    (the user's MUJOCO_GL first, then egl, then osmesa); this process's environment is left alone. Returns the
    written paths and '' — or no paths and a one-line reason when no backend works.
    """
    tried = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else []
    tried += [b for b in GL_BACKENDS if b not in tried]
    reasons = []
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "model.mjb"
        mujoco.mj_saveModel(mj_model, str(xml), None)
        job = Path(tmp) / "job.npz"
        flat_paths = [str(p) for row in paths for p in row]
        flat_titles = [t for row in titles for t in row] if titles else [""] * len(flat_paths)
        np.savez(job, qpos=np.asarray(qpos, np.float64).reshape(-1, qpos.shape[-1]), model=str(xml),
                 paths=np.array(flat_paths), titles=np.array(flat_titles), size=np.array([width, height]))
        for backend in tried:
            env = {**os.environ, "MUJOCO_GL": backend}
            if backend in ("egl", "osmesa"):
                env["PYOPENGL_PLATFORM"] = backend
            try:
                proc = subprocess.run([sys.executable, "-c", "import sys; from mjxsweep.quadruped import _render_job; "
                                       "_render_job(sys.argv[1])", str(job)], env=env, capture_output=True, text=True,
                                      timeout=timeout_s)
            except subprocess.TimeoutExpired:
                reasons.append(f"{backend}: timed out")
                continue
            if proc.returncode == 0 and all(Path(p).is_file() for p in flat_paths):
                return [Path(p) for p in flat_paths], ""
            last = (proc.stderr.strip().splitlines() or ["exit status %d" % proc.returncode])[-1]
            reasons.append(f"{backend}: {last[:160]}")
    return [], "images skipped: no offscreen GL backend works (" + "; ".join(reasons) + ")"


def _render_job(job_path: str) -> None:
    """Child-process entry of `render_snapshots` (MUJOCO_GL is already set in its environment)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    job = np.load(job_path)
    m = mujoco.MjModel.from_binary_path(str(job["model"]))
    d = mujoco.MjData(m)
    width, height = (int(x) for x in job["size"])
    renderer = mujoco.Renderer(m, height=height, width=width)
    try:
        for q, path, title in zip(job["qpos"], job["paths"], job["titles"]):
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera="side")
            img = renderer.render()
            fig = Figure(figsize=(width / 100, height / 100 + 0.3), dpi=100)
            ax = fig.add_axes((0, 0, 1, height / (height + 30)))
            ax.imshow(img)
            ax.set_axis_off()
            fig.suptitle(str(title), fontsize=10, y=0.995)
            Path(str(path)).parent.mkdir(parents=True, exist_ok=True)
            fig.savefig(str(path))
    finally:
        renderer.close()
    sys.stdout.flush()
    os._exit(0)  # skip interpreter teardown: some EGL drivers raise while freeing the context at exit


__all__ = ["QUAD_AXES", "QUAD_METRICS", "QuadParams", "QuadSpec", "QuadStatus", "format_case_table", "quad_metrics",
           "quad_rollout", "read_cases_file", "run_cases", "simulate_cases", "simulate_quad", "summarize_quad",
           "sweep_quadruped", "write_quadruped_sweep"]
