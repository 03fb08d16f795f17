"""The sweep: chunk plan, one jit(vmap(rollout)) per chunk size, the λ = 1 reference, results per chunk.

The λ = 1 reference run rides along as row 0 of the first chunk, so it costs no extra compile: each chunk
is simulated first (hip trajectories stay on the device), then summarised against the reference.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import os
import time
from pathlib import Path
from typing import Iterator, NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ._mjx import mjx
from .config import SweepConfig
from .controller import ControlParams
from .grid import FlatGrid, flat_grid, run_starts
from .metrics import Criteria
from .model import LegLayout, initial_qpos, leg_layout, load_model
from .program_cache import cache_dir as program_cache_dir, compiled_program, model_bytes
from .rollout import LegParams, RunOutput, RunSpec, rollout, run_metrics

BACKENDS = ("mjx", "native")
REFERENCE_KEY = "verdict_reference_m"  # stored with the reference: the final height (m) the verdicts were scored against
MAX_TRAJ_PER_CHUNK = 64  # static number of trajectory rows a chunk can return
TRAJ_STRIDE = RunSpec.traj_stride  # kept trajectories are decimated to every 10th physics step
CPU_MAX_CHUNK = 8192
GPU_MAX_CHUNK = 65_536  # the fastest chunk measured on an H100: 9.8·10⁷ cfg-steps/s, 8.4·10⁷ at 262 144 and 524 288
# (BENCHMARKS.md; MJX's com_pos gather costs 78 µs per step at 65 536 rows and 700 µs at 262 144)


@dataclasses.dataclass(frozen=True)
class Simulator:
    """Host-side preparation of one model for a given config: the MJX model, release state and static spec."""

    mj_model: mujoco.MjModel
    model: mjx.Model
    data0: mjx.Data
    layout: LegLayout
    spec: RunSpec


def prepare(config: SweepConfig, history_len: int, device: jax.Device | None = None) -> Simulator:
    """Load and place the model; the release pose has the knee at the spring's rest angle."""
    mj_model = load_model(config.model or None, timestep_s=config.timestep_s)
    layout = leg_layout(mj_model)
    mj_data = mujoco.MjData(mj_model)
    mj_data.qpos[:] = initial_qpos(mj_model, layout, config.drop_height_m, math.radians(config.knee_rest_deg))
    mujoco.mj_forward(mj_model, mj_data)
    model = mjx.put_model(mj_model, device=device)
    data0 = mjx.put_data(mj_model, mj_data, device=device)
    platform = (device or jax.devices()[0]).platform
    spec = RunSpec(layout=layout, n_steps=config.n_steps, history_len=history_len,
                   final_steps=max(1, int(round(config.final_window_s / config.timestep_s))), dt=config.timestep_s,
                   unroll_line_search=platform != "cpu")
    return Simulator(mj_model=mj_model, model=model, data0=data0, layout=layout, spec=spec)


def leg_params(config: SweepConfig, lam: np.ndarray, delay: np.ndarray, period: np.ndarray, on: np.ndarray) -> LegParams:
    """Per-configuration parameters (arrays of shape (batch,)) for the traced rollout."""
    lam = np.asarray(lam, np.float32)
    f32 = lambda x: jnp.asarray(np.broadcast_to(np.float32(x), lam.shape))
    return LegParams(
        k_passive=jnp.asarray(lam * np.float32(config.k_total)),
        control=ControlParams(k_active=jnp.asarray((1.0 - lam) * np.float32(config.k_total)),
                              q_ref=f32(math.radians(config.knee_rest_deg)),
                              delay_steps=jnp.asarray(delay, jnp.int32), period_steps=jnp.asarray(period, jnp.int32),
                              on_steps=jnp.asarray(on, jnp.int32), torque_limit=f32(config.torque_limit_nm)))


