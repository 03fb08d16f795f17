"""Grid axes (or a list of points) -> a flat batch of per-configuration values, delays and periods in whole
physics steps; the runs of identical neighbours; shards of the flat range.

Flat index order is C order over `config.dims` (the sample index when samples > 1, drop_height_m, k_total and the
model options when swept, then lam, delay, freq, duty), so `flat.reshape(config.grid_shape)` restores the axes.
"""

from __future__ import annotations

import dataclasses
import math
import warnings

import numpy as np

from .config import MODEL_AXES, ConfigError, SweepConfig


def _steps(seconds: np.ndarray, dt: float) -> np.ndarray:
    return np.floor(np.asarray(seconds) / dt + 0.5).astype(np.int32)


WARN_EACH = 5  # rounded values named one by one; the rest in one line


def period_steps(freq_hz: np.ndarray, dt: float) -> np.ndarray:
    """Control period (whole physics steps) of each frequency; warns for each that had to be rounded (WARN_EACH)."""
    freq_hz = np.asarray(freq_hz, dtype=float)
    steps = np.maximum(_steps(1.0 / freq_hz, dt), 1)
    rounded = [(f, n) for f, n in zip(freq_hz.ravel(), steps.ravel())
               if not math.isclose(n * dt, 1.0 / f, rel_tol=1e-9, abs_tol=1e-12)]
    for f, n in rounded[:WARN_EACH]:
        warnings.warn(f"freq_hz: {f:g} Hz has a period of {1e3 / f:g} ms, not a whole number of "
                      f"{dt * 1e3:g} ms physics steps; rounded to {n} steps = {1.0 / (n * dt):g} Hz", stacklevel=2)
    if len(rounded) > WARN_EACH:
        warnings.warn(f"freq_hz: {len(rounded) - WARN_EACH} more frequencies rounded to whole-step periods",
                      stacklevel=2)
    return steps


def delay_steps(delay_s: np.ndarray, dt: float) -> np.ndarray:
    """Delays rounded to whole physics steps; warns for each that had to be rounded (WARN_EACH)."""
    delay_s = np.asarray(delay_s, dtype=float)
    steps = _steps(delay_s, dt)
    rounded = [(d, n) for d, n in zip(delay_s.ravel(), steps.ravel())
               if not math.isclose(n * dt, d, rel_tol=1e-9, abs_tol=1e-12)]
    for d, n in rounded[:WARN_EACH]:
        warnings.warn(f"delay_ms: {d * 1e3:g} ms is not a whole number of {dt * 1e3:g} ms physics steps; "
                      f"rounded to {n} steps = {n * dt * 1e3:g} ms", stacklevel=2)
    if len(rounded) > WARN_EACH:
        warnings.warn(f"delay_ms: {len(rounded) - WARN_EACH} more delays rounded to whole physics steps", stacklevel=2)
    return steps


def on_steps(period: np.ndarray, duty: np.ndarray, min_on_s: float, dt: float) -> np.ndarray:
    """Motor window a = max(min_on, duty/f) in whole steps, never longer than the period."""
    on = np.maximum(_steps(min_on_s, dt), _steps(np.asarray(duty) * np.asarray(period) * dt, dt))
    return np.clip(on, 1, period).astype(np.int32)


