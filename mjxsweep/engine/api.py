"""The public engine: run a config's grid (or any list of points) on a machine, in memory (`run`) or streamed to a
results file (`run_to_file`), keeping the outputs a `SaveAt` names, as one typed `SweepResult`.

Everything below it (the plan, the backends, the program cache, the chunk store) is reached only through here.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import Any, Callable

import jax
import numpy as np
from tqdm import tqdm

from ..core.config import ConfigError, SweepConfig
from ..core.samples import reduce_metrics
from ..core.grid import AXIS_UNITS, FlatGrid, axis_values, points, shard_range
from ..robots import Robot, get_robot
from ..storage.chunkstore import BatchStore, ChunkStore, batch_key
from ..storage.results import check_writable, config_digest, metric_specs, versions
from .backends import TRAJ_STRIDE, check_release
from .machine import Machine, estimate, select
from .plan import SweepPlan, make_plan
from .rollout import RunOutput
from .sweep import REFERENCE_KEY, bands, default_trajectory_rows, iter_chunks


@dataclasses.dataclass(frozen=True)
class SaveAt:
    """Which outputs a run keeps besides the metrics (as diffrax's SaveAt does for its solvers).

    trajectories: flat indices of configurations whose hip (or base) height is kept, decimated to every `stride`-th
    physics step; None keeps λ ≈ 0 … 1 × delay ≈ 0 … 60 ms at the top rate and duty of a product grid (none for a
    list of points). outputs: every simulated row's full RunOutput (heights at every step; `record`: the robot's
    extra signals per step; `snapshot_steps`: qpos at these steps), in plan order (the λ = 1 references first).
    """

    trajectories: Any = None
    outputs: bool = False
    record: tuple[str, ...] = ()
    snapshot_steps: tuple[int, ...] = ()
    stride: int = TRAJ_STRIDE

    def __post_init__(self):
        if not (isinstance(self.stride, (int, np.integer)) and self.stride >= 1):
            raise ConfigError(f"stride: {self.stride!r} is out of range; allowed: a whole number of steps >= 1")
        if self.trajectories is not None:
            t = np.asarray(self.trajectories)
            if t.ndim != 1 or (t.size and not np.issubdtype(t.dtype, np.integer)):
                raise ConfigError("trajectories: a 1-D list of flat configuration indices")
        object.__setattr__(self, "record", tuple(self.record))
        object.__setattr__(self, "snapshot_steps", tuple(int(s) for s in self.snapshot_steps))
        if (self.record or self.snapshot_steps) and not self.outputs:
            raise ConfigError("record / snapshot_steps: they are kept in the full outputs; pass outputs=True too")

    def rows(self, config: SweepConfig, grid: FlatGrid | None) -> np.ndarray:
        if self.trajectories is None:
            return default_trajectory_rows(config) if grid is None else np.zeros(0, np.int64)
        return np.asarray(self.trajectories, np.int64)


@dataclasses.dataclass(frozen=True)
class Provenance:
    """What produced a result: robot, machine, simulator and its precision, package versions, the config's digest
    (what decides the results, see storage.results.config_digest), timings (compile_s, run_s, n_simulated) and the
    chunking."""

    robot: str
    device: str
    backend: str
    simulator: str
    versions: dict[str, str]
    config_digest: str
    timings: dict[str, float]
    chunk_size: int
    n_chunks: int


@dataclasses.dataclass
class SweepResult:
    """The metrics of a batch, by name, each flat in C order over `dims` (shape `shape`); `coords` holds each
    dimension's values as files store them (delays in seconds, after rounding to physics steps), `units` their units.

    A product grid has the config's dimensions (`config.dims` with delay_ms stored as delay_s); a list of points
    or a shard has one dimension, 'point' or 'config' (its flat indices), and the points' values as columns
    `point_values`. `band_m` is the settling band each verdict used (m); `reference` the first λ = 1 reference's
    metrics ({} for an absolute band). With SaveAt(outputs=True), `outputs` has `n_references` reference rows first.
    """

    config: SweepConfig
    metrics: dict[str, np.ndarray]
    dims: tuple[str, ...]
    shape: tuple[int, ...]
    coords: dict[str, np.ndarray]
    units: dict[str, str]
    band_m: np.ndarray
    reference: dict[str, float]
    reference_trajectory: np.ndarray
    trajectories: dict[int, np.ndarray]
    traj_dt_s: float
    provenance: Provenance
    n_references: int = 0
    outputs: RunOutput | None = None
    point_values: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    path: str | None = None  # the results file, for run_to_file
    plan: SweepPlan | None = None
    metric_specs: dict[str, tuple[str, str]] = dataclasses.field(default_factory=dict)  # name -> (units, description)

    # the provenance's most used fields, by their old names
    device = property(lambda self: self.provenance.device)
    backend = property(lambda self: self.provenance.backend)
    timings = property(lambda self: self.provenance.timings)
    chunk_size = property(lambda self: self.provenance.chunk_size)

    def __getitem__(self, name: str) -> np.ndarray:
        """A metric in the result's shape: `res["viable"]` is `res.metrics["viable"].reshape(res.shape)`."""
        return np.asarray(self.metrics[name]).reshape(self.shape)

    def probabilities(self) -> dict[str, np.ndarray]:
        """Per cell, over the dimensions after `sample`: P(viable) (`p_viable`), its Wilson 95 % interval
        (`p_viable_lo`, `p_viable_hi`), `n_viable`, the settling time's mean and quantiles (core/samples.py); a
        result without samples is refused."""
        if self.dims[:1] != ("sample",):
            raise ConfigError("probabilities: this result has no sample dimension; run it with samples > 1")
        return reduce_metrics(self.metrics, self.shape)

    def to_xarray(self):
        """An xarray.Dataset: each metric over the labelled dimensions, with units and descriptions, and the
        provenance as attributes (the same names and units as the results file; needs xarray installed)."""
        try:
            import xarray as xr
        except ImportError:
            raise ImportError("to_xarray needs xarray: pip install 'mjxsweep[xarray]'") from None
        specs = self.metric_specs
        coords = {d: (d, np.asarray(v), {"units": self.units.get(d, "1")}) for d, v in self.coords.items()}
        for name, col in self.point_values.items():
            coords[name] = (self.dims[0], np.asarray(col), {"units": POINT_UNITS.get(name, "1")})
        data = {k: (self.dims, self[k], dict(zip(("units", "description"), specs.get(k, ("1", k)))))
                for k in self.metrics}
        attrs = {k: v if isinstance(v, (str, int, float)) else repr(v)
                 for k, v in dataclasses.asdict(self.provenance).items()}
        return xr.Dataset(data, coords=coords, attrs=attrs | {"config": json.dumps(self.config.to_dict())})


