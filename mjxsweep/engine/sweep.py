"""The sweep engine's core, the same for every robot (its front ends are in api.py): plan (plan.py) -> chunks -> backend (backends.py: a compiled
program or MuJoCo C) -> on-device summary -> host results, streamed to storage.

A plan covers a flat batch of configurations (a product grid, a shard of one, or any list of points). When the
verdict's settling band is relative to the λ = 1 reference (`settle_band_m = 0`), the plan starts with a
reference pre-pass: one λ = 1 run per distinct (drop height, K_total). Those runs are the plan's first rows, so
they share the chunk program (no extra compile); the chunk that holds them is summarised once to read the
reference heights, then again against them. Every other chunk receives the reference heights as an input.
"""

from __future__ import annotations

import dataclasses
import time
from typing import Iterator

import jax
import numpy as np

from .backends import MAX_TRAJ_PER_CHUNK, TRAJ_STRIDE, make_backend, run_params
from ..core.config import ConfigError, SweepConfig
from ..core.metrics import Criteria
from .plan import SweepPlan
from ..robots import Robot
from .rollout import RunOutput
from ..storage.results import StorageError

REFERENCE_KEY = "verdict_reference_m"  # stored with each reference: the final height (m) the verdicts used

MAX_REF_TRAJ = 16  # the reference pre-pass keeps the decimated heights of its first 16 runs (the file's reference group)


@dataclasses.dataclass
class ChunkResult:
    """Host copy of one finished chunk: flat configurations [start, stop) and their metrics (each (stop − start,)).

    The chunk that holds the reference pre-pass also carries `references` (metrics of shape (n_refs,), with
    REFERENCE_KEY) and `reference_heights` (min(n_refs, MAX_REF_TRAJ), T). With `keep_outputs`, `outputs` holds the full host
    RunOutput of the chunk's simulated rows [row_start, row_stop)."""

    index: int
    start: int
    stop: int
    metrics: dict[str, np.ndarray]
    trajectories: dict[int, np.ndarray]  # flat index -> decimated heights (m)
    references: dict[str, np.ndarray] | None = None
    reference_heights: np.ndarray | None = None
    outputs: RunOutput | None = None
    rows: tuple[int, int] = (0, 0)


def _criteria(config: SweepConfig, robot: Robot, band: np.ndarray) -> Criteria:
    f32 = np.float32
    return Criteria(band_m=np.asarray(band, f32), max_settling_s=f32(config.max_settling_s),
                    min_final_height_m=f32(config.min_final_height_m),
                    thresholds={k: f32(v) for k, v in robot.threshold_values(config).items()})


def bands(config: SweepConfig, plan: SweepPlan, rows: np.ndarray, ref_final: np.ndarray | None) -> np.ndarray:
    """Half-width of the settling band (m, float32) of plan rows: absolute, or settle_band × (drop height − the
    final height of the row's λ = 1 reference)."""
    if plan.refs is None:
        return np.full(rows.shape, config.settle_band_m, np.float32)
    drop = plan.row_points(rows).drop_height_m.astype(np.float32)
    return np.float32(config.settle_band) * (drop - ref_final[plan.references_of(rows)].astype(np.float32))