@dataclasses.dataclass(frozen=True)
class FlatGrid:
    """Per-configuration parameters of the whole grid, each of shape (n_configs,), C order over the axes."""

    lam: np.ndarray  # (n,) float32 passive fraction
    delay_steps: np.ndarray  # (n,) int32
    period_steps: np.ndarray  # (n,) int32
    on_steps: np.ndarray  # (n,) int32
    drop_height_m: np.ndarray  # (n,) float64 (MuJoCo C starts from it exactly; MJX from its float32)
    k_total: np.ndarray  # (n,) float32, Nm/rad
    options: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)  # MODEL_AXES -> (n,) float32; NaN =
    # the MJCF's value; a missing key = its config default (see option())
    sample: np.ndarray | None = None  # (n,) int32 sample index of each drop (None: all 0); −1: the nominal model
    # (the λ = 1 references: no model spread is drawn)

    def sample_index(self) -> np.ndarray:
        """(n,) int32 sample index of each row (0 where none was given)."""
        return np.zeros(self.size, np.int32) if self.sample is None else self.sample

    def option(self, name: str) -> np.ndarray:
        """(n,) float32 values of a model option (NaN = the MJCF's)."""
        if name in self.options:
            return self.options[name]
        return np.full(self.size, OPTION_DEFAULTS[name], np.float32)

    @property
    def size(self) -> int:
        return int(self.lam.shape[0])

    def take(self, rows: np.ndarray) -> FlatGrid:
        pick = lambda v: None if v is None else v[rows]  # an absent sample column stays absent
        return FlatGrid(**{f.name: pick(getattr(self, f.name)) for f in dataclasses.fields(self) if f.name != "options"},
                        options={k: v[rows] for k, v in self.options.items()})

    def where(self, mask: np.ndarray, other: FlatGrid) -> FlatGrid:
        """Rows of self where `mask`, else of `other` (same length)."""
        keys = set(self.options) | set(other.options)
        both_none = self.sample is None and other.sample is None
        return FlatGrid(**{f.name: np.where(mask, getattr(self, f.name), getattr(other, f.name))
                           for f in dataclasses.fields(self) if f.name not in ("options", "sample")},
                        options={k: np.where(mask, self.option(k), other.option(k)) for k in sorted(keys)},
                        sample=None if both_none else np.where(mask, self.sample_index(), other.sample_index()))

    def with_samples(self, n: int) -> FlatGrid:
        """Each row repeated as samples 0 .. n − 1, sample-major (row r of sample s at s·size + r), as the product
        grid orders them."""
        g = self.take(np.tile(np.arange(self.size), n))
        return dataclasses.replace(g, sample=np.repeat(np.arange(n, dtype=np.int32), self.size))

    def cell_hash(self) -> np.ndarray:
        """(n,) uint32 of each row's values (λ, the three step counts, drop height, K_total, every model option): the
        same cell hashes the same in any grid, chunk, shard or backend; the draws are keyed by it and the sample
        index (not part of the hash). At λ = 1 the motor is off, so the controller's timing is left out (as
        run_starts leaves it out): every λ = 1 cell of one model draws the same spreads."""
        motor_off = self.lam == 1.0
        cols = [self.lam.astype(np.float32).view(np.uint32).astype(np.uint64),
                *(np.where(motor_off, 0, getattr(self, k)).astype(np.int64).astype(np.uint64)
                  for k in ("delay_steps", "period_steps", "on_steps")),
                self.drop_height_m.astype(np.float64).view(np.uint64), self.k_total.astype(np.float32).view(
                    np.uint32).astype(np.uint64),
                *(np.nan_to_num(self.option(k), nan=-1.0).astype(np.float32).view(np.uint32).astype(np.uint64)
                  for k in MODEL_AXES)]
        h = np.full(self.size, 0x9E3779B97F4A7C15, np.uint64)
        with np.errstate(over="ignore"):
            for c in cols:  # splitmix64 over the columns
                h = h ^ (c + np.uint64(0x9E3779B97F4A7C15) + (h << np.uint64(6)) + (h >> np.uint64(2)))
                h = (h ^ (h >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
                h = (h ^ (h >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
                h = h ^ (h >> np.uint64(31))
        return (h & np.uint64(0xFFFFFFFF)).astype(np.uint32)

    def model_key(self, skip: tuple[str, ...] = ()) -> np.ndarray:
        """(n, m) float64 of everything that sets the simulated model besides λ and the controller timing: the drop
        height, K_total and the model options but `skip` (NaN, the MJCF's value, encoded as -1)."""
        cols = [self.drop_height_m, self.k_total.astype(np.float64)] + [self.option(k).astype(np.float64)
                                                                       for k in MODEL_AXES if k not in skip]
        return np.nan_to_num(np.stack(cols, axis=1), nan=-1.0)

    @property
    def history_len(self) -> int:
        """Ring-buffer length (static) covering the longest delay plus the longest hold, rounded up to a power of
        two (at least 128): grids whose delays differ but fit the same bucket share one compiled program."""
        return history_bucket(int(self.delay_steps.max() + self.period_steps.max() + 1))


def history_bucket(needed: int) -> int:
    return max(128, 1 << (needed - 1).bit_length())


def _option_value(config: SweepConfig, name: str) -> float:
    values = getattr(config, name)
    return float(values[0]) if values else np.nan


OPTION_DEFAULTS = {k: _option_value(SweepConfig(), k) for k in MODEL_AXES}  # the config's defaults (NaN: the MJCF's)


def points(config: SweepConfig, *, lam, delay_ms, freq_hz, duty, drop_height_m, k_total, **options) -> FlatGrid:
    """A flat batch of arbitrary configurations (1-D arrays of equal length, or scalars). Model options (MODEL_AXES
    names) default to the config's first value (NaN: the MJCF's)."""
    dt = config.timestep_s
    unknown = set(options) - set(MODEL_AXES)
    if unknown:
        raise ConfigError(f"{sorted(unknown)[0]}: not a model option; known: {', '.join(MODEL_AXES)}")
    opts = {k: options.get(k, _option_value(config, k)) for k in MODEL_AXES}
    lam, delay_ms, freq_hz, duty, drop, k, *opt = np.broadcast_arrays(*(np.atleast_1d(np.asarray(x, float)) for x in (
        lam, delay_ms, freq_hz, duty, drop_height_m, k_total, *opts.values())))
    per = period_steps(freq_hz, dt)
    return FlatGrid(lam=lam.astype(np.float32), delay_steps=delay_steps(delay_ms * 1e-3, dt).astype(np.int32),
                    period_steps=per.astype(np.int32), on_steps=on_steps(per, duty, config.min_on_ms * 1e-3, dt),
                    drop_height_m=drop.astype(np.float64), k_total=k.astype(np.float32),
                    options={n: v.astype(np.float32) for n, v in zip(opts, opt)})


def flat_grid(config: SweepConfig) -> FlatGrid:
    """Expand the axes into flat arrays (C order over config.dims)."""
    dt = config.timestep_s
    per_axis = {"lam": np.array(config.lam, np.float32), "delay_ms": delay_steps(np.array(config.delay_ms) * 1e-3, dt),
                "freq_hz": period_steps(np.array(config.freq_hz), dt), "duty": np.array(config.duty),
                "drop_height_m": np.array(config.drop_height_m, np.float64),
                "k_total": np.array(config.k_total, np.float32),
                "sample": np.arange(config.samples, dtype=np.int32)}
    per_axis |= {k: np.array(getattr(config, k) or (np.nan,), np.float32) for k in MODEL_AXES}
    mesh = dict(zip(config.dims, (m.ravel() for m in np.meshgrid(*(per_axis[a] for a in config.dims), indexing="ij"))))
    flat = lambda a: mesh[a] if a in mesh else np.full(config.n_configs, per_axis[a][0])
    per = flat("freq_hz").astype(np.int32)
    return FlatGrid(lam=flat("lam"), delay_steps=flat("delay_ms").astype(np.int32), period_steps=per,
                    on_steps=on_steps(per, flat("duty"), config.min_on_ms * 1e-3, dt),
                    drop_height_m=flat("drop_height_m"), k_total=flat("k_total"),
                    options={k: flat(k) for k in MODEL_AXES},
                    sample=flat("sample").astype(np.int32) if config.samples > 1 else None)


STORED = {"delay_ms": "delay_s"}  # axis name in the config -> in files (delays are stored in seconds)
AXIS_UNITS = {"lam": "1", "delay_s": "s", "freq_hz": "Hz", "duty": "1", "drop_height_m": "m", "k_total": "Nm/rad",
              "active_gain": "1", "active_kd_nms": "Nms/rad", "spring_one_way": "1", "knee_damping_nms": "Nms/rad",
              "floor_friction": "1", "floor_restitution": "1", "hip_servo_kp": "Nm/rad", "sample": "1"}


def axis_values(config: SweepConfig) -> dict[str, np.ndarray]:
    """The axis coordinates as stored, in config.dims order (delays in seconds after rounding to physics steps,
    frequencies after rounding)."""
    dt = config.timestep_s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # already warned in flat_grid
        values = {"delay_s": delay_steps(np.array(config.delay_ms) * 1e-3, dt) * dt,
                  "freq_hz": 1.0 / (period_steps(np.array(config.freq_hz), dt) * dt)}
    return {STORED.get(a, a): values.get(STORED.get(a, a), np.array(getattr(config, a), dtype=np.float64))
            for a in config.dims}


def run_starts(grid: FlatGrid, lo: int = 0, hi: int | None = None) -> np.ndarray:
    """Flat indices in [lo, hi) where a run of identical simulations begins; (n_runs,) int64, starting with lo.

    Two neighbouring configurations (C order) are the same simulation when their λ and whole-step delay, period and
    motor window agree: e.g. every duty at 1 kHz (the window is one step), or duties that round to the same window.
    At λ = 1 the motor is off (K_active = 0), so delay, rate and duty do not matter at all. The drop height,
    K_total, the model options and the sample index must agree too (two samples are two drops). The sweep
    simulates the first configuration of each run and copies its metrics to the rest of the run.
    """
    hi = grid.size if hi is None else hi
    motor_off = grid.lam[lo:hi] == 1.0
    key = np.concatenate([np.stack([grid.lam[lo:hi]] + [np.where(motor_off, 0, a[lo:hi]) for a in (
        grid.delay_steps, grid.period_steps, grid.on_steps)] + [grid.sample_index()[lo:hi]]),
        grid.model_key()[lo:hi].T])
    new = np.ones(hi - lo, bool)
    new[1:] = (key[:, 1:] != key[:, :-1]).any(axis=0)
    return lo + np.flatnonzero(new).astype(np.int64)


def shard_range(n_configs: int, shard: tuple[int, int] | None) -> tuple[int, int]:
    """Flat index range [lo, hi) of shard i of N (contiguous, sizes differing by at most one)."""
    if shard is None:
        return 0, n_configs
    i, n = shard
    if not (1 <= n <= n_configs and 0 <= i < n):
        raise ConfigError(f"shard: {i}/{n} is out of range; allowed: i/N with 0 <= i < N <= {n_configs} (the grid size)")
    return i * n_configs // n, (i + 1) * n_configs // n