@functools.partial(jax.jit, static_argnames=("spec",))
def simulate_chunk(model: mjx.Model, data0: mjx.Data, params: LegParams, spec: RunSpec) -> RunOutput:
    """Run a batch of configurations (params leaves of shape (batch,)); the outputs stay on the device."""
    return jax.vmap(rollout, in_axes=(None, None, 0, None))(model, data0, params, spec)


class Verdict(NamedTuple):
    """The inputs of the verdict (host scalars or traced float32; changing them does not recompile)."""

    settle_band: float  # half-width of the settling band, fraction of (drop height − reference final height)
    drop_height_m: float
    max_settling_s: float
    min_final_height_m: float
    reference_final_m: float  # final hip height of the λ = 1 reference; NaN: take it from row 0 of this chunk


@functools.partial(jax.jit, static_argnames=("spec",))
def summarize_chunk(out: RunOutput, verdict: Verdict, traj_rows: jax.Array, spec: RunSpec):
    """Metrics of a simulated chunk, the decimated hip trajectories of rows `traj_rows` (S,), and the reference's
    final height (m) that the verdict used. Everything on the device: no eager operation, so nothing to compile."""
    own = jnp.mean(out.heights[0, -spec.final_steps:])
    reference = jnp.where(jnp.isnan(verdict.reference_final_m), own, verdict.reference_final_m)
    criteria = Criteria(band_m=verdict.settle_band * (verdict.drop_height_m - reference),
                        max_settling_s=jnp.float32(verdict.max_settling_s),
                        min_final_height_m=jnp.float32(verdict.min_final_height_m))
    metrics = jax.vmap(run_metrics, in_axes=(0, None, None))(out, criteria, spec)
    traj = out.heights[traj_rows][:, spec.traj_stride - 1::spec.traj_stride]
    return metrics, traj, reference


