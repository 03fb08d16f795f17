"""The sweep engine, the same for every robot: plan (plan.py) -> chunks -> backend (backends.py: a compiled
program or MuJoCo C) -> on-device summary -> host results, streamed to storage.

A plan covers a flat batch of configurations (a product grid, a shard of one, or any list of points). When the
verdict's settling band is relative to the λ = 1 reference (`settle_band_m = 0`), the plan starts with a
reference pre-pass: one λ = 1 run per distinct (drop height, K_total). Those runs are the plan's first rows, so
they share the chunk program (no extra compile); the chunk that holds them is summarised once to read the
reference heights, then again against them. Every other chunk receives the reference heights as an input.
"""

from __future__ import annotations

import dataclasses
import os
import time
from pathlib import Path
from typing import Callable, Iterator

import jax
import numpy as np
from tqdm import tqdm

from .backends import MAX_TRAJ_PER_CHUNK, TRAJ_STRIDE, check_release, describe_devices, make_backend, \
    pick_devices, resolve_backend, run_params
from .config import ConfigError, SweepConfig
from .grid import FlatGrid, points, shard_range
from .metrics import Criteria
from .plan import SweepPlan, bytes_per_config, make_plan
from .robots import Robot, get_robot
from .rollout import RunOutput
from .chunkstore import ChunkStore
from .storage import StorageError, check_writable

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
                    thresholds={k: f32(getattr(config, k)) for k in robot.criteria_fields})


def bands(config: SweepConfig, plan: SweepPlan, rows: np.ndarray, ref_final: np.ndarray | None) -> np.ndarray:
    """Half-width of the settling band (m, float32) of plan rows: absolute, or settle_band × (drop height − the
    final height of the row's λ = 1 reference)."""
    if plan.refs is None:
        return np.full(rows.shape, config.settle_band_m, np.float32)
    drop = plan.row_points(rows).drop_height_m.astype(np.float32)
    return np.float32(config.settle_band) * (drop - ref_final[plan.references_of(rows)].astype(np.float32))


def iter_chunks(config: SweepConfig, plan: SweepPlan, *, robot: Robot, devices: list[jax.Device],
                traj_flat: np.ndarray, backend: str = "mjx", skip: set[int] = frozenset(),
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


@dataclasses.dataclass
class SweepResult:
    config: SweepConfig
    metrics: dict[str, np.ndarray]  # flat (n_configs,) arrays, C order over config.dims
    reference: dict[str, float]  # metrics of the (first) λ = 1 reference run; {} without a pre-pass
    reference_trajectory: np.ndarray  # decimated heights (m) of the (first) reference
    trajectories: dict[int, np.ndarray]
    traj_dt_s: float
    device: str
    timings: dict[str, float]
    chunk_size: int
    backend: str = "mjx"
    outputs: RunOutput | None = None  # with keep_outputs: host arrays of every simulated row, in plan row order
    plan: SweepPlan | None = None


def run_sweep(config: SweepConfig, *, robot: Robot | str | None = None, device: str | None = None,
              backend: str = "mjx", progress: bool = True, trajectories: np.ndarray | None = None,
              n_devices: int | None = None, dedupe: bool = True, grid: FlatGrid | None = None,
              keep_outputs: bool = False, record: tuple[str, ...] = (), snapshot_steps: tuple[int, ...] = (),
              stride: int = TRAJ_STRIDE) -> SweepResult:
    """Run the grid (or the points `grid`) in memory and return flat metrics (the CLI streams chunks to HDF5).

    robot: the config's robot unless given. backend: 'mjx' (default here, any device), 'native' (MuJoCo C, CPU)
    or 'auto'. n_devices: how many devices of the platform to shard over (default: all). dedupe: simulate each run
    of identical neighbouring configurations once (grid.run_starts). keep_outputs / record / snapshot_steps /
    stride: also return every row's full RunOutput, with these robot signals per step and qpos snapshots.
    """
    robot = get_robot(robot if robot is not None else config.robot)
    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    plan = make_plan(config, robot, devs, grid, dedupe=dedupe)
    n = plan.grid.size
    traj_flat = (default_trajectory_rows(config) if grid is None else np.zeros(0, np.int64)) if trajectories is None \
        else np.asarray(trajectories, np.int64)
    timings: dict[str, float] = {}
    flat: dict[str, np.ndarray] = {}
    reference, ref_traj, kept, outputs = {}, np.zeros(0), {}, []
    with tqdm(total=n, unit="cfg", disable=not progress, desc=f"sweep [{robot.name}]") as bar:
        for chunk in iter_chunks(config, plan, robot=robot, devices=devs, traj_flat=traj_flat, timings=timings,
                                 backend=backend, keep_outputs=keep_outputs, record=record,
                                 snapshot_steps=snapshot_steps, stride=stride):
            if chunk.references is not None:
                reference = {k: v[0].item() for k, v in chunk.references.items()}
                ref_traj = chunk.reference_heights[0]
            for k, v in chunk.metrics.items():
                flat.setdefault(k, np.empty(n, v.dtype))[chunk.start:chunk.stop] = v
            kept.update(chunk.trajectories)
            outputs.append(chunk.outputs)
            bar.update(chunk.stop - chunk.start)
    joined = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *outputs) if keep_outputs else None
    return SweepResult(config=config, metrics=flat, reference=reference, reference_trajectory=ref_traj,
                       trajectories=kept, traj_dt_s=config.timestep_s * stride, device=describe_devices(devs),
                       timings=timings, chunk_size=plan.chunks.chunk_size, backend=backend, outputs=joined, plan=plan)