def iter_chunks(config: SweepConfig, plan: SweepPlan, *, robot: Robot, devices: list[jax.Device],
                traj_flat: np.ndarray, backend: str, skip: set[int] = frozenset(),
                ref_final: np.ndarray | None = None, timings: dict | None = None, keep_outputs: bool = False,
                record: tuple[str, ...] = (), snapshot_steps: tuple[int, ...] = (), stride: int = TRAJ_STRIDE
                ) -> Iterator[ChunkResult]:
    """Simulate the rows of `plan` chunk by chunk, skipping chunk indices in `skip` (resume).

    `ref_final` (n_refs,) is needed when the chunk holding the references is skipped. With MJX the next chunk is
    dispatched before the previous one is summarised and handed over, so the device never waits for the host (and
    an interrupted sweep loses at most the chunks in flight).
    """
    timings = timings if timings is not None else {}
    traj_flat = np.asarray(traj_flat, np.int64)
    ref_final = None if ref_final is None else np.asarray(ref_final, np.float32)
    with jax.default_device(devices[0]):
        t0 = time.perf_counter()
        be = make_backend(config, robot, plan, backend, devices, record=record, snapshot_steps=snapshot_steps,
                          stride=stride)
        timings["compile_s"] = timings.get("compile_s", 0.0) + time.perf_counter() - t0
        size = plan.chunks.chunk_size

        def finish(i: int, out: RunOutput, rows: np.ndarray) -> ChunkResult:
            nonlocal ref_final
            start, stop = plan.chunks.rows(i)
            f_start, f_stop = plan.flat_range(i)
            kept = traj_flat[(traj_flat >= f_start) & (traj_flat < f_stop)]
            ref_rows = np.arange(start, min(stop, plan.n_refs))
            ref_traj_rows = ref_rows[:MAX_REF_TRAJ]  # a swept model can have thousands of references
            sel_rows = np.concatenate([ref_traj_rows, plan.run_of(kept) + plan.n_refs]).astype(np.int32) - start
            if sel_rows.size > MAX_TRAJ_PER_CHUNK:
                raise ConfigError(f"trajectories: at most {MAX_TRAJ_PER_CHUNK} kept trajectories per chunk")
            sel = np.zeros(MAX_TRAJ_PER_CHUNK, np.int32)
            sel[:sel_rows.size] = sel_rows
            padded = np.pad(rows, (0, rows.size and size - rows.size), mode="edge") if be.pads else rows
            if ref_rows.size:  # the pre-pass: read the references' final heights, then score against them
                first, _ = be.summarize(out, _criteria(config, robot, np.zeros(padded.size, np.float32)), sel)
                ref_final = np.asarray(first["final_height_m"])[ref_rows - start].astype(np.float32)
            metrics, traj = be.summarize(out, _criteria(config, robot, bands(config, plan, padded, ref_final)), sel)
            metrics = {k: np.asarray(v)[: stop - start] for k, v in metrics.items()}
            traj = np.asarray(traj)[:sel_rows.size]
            result = ChunkResult(index=i, start=f_start, stop=f_stop, metrics={}, trajectories={}, rows=(start, stop))
            if keep_outputs:
                result.outputs = jax.tree_util.tree_map(lambda x: np.asarray(x)[: stop - start], out)
            n_ref = ref_rows.size
            if n_ref:
                result.references = {k: v[:n_ref] for k, v in metrics.items()} | {
                    REFERENCE_KEY: ref_final.copy(), "drop_height_m": plan.refs.drop_height_m.copy(),
                    "k_total": plan.refs.k_total.copy()}
                result.reference_heights = traj[:ref_traj_rows.size]
            runs = plan.run_of(np.arange(f_start, f_stop)) + plan.n_refs - start  # expand runs to configurations
            result.metrics = {k: v[runs] for k, v in metrics.items()}
            result.trajectories = {int(f): traj[ref_traj_rows.size + n] for n, f in enumerate(kept)}
            return result

        t1 = time.perf_counter()
        pending, n_simulated = None, 0
        for i in range(plan.chunks.n_chunks):
            if i in skip:
                continue
            start, stop = plan.chunks.rows(i)
            if plan.n_refs and start >= plan.n_refs and ref_final is None and pending is None:
                raise StorageError("the reference pre-pass must be done first, or its final heights given")
            n_simulated += stop - start
            rows = np.arange(start, stop)
            padded = np.minimum(np.arange(start, start + size), stop - 1) if be.pads else rows  # repeat the last row
            pts = plan.row_points(padded)
            out = be.run(run_params(config, pts), pts)  # MJX: asynchronous dispatch
            if pending is not None:
                yield finish(*pending)
            pending = (i, out, rows)
            if not be.pads:  # MuJoCo C has finished already: nothing to overlap, hand the chunk over now
                yield finish(*pending)
                pending = None
        if pending is not None:
            yield finish(*pending)
        timings["run_s"] = timings.get("run_s", 0.0) + time.perf_counter() - t1
        timings["n_simulated"] = timings.get("n_simulated", 0) + n_simulated


# --------------------------------------------------------------------------------------------------- front ends


def default_trajectory_rows(config: SweepConfig) -> np.ndarray:
    """Flat indices whose trajectories are kept: λ ≈ 0, .3, .5, .7, 1 × delay ≈ 0, 20, 40, 60 ms at the top rate and
    duty (and the first drop height and K_total when those are swept)."""
    near = lambda axis, targets: sorted({int(np.argmin(np.abs(np.asarray(axis) - t))) for t in targets})
    il = near(config.lam, (0.0, 0.3, 0.5, 0.7, 1.0))
    idl = near(config.delay_ms, (0.0, 20.0, 40.0, 60.0))
    jf, jd = int(np.argmax(config.freq_hz)), int(np.argmax(config.duty))
    lead = (0,) * (len(config.dims) - 4)
    return np.array([np.ravel_multi_index((*lead, a, b, jf, jd), config.grid_shape) for a in il for b in idl],
                    dtype=np.int64)