@dataclasses.dataclass(frozen=True)
class ChunkPlan:
    """Fixed-size chunks over the extended row space: row 0 is the λ = 1 reference, row r ≥ 1 is grid config r − 1."""

    total_rows: int
    chunk_size: int

    @property
    def n_chunks(self) -> int:
        return -(-self.total_rows // self.chunk_size)

    def rows(self, i: int) -> tuple[int, int]:
        return i * self.chunk_size, min((i + 1) * self.chunk_size, self.total_rows)


def bytes_per_config(n_steps: int) -> int:
    """Device memory per configuration in a chunk: the kept hip trajectory plus XLA's working set (measured 18.2 KB
    in all at 2000 steps by `mjxsweep bench`, i.e. ≈ 10 KB besides the trajectory; 12 KB leaves a margin)."""
    return 4 * n_steps + 12 * 1024


def auto_chunk_limit(device: jax.Device, n_steps: int, per_config_bytes: int | None = None) -> int:
    """Largest chunk for this device: on a GPU half its free memory over the bytes per configuration (default: the
    leg's), on a CPU a fixed size that keeps the caches warm."""
    if device.platform == "cpu":
        return CPU_MAX_CHUNK
    per_config = per_config_bytes or bytes_per_config(n_steps)
    stats = device.memory_stats() or {}
    free = stats.get("bytes_limit", 0) - stats.get("bytes_in_use", 0)
    if free <= 0:
        return 16_384
    return int(max(256, min(GPU_MAX_CHUNK, 0.5 * free // per_config)))


def chunk_plan(total_rows: int, chunk: int, limit: int, multiple: int = 1) -> ChunkPlan:
    """Equal chunks of at most `chunk` (or `limit` when chunk = 0) rows, so the padding of the last one is small.

    The size is rounded up to a multiple of `multiple` (the device count). An automatic size is also rounded up to
    a bucket (2^k or 3·2^(k−1), at least 8; at most the limit), so that grids of similar size share one compiled
    program; the padding costs at most a third more rows, ≈ 5 % on the paper grid.
    """
    cap = chunk or limit
    n = -(-total_rows // cap)
    size = -(-total_rows // n)
    if not chunk:
        size = min(_bucket(size), max(size, limit // 8 * 8))
    size = -(-size // multiple) * multiple
    return ChunkPlan(total_rows=total_rows, chunk_size=size)


def _bucket(n: int) -> int:
    """The smallest 2^k or 3·2^(k−1) that is ≥ n (and ≥ 8)."""
    p = 1 << max(3, (n - 1).bit_length())
    return 3 * p // 4 if 3 * p // 4 >= max(n, 8) and p >= 8 else p


@dataclasses.dataclass(frozen=True)
class SweepPlan:
    """What a sweep simulates: chunks over extended rows (row 0 = the λ = 1 reference, row r ≥ 1 = run r − 1 of
    identical configurations, see grid.run_starts) of the flat range [lo, hi) of `grid`."""

    grid: FlatGrid
    chunks: ChunkPlan
    run_starts: np.ndarray  # (n_runs,) flat index of each run's first configuration
    hi: int

    @property
    def n_runs(self) -> int:
        return int(self.run_starts.shape[0])

    def flat_range(self, i: int) -> tuple[int, int]:
        """Flat configurations [start, stop) that chunk i covers."""
        start, stop = self.chunks.rows(i)
        edge = lambda run: int(self.run_starts[run]) if run < self.n_runs else self.hi
        return edge(max(start - 1, 0)), edge(stop - 1)

    def run_of(self, flat: np.ndarray) -> np.ndarray:
        """Run index of flat configurations."""
        return np.searchsorted(self.run_starts, flat, side="right") - 1


def plan_for(config: SweepConfig, devices: list[jax.Device], flat_range: tuple[int, int] | None = None, *,
             dedupe: bool = True) -> SweepPlan:
    """The sweep plan of flat range [lo, hi) (default: the whole grid): with `dedupe`, one simulation per run of
    identical neighbouring configurations, else one per configuration.

    With several devices the chunk is a multiple of their number and the memory limit applies per device.
    """
    lo, hi = flat_range or (0, config.n_configs)
    grid = flat_grid(config)
    starts = run_starts(grid, lo, hi) if dedupe else np.arange(lo, hi, dtype=np.int64)
    limit = auto_chunk_limit(devices[0], config.n_steps) * len(devices)
    return SweepPlan(grid=grid, chunks=chunk_plan(len(starts) + 1, config.chunk, limit, multiple=len(devices)),
                     run_starts=starts, hi=hi)


def pick_devices(name: str | None, n_devices: int | None = None) -> list[jax.Device]:
    """Devices of one platform: 'cpu', 'gpu' or None (JAX's default: the GPUs when visible); the first n or all."""
    try:
        devs = jax.devices() if name is None else jax.devices(name)
    except RuntimeError:
        raise ValueError(f"device: no {name!r} device is visible to JAX (available: {jax.devices()[0].platform})") from None
    if n_devices is not None:
        if not 1 <= n_devices <= len(devs):
            raise ValueError(f"n_devices: {n_devices} is out of range; allowed: 1 .. {len(devs)} ({devs[0].platform})")
        devs = devs[:n_devices]
    return devs


def pick_device(name: str | None) -> jax.Device:
    return pick_devices(name)[0]


def default_trajectory_rows(config: SweepConfig) -> np.ndarray:
    """Grid flat indices whose trajectories are kept: λ ≈ 0, .3, .5, .7, 1 × delay ≈ 0, 20, 40, 60 ms at the top rate and duty."""
    near = lambda axis, targets: sorted({int(np.argmin(np.abs(np.asarray(axis) - t))) for t in targets})
    il = near(config.lam, (0.0, 0.3, 0.5, 0.7, 1.0))
    idl = near(config.delay_ms, (0.0, 20.0, 40.0, 60.0))
    jf, jd = int(np.argmax(config.freq_hz)), int(np.argmax(config.duty))
    return np.array([np.ravel_multi_index((a, b, jf, jd), config.grid_shape) for a in il for b in idl], dtype=np.int64)


@dataclasses.dataclass
class ChunkResult:
    """Host copy of one finished chunk: grid flat indices [start, stop) and their metrics (each (stop − start,))."""

    index: int
    start: int
    stop: int
    metrics: dict[str, np.ndarray]
    trajectories: dict[int, np.ndarray]  # grid flat index -> decimated hip heights (m)


@dataclasses.dataclass
class SweepResult:
    config: SweepConfig
    metrics: dict[str, np.ndarray]  # flat (n_configs,) arrays, C order over (lam, delay, freq, duty)
    reference: dict[str, float]  # metrics of the λ = 1 reference run
    reference_trajectory: np.ndarray  # decimated hip heights (m) of the reference
    trajectories: dict[int, np.ndarray]
    traj_dt_s: float
    device: str
    timings: dict[str, float]
    chunk_size: int
    backend: str = "mjx"


def _grid_params(config: SweepConfig, grid: FlatGrid, rows: np.ndarray, run_starts: np.ndarray) -> LegParams:
    """LegParams for extended rows: row 0 = the reference (λ = 1, no delay, every step), row r = the first
    configuration of run r − 1."""
    g = run_starts[np.maximum(rows - 1, 0)]
    ref = rows == 0
    return leg_params(config, np.where(ref, 1.0, grid.lam[g]), np.where(ref, 0, grid.delay_steps[g]),
                      np.where(ref, 1, grid.period_steps[g]), np.where(ref, 1, grid.on_steps[g]))


def make_backend(config: SweepConfig, plan: SweepPlan, backend: str, devices: list[jax.Device]):
    """Callables `run` LegParams (chunk,) -> RunOutput and `summarize` (RunOutput, Verdict, rows) -> (metrics,
    trajectories) for the chosen backend, and the static RunSpec.

    'mjx' compiles both for the chunk size here (timed as compile); with several devices the configuration axis
    is sharded over a 1-D mesh ('batch') and the model is replicated. 'native' runs MuJoCo C.
    """
    if backend == "native":
        from .native import NativeBackend

        native = NativeBackend(config, plan.grid.history_len)
        return native, functools.partial(summarize_chunk, spec=native.spec), native.spec
    sim = prepare(config, plan.grid.history_len, devices[0])
    mesh = jax.sharding.Mesh(np.array(devices), ("batch",))
    batch = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec("batch"))
    replicated = jax.sharding.NamedSharding(mesh, jax.sharding.PartitionSpec())
    model, data0 = jax.device_put((sim.model, sim.data0), replicated)
    place = lambda params: jax.device_put(params, batch)
    rows = np.arange(plan.chunks.chunk_size) % plan.chunks.total_rows
    proto = place(_grid_params(config, plan.grid, rows, plan.run_starts))
    verdict = Verdict(*(jax.ShapeDtypeStruct((), jnp.float32) for _ in Verdict._fields))
    rows_shape = jax.ShapeDtypeStruct((MAX_TRAJ_PER_CHUNK,), jnp.int32)
    directory = program_cache_dir()
    if directory is not None and len(devices) == 1:  # exported programs on disk (program_cache): reruns skip tracing
        leaves, treedef = jax.tree_util.tree_flatten((model, data0))
        simulate = lambda leaves, p: simulate_chunk(*jax.tree_util.tree_unflatten(treedef, leaves), p, sim.spec)
        where = dict(key_parts=(model_bytes(sim.mj_model), sim.spec, treedef), device=devices[0], directory=directory)
        exe = compiled_program(simulate, (leaves, proto), name="leg-rollout", **where)
        summarize = compiled_program(functools.partial(summarize_chunk, spec=sim.spec),
                                     (exe.out_info, verdict, rows_shape), name="leg-summary", **where)
        return (lambda params: exe(leaves, place(params))), summarize, sim.spec
    exe = simulate_chunk.lower(model, data0, proto, sim.spec).compile()
    summarize = summarize_chunk.lower(exe.out_info, verdict, rows_shape, sim.spec).compile()
    return (lambda params: exe(model, data0, place(params))), summarize, sim.spec


def resolve_backend(name: str | None, device: jax.Device) -> str:
    """'auto' -> the fastest measured for the device (BENCHMARKS.md): MuJoCo C on a CPU, MJX on a GPU."""
    if name in (None, "auto"):
        return "native" if device.platform == "cpu" else "mjx"
    if name not in BACKENDS:
        raise ValueError(f"backend: {name!r} is not one of {', '.join(BACKENDS)}, auto")
    if name == "native" and device.platform != "cpu":
        raise ValueError("backend: 'native' (MuJoCo C) runs on the CPU; use --device cpu or --backend mjx")
    return name


def iter_chunks(config: SweepConfig, plan: SweepPlan, *, devices: list[jax.Device], traj_flat: np.ndarray,
                skip: set[int] = frozenset(), reference_final_m: float | None = None, timings: dict | None = None,
                backend: str = "mjx") -> Iterator[ChunkResult]:
    """Simulate the configurations of `plan` (from `plan_for`) chunk by chunk, skipping chunk indices in `skip`.

    The reference is chunk 0's row 0; when chunk 0 is skipped (resume), `reference_final_m` must be given.
    Chunk 0 also yields the reference as grid index −1. Yielded start/stop are grid flat indices. With MJX the next
    chunk is dispatched before the previous one is summarised and handed over, so the device never waits for the
    host (and an interrupted sweep loses at most the chunks in flight).
    """
    timings = timings if timings is not None else {}
    traj_flat = np.asarray(traj_flat, np.int64)
    reference = np.float32(np.nan if reference_final_m is None else reference_final_m)
    fixed = tuple(np.float32(x) for x in (config.settle_band, config.drop_height_m, config.max_settling_s,
                                          config.min_final_height_m))  # the verdict inputs other than the reference
    with jax.default_device(devices[0]):
        t0 = time.perf_counter()
        run, summarize, spec = make_backend(config, plan, backend, devices)
        timings["compile_s"] = timings.get("compile_s", 0.0) + time.perf_counter() - t0

        def finish(i: int, out: RunOutput) -> Iterator[ChunkResult]:
            nonlocal reference
            start, stop = plan.chunks.rows(i)
            f_start, f_stop = plan.flat_range(i)
            kept = traj_flat[(traj_flat >= f_start) & (traj_flat < f_stop)]
            rows = np.concatenate([[0] if start == 0 else [], plan.run_of(kept) + 1]).astype(np.int32) - start
            if rows.size > MAX_TRAJ_PER_CHUNK:
                raise ValueError(f"trajectories: at most {MAX_TRAJ_PER_CHUNK} kept trajectories per chunk")
            sel = np.zeros(MAX_TRAJ_PER_CHUNK, np.int32)
            sel[:rows.size] = rows
            metrics, traj, reference = summarize(out, Verdict(*fixed, reference), sel)
            reference = np.float32(reference)
            metrics = {k: np.asarray(v)[: stop - start] for k, v in metrics.items()}
            traj = np.asarray(traj)[:rows.size]
            if start == 0:  # peel off the reference row; REFERENCE_KEY: the exact value the verdicts use (resume)
                ref_metrics = {k: v[:1] for k, v in metrics.items()} | {REFERENCE_KEY: np.array([reference])}
                yield ChunkResult(index=-1, start=-1, stop=0, metrics=ref_metrics, trajectories={-1: traj[0]})
                metrics, traj = {k: v[1:] for k, v in metrics.items()}, traj[1:]
            runs = plan.run_of(np.arange(f_start, f_stop)) - max(start - 1, 0)  # expand runs to configurations
            yield ChunkResult(index=i, start=f_start, stop=f_stop, metrics={k: v[runs] for k, v in metrics.items()},
                              trajectories={int(f): traj[n] for n, f in enumerate(kept)})

        t1 = time.perf_counter()
        pending, n_simulated = None, 0
        for i in range(plan.chunks.n_chunks):
            if i in skip:
                continue
            if i != 0 and np.isnan(reference) and pending is None:
                raise ValueError("the reference run (chunk 0) must be done first, or its final height given")
            start, stop = plan.chunks.rows(i)
            n_simulated += stop - start
            rows = np.arange(start, start + plan.chunks.chunk_size if backend == "mjx" else stop)
            rows = np.where(rows < stop, rows, stop - 1)  # MJX: pad the last chunk by repeating its last row
            out = run(_grid_params(config, plan.grid, rows, plan.run_starts))  # MJX: asynchronous dispatch
            if pending is not None:
                yield from finish(*pending)
            pending = (i, out)
            if backend != "mjx":  # MuJoCo C has finished already: nothing to overlap, hand the chunk over now
                yield from finish(*pending)
                pending = None
        if pending is not None:
            yield from finish(*pending)
        timings["run_s"] = timings.get("run_s", 0.0) + time.perf_counter() - t1
        timings["n_simulated"] = timings.get("n_simulated", 0) + n_simulated


def run_sweep(config: SweepConfig, *, device: str | None = None, backend: str = "mjx", progress: bool = True,
              trajectories: np.ndarray | None = None, n_devices: int | None = None,
              dedupe: bool = True) -> SweepResult:
    """Run the whole grid in memory and return flat metrics (the CLI streams chunks to HDF5 instead).

    backend: 'mjx' (default here, any device), 'native' (MuJoCo C, CPU) or 'auto'. n_devices: how many devices
    of the platform to shard over (default: all visible). dedupe: simulate each run of identical neighbouring
    configurations once (grid.run_starts); False simulates every configuration.
    """
    from tqdm import tqdm

    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    traj_flat = default_trajectory_rows(config) if trajectories is None else np.asarray(trajectories, np.int64)
    timings: dict[str, float] = {}
    flat: dict[str, np.ndarray] = {}
    reference: dict[str, float] = {}
    ref_traj = np.zeros(0)
    kept: dict[int, np.ndarray] = {}
    plan = plan_for(config, devs, dedupe=dedupe)
    with tqdm(total=config.n_configs, unit="cfg", disable=not progress, desc="sweep") as bar:
        for chunk in iter_chunks(config, plan, devices=devs, traj_flat=traj_flat, timings=timings, backend=backend):
            if chunk.index == -1:
                reference = {k: v[0].item() for k, v in chunk.metrics.items()}
                ref_traj = chunk.trajectories[-1]
                continue
            for k, v in chunk.metrics.items():
                flat.setdefault(k, np.empty(config.n_configs, v.dtype))[chunk.start:chunk.stop] = v
            kept.update(chunk.trajectories)
            bar.update(chunk.stop - chunk.start)
    return SweepResult(config=config, metrics=flat, reference=reference, reference_trajectory=ref_traj,
                       trajectories=kept, traj_dt_s=config.timestep_s * TRAJ_STRIDE, device=describe_devices(devs),
                       timings=timings, chunk_size=plan.chunks.chunk_size, backend=backend)


# Measured configuration-steps per second (BENCHMARKS.md: 2-core CPU; one H100 in 65 536-row chunks, before the
# 2-step line search made the step faster still), for --dry-run only.
ESTIMATED_THROUGHPUT = {("cpu", "native"): 2.9e5, ("cpu", "mjx"): 2.6e5, ("gpu", "mjx"): 9.8e7}


def dry_run_report(config: SweepConfig, *, device: str | None = None, backend: str = "auto",
                   n_devices: int | None = None, shard: tuple[int, int] | None = None, dedupe: bool = True) -> str:
    """What a sweep would do on this machine: grid, chunk plan, memory per chunk, estimated run time."""
    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    lo, hi = shard_range(config.n_configs, shard)
    sweep = plan_for(config, devs, (lo, hi), dedupe=dedupe)
    plan = sweep.chunks
    rate = ESTIMATED_THROUGHPUT.get((devs[0].platform, backend), ESTIMATED_THROUGHPUT[("cpu", "mjx")]) * len(devs)
    steps = plan.n_chunks * plan.chunk_size * config.n_steps
    mem = plan.chunk_size * bytes_per_config(config.n_steps) / len(devs)
    return "\n".join([
        f"grid        {' x '.join(map(str, config.grid_shape))} = {config.n_configs} configurations"
        + (f"; shard {shard[0]}/{shard[1]} = [{lo}, {hi})" if shard else ""),
        f"horizon     {config.duration_s:g} s at {config.timestep_s * 1e3:g} ms = {config.n_steps} steps",
        f"device      {describe_devices(devs)}, backend {backend}",
        f"simulations {sweep.n_runs} distinct of {hi - lo} configurations"
        + (f" ({hi - lo - sweep.n_runs} copy an identical neighbour)" if dedupe else " (--no-dedupe)"),
        f"chunks      {plan.n_chunks} x {plan.chunk_size} simulations (row 0 of chunk 0 is the λ = 1 reference; "
        f"{plan.n_chunks * plan.chunk_size - sweep.n_runs - 1} padding rows)",
        f"memory      ≈ {mem / 2**20:.0f} MiB per device per chunk ({bytes_per_config(config.n_steps)} B per configuration)",
        f"estimate    ≈ {steps / rate:.1f} s of simulation at {rate:.3g} configuration-steps/s"
        + (" (+ compile ≈ 10 s)" if backend == "mjx" else ""),
    ])


def shard_range(n_configs: int, shard: tuple[int, int] | None) -> tuple[int, int]:
    """Flat index range [lo, hi) of shard i of N (contiguous, sizes differing by at most one)."""
    if shard is None:
        return 0, n_configs
    i, n = shard
    if not (1 <= n <= n_configs and 0 <= i < n):
        raise ValueError(f"shard: {i}/{n} is out of range; allowed: i/N with 0 <= i < N <= {n_configs} (the grid size)")
    return i * n_configs // n, (i + 1) * n_configs // n


def describe_devices(devices: list[jax.Device]) -> str:
    return describe_device(devices[0]) + (f" x {len(devices)}" if len(devices) > 1 else "")


def describe_device(device: jax.Device) -> str:
    kind = getattr(device, "device_kind", "") or ""
    if device.platform == "cpu":
        import os, platform
        return f"cpu ({platform.processor() or platform.machine()}, {os.cpu_count()} cores)"
    return f"{device.platform} ({kind})"


def sweep_to_file(config: SweepConfig, out: str | os.PathLike, *, device: str | None = None, backend: str = "auto",
                  resume: bool = False, force: bool = False, progress: bool = True,
                  trajectories: np.ndarray | None = None, n_devices: int | None = None,
                  shard: tuple[int, int] | None = None, dedupe: bool = True) -> dict:
    """Run the grid (or shard i of N of it), streaming each chunk into `<out>.partial`; rename it to `out` when done.

    With `resume`, chunks already marked done in the partial file are skipped. A shard's file holds only its
    configurations; `mjxsweep merge` joins the shard files. Returns a summary dict.
    """
    from tqdm import tqdm

    from .storage import PartialWriter, StorageError, check_writable

    out = Path(out)
    check_writable(out, force=force or resume)
    if resume and not partial_path_exists(out):
        raise StorageError(f"resume: no partial file {out}.partial to resume from")
    lo, hi = shard_range(config.n_configs, shard)
    devs = pick_devices(device, n_devices)
    backend = resolve_backend(backend, devs[0])
    traj_flat = default_trajectory_rows(config) if trajectories is None else np.asarray(trajectories, np.int64)
    writer = PartialWriter(out, config, resume=resume, shard=shard)
    timings: dict[str, float] = {}
    sweep = plan_for(config, devs, (lo, hi), dedupe=dedupe)
    plan = sweep.chunks
    try:
        done = writer.done
        ref = writer.reference
        skip = set()
        if ref is not None:
            for i in range(plan.n_chunks):
                start, stop = sweep.flat_range(i)
                if done[start:stop].all():
                    skip.add(i)
        todo = int((~done[lo:hi]).sum())
        started = time.perf_counter()
        with tqdm(total=hi - lo, initial=hi - lo - todo, unit="cfg", disable=not progress,
                  desc=f"sweep [{describe_devices(devs)}, {backend}]", dynamic_ncols=True) as bar:
            chunks = iter_chunks(config, sweep, devices=devs, traj_flat=traj_flat, skip=skip, timings=timings,
                                 reference_final_m=None if ref is None else
                                 ref["metrics"].get(REFERENCE_KEY, ref["metrics"]["final_height_m"]),
                                 backend=backend)
            for chunk in chunks:
                if chunk.index == -1:
                    writer.write_reference(chunk.metrics, chunk.trajectories[-1])
                    continue
                writer.write_chunk(chunk.start, chunk.stop, chunk.metrics, chunk.trajectories)
                _maybe_abort_for_tests(chunk.index)
                bar.update(chunk.stop - chunk.start)
        timings["wall_s"] = time.perf_counter() - started
        attrs = {"device": describe_devices(devs), "backend": backend, "timings": timings,
                 "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks, "traj_stride_steps": TRAJ_STRIDE}
        contents = writer.read_all()  # read once: for the summary and for the finished file
        metrics = contents[0]
        path = writer.finalize(attrs, traj_dt_s=config.timestep_s * TRAJ_STRIDE, contents=contents)
    except BaseException:
        if writer.fh.id.valid:
            writer.close()
        raise
    metrics = {k: v[lo:hi] for k, v in metrics.items()}
    return {"path": str(path), "device": describe_devices(devs), "backend": backend, "timings": timings,
            "chunk_size": plan.chunk_size, "n_chunks": plan.n_chunks, "metrics": metrics, "config": config,
            "shard": shard, "n_run": hi - lo}


def _maybe_abort_for_tests(chunk_index: int) -> None:
    """Kill this process (SIGKILL, no cleanup) after chunk N when MJXSWEEP_KILL_AFTER_CHUNK=N: the resume test's crash."""
    target = os.environ.get("MJXSWEEP_KILL_AFTER_CHUNK")
    if target is not None and chunk_index >= int(target):
        import signal

        os.kill(os.getpid(), signal.SIGKILL)


def partial_path_exists(out: Path) -> bool:
    from .storage import partial_path
    return partial_path(Path(out)).exists()


def viable_share(config: SweepConfig, viable_flat: np.ndarray) -> np.ndarray:
    """Share of viable configurations per (frequency, duty): shape (n_freq, n_duty) (full grids only)."""
    return np.asarray(viable_flat, bool).reshape(config.grid_shape).mean(axis=(0, 1))


def simulate_points(config: SweepConfig, lam, delay_ms, freq_hz, duty, device: str | None = None) -> np.ndarray:
    """Full-resolution hip heights (n, n_steps) of arbitrary configurations (1-D arrays of equal length n).

    Uses the same jitted rollout as the sweep; handy in notebooks, comparisons and tests.
    """
    from .grid import delay_steps, on_steps, period_steps

    dt = config.timestep_s
    per = period_steps(np.atleast_1d(np.asarray(freq_hz, float)), dt)
    dly = delay_steps(np.atleast_1d(np.asarray(delay_ms, float)) * 1e-3, dt)
    on = on_steps(per, np.atleast_1d(np.asarray(duty, float)), config.min_on_ms * 1e-3, dt)
    lam = np.atleast_1d(np.asarray(lam, np.float32))
    dev = pick_device(device)
    with jax.default_device(dev):
        sim = prepare(config, int(dly.max() + per.max() + 1), dev)
        out = simulate_chunk(sim.model, sim.data0, leg_params(config, lam, dly, per, on), sim.spec)
        return np.asarray(out.heights)