def simulate_points(config: SweepConfig, lam, delay_ms, freq_hz, duty, drop_height_m=None, k_total=None, *,
                    device: str | None = None, backend: str = "mjx", **options) -> np.ndarray:
    """Full-resolution heights (n, n_steps) of arbitrary configurations (1-D arrays of equal length n, or scalars;
    drop height, K_total and the model options (MODEL_AXES keywords) default to the config's first value). The same
    engine as the sweep, no dedupe."""
    grid = points(config, lam=lam, delay_ms=delay_ms, freq_hz=freq_hz, duty=duty,
                  drop_height_m=config.drop_height_m[0] if drop_height_m is None else drop_height_m,
                  k_total=config.k_total[0] if k_total is None else k_total, **options)
    res = run_sweep(dataclasses.replace(config, settle_band_m=config.settle_band_m or 1.0), device=device,
                    backend=backend, progress=False, dedupe=False, grid=grid, keep_outputs=True)
    return res.outputs.heights


def viable_share(config: SweepConfig, viable_flat: np.ndarray) -> np.ndarray:
    """Share of viable configurations per (frequency, duty): shape (n_freq, n_duty) (full grids only)."""
    shape = config.grid_shape
    return np.asarray(viable_flat, bool).reshape(shape).mean(axis=tuple(range(len(shape) - 2)))


# Measured configuration-steps per second of the leg (BENCHMARKS.md: 2-core CPU; one H100 in 65 536-row chunks),
# for --dry-run only.
ESTIMATED_THROUGHPUT = {("cpu", "native"): 2.9e5, ("cpu", "mjx"): 2.6e5, ("gpu", "mjx"): 9.8e7}


def dry_run_report(config: SweepConfig, *, device: str | None = None, backend: str = "auto",
                   n_devices: int | None = None, shard: tuple[int, int] | None = None, dedupe: bool = True) -> str:
    """What a sweep would do on this machine: grid, chunk plan, memory per chunk, estimated run time."""
    robot = get_robot(config.robot)
    check_release(config, robot)
    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    lo, hi = shard_range(config.n_configs, shard)
    sweep = make_plan(config, robot, devs, flat_range=(lo, hi), dedupe=dedupe)
    plan = sweep.chunks
    rate = ESTIMATED_THROUGHPUT.get((devs[0].platform, backend), ESTIMATED_THROUGHPUT[("cpu", "mjx")]) * len(devs)
    steps = plan.n_chunks * plan.chunk_size * config.n_steps
    per_cfg = bytes_per_config(config.n_steps, robot)
    refs = f"the first {sweep.n_refs} rows are the λ = 1 reference pre-pass; " if sweep.n_refs else ""
    return "\n".join([
        f"robot       {robot.name}",
        f"grid        {' x '.join(map(str, config.grid_shape))} ({', '.join(config.dims)}) = {config.n_configs} "
        f"configurations" + (f"; shard {shard[0]}/{shard[1]} = [{lo}, {hi})" if shard else ""),
        f"horizon     {config.duration_s:g} s at {config.timestep_s * 1e3:g} ms = {config.n_steps} steps",
        f"device      {describe_devices(devs)}, backend {backend}",
        f"simulations {sweep.n_runs} distinct of {hi - lo} configurations"
        + (f" ({hi - lo - sweep.n_runs} copy an identical neighbour)" if dedupe else " (--no-dedupe)"),
        f"chunks      {plan.n_chunks} x {plan.chunk_size} simulations ({refs}"
        f"{plan.n_chunks * plan.chunk_size - plan.total_rows} padding rows)",
        f"memory      ≈ {plan.chunk_size * per_cfg / len(devs) / 2**20:.0f} MiB per device per chunk ({per_cfg} B per "
        "configuration)",
        f"estimate    ≈ {steps / rate:.1f} s of simulation at {rate:.3g} configuration-steps/s (the leg's rate)"
        + (" (+ compile ≈ 10 s)" if backend == "mjx" else ""),
    ])