def validate(config: SweepConfig, robot: Robot | str | None = None, mj_model=None) -> None:
    """Check a config against its robot before anything compiles (ConfigError naming the field): the feet start
    above the floor at every drop height, the knee is not stiffer than the step integrates, the hip servo has its
    couplings. mj_model: the robot's loaded model, to skip loading it again."""
    check_release(config, get_robot(robot if robot is not None else config.robot), mj_model)


def _machine(machine: Machine | None, device, backend, n_devices) -> Machine:
    return machine if machine is not None else select(device, backend, n_devices)


def _first_reference(metrics: dict[str, np.ndarray] | None, heights: np.ndarray | None
                     ) -> tuple[dict[str, float], np.ndarray]:
    """The first λ = 1 reference's metrics (scalars) and decimated heights; ({}, empty) without a pre-pass."""
    if metrics is None:
        return {}, np.zeros(0)
    return {k: np.asarray(v)[0].item() for k, v in metrics.items()}, np.asarray(heights)[0]


POINT_UNITS = AXIS_UNITS | {"on_s": "s"}  # the columns of _point_values


def _point_values(config: SweepConfig, grid: FlatGrid) -> dict[str, np.ndarray]:
    dt = config.timestep_s
    return {"lam": grid.lam, "delay_s": grid.delay_steps * dt, "freq_hz": 1.0 / (grid.period_steps * dt),
            "on_s": grid.on_steps * dt, "drop_height_m": grid.drop_height_m, "k_total": grid.k_total, **grid.options}


