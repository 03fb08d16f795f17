"""What a sweep simulates, as rows of fixed-size chunks: the reference pre-pass, then one row per run of identical
configurations; the chunk size from the device and the robot. Host-only NumPy."""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ..core.config import ConfigError, SweepConfig
from ..core.grid import FlatGrid, flat_grid, run_starts
from ..robots import Robot


@dataclasses.dataclass(frozen=True)
class ChunkPlan:
    """Fixed-size chunks over the plan's rows."""

    total_rows: int
    chunk_size: int

    @property
    def n_chunks(self) -> int:
        return -(-self.total_rows // self.chunk_size)

    def rows(self, i: int) -> tuple[int, int]:
        return i * self.chunk_size, min((i + 1) * self.chunk_size, self.total_rows)


PLAN_BYTES_PER_CONFIG = 400  # host memory the plan takes per configuration of the grid (flat axes, run starts,
# reference pass; tracemalloc's peak over `estimate`: tests/test_plan.py)


def bytes_per_config(n_steps: int, robot: Robot, history_len: int = 0) -> int:
    """Device memory per configuration in a chunk: the kept height trajectory, the controller's two ring buffers of
    `history_len` samples, and XLA's working set (the leg: 18.2 KB measured in all at 2000 steps by `mjxsweep bench`,
    ≈ 10 KB besides the trajectory; 12 KB is a margin)."""
    itemsize = 8 if jax.config.jax_enable_x64 else 4
    return 4 * n_steps + 2 * itemsize * history_len + robot.working_set_bytes


def check_plan_memory(n_configs: int) -> None:
    """Refuse, before anything is allocated, a grid whose plan alone would not fit the host's available memory."""
    need = n_configs * PLAN_BYTES_PER_CONFIG
    free = available_memory()
    if free is not None and need > free:
        raise ConfigError(f"max_configs: planning {n_configs} configurations takes ≈ {need / 2**30:.1f} GiB of host "
                          f"memory, more than the {free / 2**30:.1f} GiB available; use coarser axes")


def available_memory() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is no such file)."""
    try:
        with open("/proc/meminfo") as fh:
            return next(int(line.split()[1]) * 1024 for line in fh if line.startswith("MemAvailable:"))
    except (OSError, StopIteration, ValueError):
        return None


def auto_chunk_limit(device: jax.Device, n_steps: int, robot: Robot, history_len: int = 0) -> int:
    """Largest chunk for this device: on a GPU the robot's fastest chunk or half the free memory over the bytes per
    configuration, whichever is smaller; on a CPU the robot's fixed size that keeps the caches warm."""
    if device.platform == "cpu":
        return robot.cpu_chunk
    stats = device.memory_stats() or {}
    free = stats.get("bytes_limit", 0) - stats.get("bytes_in_use", 0)
    if free <= 0:
        return 16_384
    return int(max(256, min(robot.gpu_chunk, 0.5 * free // bytes_per_config(n_steps, robot, history_len))))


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
    """What a sweep simulates, as rows: first the reference pre-pass (row r < n_refs: reference r), then one row
    per run of identical configurations (grid.run_starts) of the flat range [lo, hi) of `grid`."""

    grid: FlatGrid
    chunks: ChunkPlan
    run_starts: np.ndarray  # (n_runs,) flat index of each run's first configuration
    hi: int
    refs: FlatGrid | None  # the λ = 1 reference runs (None: the band is absolute, no pre-pass)
    ref_of: np.ndarray | None  # (n_configs,) reference of each configuration (None: all use reference 0)

    @property
    def history_len(self) -> int:
        """The ring-buffer length its chunk program is built with."""
        return plan_history_len(self.grid, self.refs)

    @property
    def n_refs(self) -> int:
        return 0 if self.refs is None else self.refs.size

    @property
    def n_runs(self) -> int:
        return int(self.run_starts.shape[0])

    def flat_range(self, i: int) -> tuple[int, int]:
        """Flat configurations [start, stop) that chunk i covers (empty for a chunk of references only)."""
        start, stop = self.chunks.rows(i)
        a, b = max(start - self.n_refs, 0), max(stop - self.n_refs, 0)
        edge = lambda run: int(self.run_starts[run]) if run < self.n_runs else self.hi
        return (edge(a), edge(b)) if b > a else (edge(a), edge(a))

    def run_of(self, flat: np.ndarray) -> np.ndarray:
        """Run index of flat configurations."""
        return np.searchsorted(self.run_starts, flat, side="right") - 1

    def _first_configs(self, rows: np.ndarray) -> np.ndarray:
        """Flat index of the first configuration of each run row (reference rows give run 0's, unused)."""
        return self.run_starts[np.clip(rows - self.n_refs, 0, self.n_runs - 1)] if self.n_runs else rows

    def row_points(self, rows: np.ndarray) -> FlatGrid:
        """The configurations of plan rows (references first)."""
        grid = self.grid.take(self._first_configs(rows))
        if not self.n_refs:
            return grid
        refs = self.refs.take(np.clip(rows, 0, self.n_refs - 1))
        is_ref = rows < self.n_refs
        return refs.where(is_ref, grid)

    def references_of(self, rows: np.ndarray) -> np.ndarray:
        """Reference index of plan rows (a reference row is its own)."""
        is_ref = rows < self.n_refs
        flat = self._first_configs(rows)
        of = np.zeros_like(flat) if self.ref_of is None else self.ref_of[flat]
        return np.where(is_ref, rows, of)


ACTIVE_LAW = ("active_gain", "active_kd_nms")  # options that act only through the motor (off at λ = 1)


def reference_pass(config: SweepConfig, grid: FlatGrid) -> tuple[FlatGrid | None, np.ndarray | None]:
    """The λ = 1 runs the verdict needs: one per distinct model (drop height, K_total, the model options but the
    active law's, which a λ = 1 run does not use) of the grid, each the nominal model (sample −1: no model
    spread), and each configuration's index among them (None when
    all share reference 0). None, None for an absolute band."""
    if config.settle_band_m > 0:
        return None, None
    key = grid.model_key(skip=ACTIVE_LAW)
    if (key == key[:1]).all():
        first, ref_of = np.zeros(1, np.int64), None
    else:
        _, first, ref_of = np.unique(key, axis=0, return_index=True, return_inverse=True)
        ref_of = ref_of.reshape(-1).astype(np.int32)
    n = first.size
    ones = np.ones(n, np.int32)
    models = grid.take(first)
    passive = {k: v for k, v in models.options.items() if k not in ACTIVE_LAW}
    return dataclasses.replace(models, lam=np.ones(n, np.float32), delay_steps=np.zeros(n, np.int32),
                               period_steps=ones, on_steps=ones, options=passive,
                               sample=np.full(n, -1, np.int32)), ref_of


def plan_history_len(grid: FlatGrid, refs: FlatGrid | None) -> int:
    """The ring-buffer length the chunk program is built with (the grid's, or the reference pass's if longer)."""
    return grid.history_len if refs is None else max(grid.history_len, refs.history_len)


def make_plan(config: SweepConfig, robot: Robot, devices: list[jax.Device], grid: FlatGrid | None = None,
              flat_range: tuple[int, int] | None = None, *, dedupe: bool = True) -> SweepPlan:
    """The plan of flat range [lo, hi) (default: all) of `grid` (default: the config's product grid): with
    `dedupe`, one simulation per run of identical neighbouring configurations, else one per configuration.

    With several devices the chunk is a multiple of their number and the memory limit applies per device.
    """
    if grid is None:
        check_plan_memory(config.n_configs)
        grid = flat_grid(config)
    lo, hi = flat_range or (0, grid.size)
    starts = run_starts(grid, lo, hi) if dedupe else np.arange(lo, hi, dtype=np.int64)
    refs, ref_of = reference_pass(config, grid)
    limit = auto_chunk_limit(devices[0], config.n_steps, robot, plan_history_len(grid, refs)) * len(devices)
    n_refs = 0 if refs is None else refs.size
    chunks = chunk_plan(len(starts) + n_refs, config.chunk, limit, multiple=len(devices))
    if chunks.chunk_size < n_refs:  # the pre-pass must fit the first chunk
        chunks = chunk_plan(len(starts) + n_refs, n_refs, limit, multiple=len(devices))
    return SweepPlan(grid=grid, chunks=chunks, run_starts=starts, hi=hi, refs=refs, ref_of=ref_of)