def sweep_to_file(config: SweepConfig, out: str | os.PathLike, *, robot: Robot | str | None = None,
                  device: str | None = None, backend: str = "auto", resume: bool = False, force: bool = False,
                  progress: bool = True, trajectories: np.ndarray | None = None, n_devices: int | None = None,
                  shard: tuple[int, int] | None = None, dedupe: bool = True,
                  stop_requested: Callable[[], BaseException | None] = lambda: None) -> dict:
    """Run the grid (or shard i of N of it), storing each finished chunk in `<out>.partial/` (chunkstore.py); when
    all are done, assemble `out` and rename it into place. `stop_requested()` is asked after every stored chunk and
    before the final file: an exception it returns is raised there (the CLI's signals, in case a library callback
    swallowed the one its handler raised).

    With `resume`, the chunks already stored are skipped; without it an existing partial is refused unless `force`.
    A shard's file holds only its configurations; `mjxsweep merge` joins the shard files. Returns a summary dict.
    """
    robot = get_robot(robot if robot is not None else config.robot)
    check_release(config, robot)
    out = Path(out)
    check_writable(out, force=force or resume)
    lo, hi = shard_range(config.n_configs, shard)
    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    traj_flat = default_trajectory_rows(config) if trajectories is None else np.asarray(trajectories, np.int64)
    timings: dict[str, float] = {}
    sweep = make_plan(config, robot, devs, flat_range=(lo, hi), dedupe=dedupe)
    plan = sweep.chunks
    store = ChunkStore(out, config, resume=resume, force=force, backend=backend, robot=robot, shard=shard)
    try:
        done = store.done
        ref = store.reference
        ref_final = None if ref is None else ref["metrics"][REFERENCE_KEY]
        skip = set()
        if ref is not None or not sweep.n_refs:
            skip = {i for i in range(plan.n_chunks) if done[slice(*sweep.flat_range(i))].all()}
        todo = int((~done[lo:hi]).sum())
        started = time.perf_counter()
        with tqdm(total=hi - lo, initial=hi - lo - todo, unit="cfg", disable=not progress,
                  desc=f"sweep [{robot.name}, {describe_devices(devs)}, {backend}]", dynamic_ncols=True) as bar:
            for chunk in iter_chunks(config, sweep, robot=robot, devices=devs, traj_flat=traj_flat, skip=skip,
                                     timings=timings, ref_final=ref_final, backend=backend):
                if chunk.references is not None:
                    store.write_references(chunk.references, chunk.reference_heights)
                store.write_chunk(chunk.start, chunk.stop, chunk.metrics, chunk.trajectories)
                bar.update(chunk.stop - chunk.start)
                if (stop := stop_requested()) is not None:
                    raise stop
        if (stop := stop_requested()) is not None:
            raise stop
        timings["wall_s"] = time.perf_counter() - started
        attrs = {"device": describe_devices(devs), "backend": backend, "timings": timings,
                 "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks, "traj_stride_steps": TRAJ_STRIDE,
                 "damaged_chunks_recomputed": store.damaged}
        contents = store.read_all()  # read once: for the summary and for the finished file
        metrics = contents[0]
        path = store.finalize(attrs, traj_dt_s=config.timestep_s * TRAJ_STRIDE, contents=contents)
    finally:
        store.close()
    metrics = {k: v[lo:hi] for k, v in metrics.items()}
    return {"path": str(path), "device": describe_devices(devs), "backend": backend, "timings": timings,
            "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks, "metrics": metrics, "config": config,
            "shard": shard, "n_run": hi - lo, "robot": robot.name}