def _result(config, robot, machine, plan, metrics, timings, *, lo, hi, grid, reference, ref_traj, kept, stride,
            outputs=None, ref_final=None, path=None) -> SweepResult:
    rows = plan.run_of(np.arange(lo, hi)) + plan.n_refs
    band = bands(config, plan, rows, ref_final) if hi > lo else np.zeros(0, np.float32)
    if grid is None and (lo, hi) == (0, config.n_configs):
        coords = axis_values(config)
        dims, shape, values = tuple(coords), config.grid_shape, {}
        units = {d: AXIS_UNITS[d] for d in dims}
    else:
        name = "point" if grid is not None else "config"
        dims, shape = (name,), (hi - lo,)
        coords, units = {name: np.arange(lo, hi)}, {name: "1"}
        values = _point_values(config, (grid if grid is not None else plan.grid).take(np.arange(lo, hi)))
    prov = Provenance(robot=robot.name, device=machine.description, backend=machine.backend,
                      simulator=machine.simulator, versions=versions(), config_digest=config_digest(config),
                      timings=timings, chunk_size=plan.chunks.chunk_size, n_chunks=plan.chunks.n_chunks)
    return SweepResult(config=config, metrics=metrics, dims=dims, shape=tuple(shape), coords=coords, units=units,
                       band_m=band, reference=reference, reference_trajectory=ref_traj, trajectories=kept,
                       traj_dt_s=config.timestep_s * stride, provenance=prov, n_references=plan.n_refs,
                       outputs=outputs, point_values=values, path=path, plan=plan, metric_specs=metric_specs(robot))


def run(config: SweepConfig, *, robot: Robot | str | None = None, grid: FlatGrid | None = None,
        save: SaveAt = SaveAt(), machine: Machine | None = None, device: str | None = None,
        backend: str | None = "auto", n_devices: int | None = None, dedupe: bool = True,
        progress: bool = True) -> SweepResult:
    """Run the config's grid (or the points `grid`, from `mjxsweep.points`) in memory.

    robot: the config's robot unless given (a name or a Robot). machine: from `select(device, backend, n_devices)`
    unless given. dedupe: simulate each run of identical neighbouring configurations once.
    """
    robot = get_robot(robot if robot is not None else config.robot)
    if grid is not None and config.samples > 1 and grid.sample is None:
        raise ConfigError(f"samples: a list of points runs one drop per point, not {config.samples}; repeat the points "
                          "over their samples (FlatGrid.with_samples) and run them with samples = 1")
    machine = _machine(machine, device, backend, n_devices)
    plan = make_plan(config, robot, list(machine.devices), grid, dedupe=dedupe)
    n = plan.grid.size
    timings: dict[str, float] = {}
    flat: dict[str, np.ndarray] = {}
    (reference, ref_traj), kept, outputs, ref_final = _first_reference(None, None), {}, [], None
    with tqdm(total=n, unit="cfg", disable=not progress, desc=f"sweep [{robot.name}]") as bar:
        for chunk in iter_chunks(config, plan, robot=robot, devices=list(machine.devices),
                                 traj_flat=save.rows(config, grid), timings=timings, backend=machine.backend,
                                 keep_outputs=save.outputs, record=save.record, snapshot_steps=save.snapshot_steps,
                                 stride=save.stride):
            if chunk.references is not None:
                reference, ref_traj = _first_reference(chunk.references, chunk.reference_heights)
                ref_final = chunk.references[REFERENCE_KEY]
            for k, v in chunk.metrics.items():
                flat.setdefault(k, np.empty(n, v.dtype))[chunk.start:chunk.stop] = v
            kept.update(chunk.trajectories)
            outputs.append(chunk.outputs)
            bar.update(chunk.stop - chunk.start)
    joined = jax.tree_util.tree_map(lambda *x: np.concatenate(x), *outputs) if save.outputs else None
    return _result(config, robot, machine, plan, flat, timings, lo=0, hi=n, grid=grid, reference=reference,
                   ref_traj=ref_traj, kept=kept, stride=save.stride, outputs=joined, ref_final=ref_final)


def run_to_file(config: SweepConfig, out: str | os.PathLike, *, robot: Robot | str | None = None,
                machine: Machine | None = None, device: str | None = None, backend: str | None = "auto",
                n_devices: int | None = None, save: SaveAt = SaveAt(), resume: bool = False, force: bool = False,
                shard: tuple[int, int] | None = None, dedupe: bool = True, progress: bool = True,
                stop_requested: Callable[[], BaseException | None] = lambda: None) -> SweepResult:
    """Run the grid (or shard i of N of it), storing each finished chunk in `<out>.partial/` (storage.chunkstore);
    when all are done, assemble `out` and rename it into place. The result's `path` names the file.

    resume: skip the chunks already stored (a partial of another config, robot, backend or versions is refused);
    without it an existing partial is refused unless `force`. A shard's file holds only its configurations
    (`mjxsweep merge` joins them). `stop_requested()` is asked after every stored chunk and before the final file:
    an exception it returns is raised there (the CLI's signals). save: only `trajectories` applies to files.
    """
    robot = get_robot(robot if robot is not None else config.robot)
    check_release(config, robot)
    out = Path(out)
    check_writable(out, force=force or resume)
    lo, hi = shard_range(config.n_configs, shard)
    machine = _machine(machine, device, backend, n_devices)
    devs = list(machine.devices)
    if save.outputs or save.stride != TRAJ_STRIDE:
        raise ConfigError("save: a results file keeps the metrics and SaveAt(trajectories=...) only; use run() for "
                          "full outputs or another stride")
    traj_flat = save.rows(config, None)
    timings: dict[str, float] = {}
    sweep = make_plan(config, robot, devs, flat_range=(lo, hi), dedupe=dedupe)
    plan = sweep.chunks
    store = ChunkStore(out, config, resume=resume, force=force, backend=machine.backend, robot=robot, shard=shard)
    try:
        done = store.done
        ref = store.reference  # {"metrics", "heights"} of the λ = 1 pre-pass, when a resumed partial has it
        skip = set()
        if ref is not None or not sweep.n_refs:
            skip = {i for i in range(plan.n_chunks) if done[slice(*sweep.flat_range(i))].all()}
        todo = int((~done[lo:hi]).sum())
        started = time.perf_counter()
        with tqdm(total=hi - lo, initial=hi - lo - todo, unit="cfg", disable=not progress,
                  desc=f"sweep [{robot.name}, {machine.description}, {machine.backend}]", dynamic_ncols=True) as bar:
            for chunk in iter_chunks(config, sweep, robot=robot, devices=devs, traj_flat=traj_flat, skip=skip,
                                     timings=timings, backend=machine.backend,
                                     ref_final=None if ref is None else ref["metrics"][REFERENCE_KEY]):
                if chunk.references is not None:
                    store.write_references(chunk.references, chunk.reference_heights)
                    ref = {"metrics": chunk.references, "heights": chunk.reference_heights}
                store.write_chunk(chunk.start, chunk.stop, chunk.metrics, chunk.trajectories)
                bar.update(chunk.stop - chunk.start)
                if (stop := stop_requested()) is not None:
                    raise stop
        if (stop := stop_requested()) is not None:
            raise stop
        timings["wall_s"] = time.perf_counter() - started
        attrs = {"device": machine.description, "backend": machine.backend, "timings": timings,
                 "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks, "traj_stride_steps": TRAJ_STRIDE,
                 "damaged_chunks_recomputed": store.damaged}
        contents = store.read_all()  # read once: for the result and for the finished file
        path = store.finalize(attrs, traj_dt_s=config.timestep_s * TRAJ_STRIDE, contents=contents)
    finally:
        store.close()
    metrics, traj = contents
    metrics = {k: v[lo:hi] for k, v in metrics.items()}
    reference, ref_traj = _first_reference(*((ref["metrics"], ref["heights"]) if ref else (None, None)))
    return _result(config, robot, machine, sweep, metrics, timings, lo=lo, hi=hi, grid=None, reference=reference,
                   ref_traj=ref_traj, kept=traj, stride=TRAJ_STRIDE,
                   ref_final=None if ref is None else ref["metrics"][REFERENCE_KEY], path=str(path))


def run_stored(store: BatchStore | None, label: str, config: SweepConfig, grid: FlatGrid,
               reduce: Callable[[SweepResult], dict[str, np.ndarray]], *, machine: Machine,
               progress: bool = False) -> tuple[dict[str, np.ndarray], bool]:
    """One batch of a job of several (boundary's rounds, identify's blocks): `reduce(run(...))` -> the arrays to
    keep, stored under `label` and the key of what decides them (config, every point, machine.key, versions), or
    found in `store` from an earlier, interrupted job. Returns (arrays, reused)."""
    key = batch_key(config, grid, machine.key)
    stored = store.get(label, key) if store is not None else None
    if stored is not None:
        return stored, True
    res = run(config, grid=grid, machine=machine, dedupe=True, progress=progress)
    arrays = reduce(res)
    if store is not None:
        store.put(label, key, arrays)
    return arrays, False


def run_sweep(config: SweepConfig, *, robot: Robot | str | None = None, device: str | None = None,
              backend: str | None = "auto", progress: bool = True, trajectories: np.ndarray | None = None,
              n_devices: int | None = None, dedupe: bool = True, grid: FlatGrid | None = None,
              keep_outputs: bool = False, record: tuple[str, ...] = (), snapshot_steps: tuple[int, ...] = (),
              stride: int = TRAJ_STRIDE, save: SaveAt | None = None) -> SweepResult:
    """`run` with the outputs named by keywords (as notebooks call it): trajectories, keep_outputs (SaveAt's
    outputs), record, snapshot_steps and stride make the SaveAt unless `save` is given."""
    save = save or SaveAt(trajectories=trajectories, outputs=keep_outputs, record=record,
                          snapshot_steps=snapshot_steps, stride=stride)
    return run(config, robot=robot, grid=grid, save=save, device=device, backend=backend, n_devices=n_devices,
               dedupe=dedupe, progress=progress)


def sweep_to_file(config: SweepConfig, out: str | os.PathLike, *, trajectories: np.ndarray | None = None,
                  **kwargs) -> dict[str, Any]:
    """`run_to_file` with a summary dict (path, device, backend, timings, chunk_size, n_chunks, metrics, config,
    shard, n_run, robot), as notebooks call it."""
    res = run_to_file(config, out, save=SaveAt(trajectories=trajectories), **kwargs)
    lo, hi = shard_range(config.n_configs, kwargs.get("shard"))
    p = res.provenance
    return {"path": res.path, "device": p.device, "backend": p.backend, "timings": p.timings,
            "chunk_size": p.chunk_size, "n_chunks": p.n_chunks, "metrics": res.metrics, "config": config,
            "shard": kwargs.get("shard"), "n_run": hi - lo, "robot": p.robot}


def simulate_points(config: SweepConfig, lam, delay_ms, freq_hz, duty, drop_height_m=None, k_total=None, *,
                    device: str | None = None, backend: str | None = "auto", **options) -> np.ndarray:
    """Full-resolution heights (n, n_steps) of arbitrary configurations (1-D arrays of equal length n, or scalars;
    drop height, K_total and the model options (MODEL_AXES keywords) default to the config's first value). The same
    engine as the sweep, no dedupe."""
    grid = points(config, lam=lam, delay_ms=delay_ms, freq_hz=freq_hz, duty=duty,
                  drop_height_m=config.drop_height_m[0] if drop_height_m is None else drop_height_m,
                  k_total=config.k_total[0] if k_total is None else k_total, **options)
    res = run(config.replace(settle_band_m=config.settle_band_m or 1.0), device=device,
              backend=backend, progress=False, dedupe=False, grid=grid, save=SaveAt(outputs=True))
    return res.outputs.heights


def viable_share(config: SweepConfig, viable_flat: np.ndarray) -> np.ndarray:
    """Share of viable configurations per (frequency, duty): shape (n_freq, n_duty) (full grids only)."""
    shape = config.grid_shape
    return np.asarray(viable_flat, bool).reshape(shape).mean(axis=tuple(range(len(shape) - 2)))


def dry_run_report(config: SweepConfig, *, device: str | None = None, backend: str | None = "auto",
                   n_devices: int | None = None, shard: tuple[int, int] | None = None, dedupe: bool = True) -> str:
    """What a sweep would do on this machine: grid, chunk plan, memory per chunk, estimated run time."""
    robot = get_robot(config.robot)
    check_release(config, robot)
    machine = select(device, backend, n_devices)
    lo, hi = shard_range(config.n_configs, shard)
    est = estimate(config, machine, robot=robot, flat_range=(lo, hi), dedupe=dedupe)
    refs = f"the first {est.n_references} rows are the λ = 1 reference pre-pass; " if est.n_references else ""
    return "\n".join([
        f"robot       {robot.name}",
        f"grid        {' x '.join(map(str, config.grid_shape))} ({', '.join(config.dims)}) = {config.n_configs} "
        f"configurations" + (f"; shard {shard[0]}/{shard[1]} = [{lo}, {hi})" if shard else ""),
        f"horizon     {config.duration_s:g} s at {config.timestep_s * 1e3:g} ms = {config.n_steps} steps",
        f"device      {machine.description}, backend {machine.backend}",
        f"simulations {est.n_runs} distinct of {hi - lo} configurations"
        + (f" ({hi - lo - est.n_runs} copy an identical neighbour)" if dedupe else " (--no-dedupe)"),
        f"chunks      {est.n_chunks} x {est.chunk_size} simulations ({refs}{est.padding_rows} padding rows)",
        f"memory      ≈ {est.chunk_size * est.bytes_per_config / len(machine.devices) / 2**20:.0f} MiB per device "
        f"per chunk ({est.bytes_per_config} B per configuration); the plan ≈ {est.host_bytes / 2**20:.0f} MiB of "
        "host memory",
        f"estimate    ≈ {est.simulation_s:.1f} s of simulation at {machine.throughput():.3g} configuration-steps/s "
        "(the leg's rate)" + (" (+ compile ≈ 10 s)" if machine.backend == "mjx" else ""),
    ])
