"""Sweep configuration: one frozen dataclass, loaded from defaults, a TOML file and CLI flags, validated on the host.

Every check runs before anything is compiled, and a failure is one `ConfigError` naming the field,
the value and the allowed range (the CLI prints it as one line and exits with status 2).
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
from pathlib import Path
from typing import Any, Mapping

K_TOTAL_PAPER = 4680.0 * 0.0189**2  # Nm/rad: a 4680 N/m spring on a 0.0189 m pulley


class MjxsweepError(Exception):
    """A user error: the CLI prints it as one line and exits 2 (any other exception is a bug and keeps its traceback)."""


class ConfigError(MjxsweepError, ValueError):
    """Bad user input; the message names the field, the value and what is allowed."""


def _paper_lam() -> tuple[float, ...]:
    return tuple(round(0.05 * i, 10) for i in range(21))


def _paper_delay_ms() -> tuple[float, ...]:
    return tuple(5.0 * i for i in range(15))


@dataclasses.dataclass(frozen=True)
class GridAxes:
    """What is swept: the four axes of the paper, and the drop height and knee stiffness (leading grid dimensions
    when given several values). The default is the paper's single-leg grid, 21 λ × 15 delays × 5 rates × 3 duties."""

    lam: tuple[float, ...] = dataclasses.field(default_factory=_paper_lam)
    delay_ms: tuple[float, ...] = dataclasses.field(default_factory=_paper_delay_ms)
    freq_hz: tuple[float, ...] = (20.0, 50.0, 100.0, 250.0, 1000.0)
    duty: tuple[float, ...] = (0.25, 0.5, 1.0)
    k_total: tuple[float, ...] = (K_TOTAL_PAPER,)  # Nm/rad per knee, passive + active stiffness
    drop_height_m: tuple[float, ...] = (0.425,)  # height of the robot's height signal at release


@dataclasses.dataclass(frozen=True)
class ModelSettings:
    """The simulated model: robot and MJCF, horizon and physics step, the controller's bounds, and the model options
    (axes too, docs/quadruped_identification.md; () = the MJCF's own value)."""

    robot: str = "leg"  # a registered robot (mjxsweep.robots.ROBOTS)
    model: str = ""  # MJCF path; "" = the robot's shipped model
    duration_s: float = 2.0  # simulated time after release
    timestep_s: float = 0.001  # physics step; delays and control periods are rounded to whole steps
    min_on_ms: float = 1.0  # shortest motor window: a = max(min_on, duty / f)
    knee_rest_deg: float = 20.46  # spring rest angle q_d (knee flexion), calibrated by `mjxsweep calibrate`
    torque_limit_nm: float = 2.7  # motor torque bound at the joint (Solo: 9:1 belt, 0.025 Nm/A, 12 A)
    active_gain: tuple[float, ...] = (1.0,)  # active stiffness = active_gain · (1 − λ) · K_total (1: virtual spring)
    active_kd_nms: tuple[float, ...] = (0.0,)  # velocity gain D of the active law, −(1 − λ)·D·q̇_fb (delayed, sampled)
    spring_one_way: tuple[float, ...] = (0.0,)  # 1: the passive spring acts only while the knee flexes beyond q_d
    knee_damping_nms: tuple[float, ...] = ()  # knee joint damping (Nms/rad); () = the MJCF's
    floor_friction: tuple[float, ...] = ()  # sliding friction of the floor contact pairs; () = the MJCF's
    floor_restitution: tuple[float, ...] = ()  # coefficient of restitution of the floor pairs; () = the MJCF's
    hip_servo_kp: tuple[float, ...] = (0.0,)  # 0: hips follow −knee/2 by the MJCF's ideal equality; > 0: a PD servo
    hip_servo_kd_nms: float = 0.1  # the hip servo's velocity gain (its torque is bounded by torque_limit_nm)
    # The stochastic loop (core/loop_noise.py; all off by default, and then left out of to_dict and results files):
    delay_jitter_ms: float = 0.0  # per-sample delay jitter: the uniform half-width, or the normal σ (truncated at 3σ)
    jitter_dist: str = "uniform"  # "uniform" (every whole step of −J .. J) or "normal"
    sensor_noise_deg: float = 0.0  # σ of the Gaussian noise on the sampled knee angle
    encoder_resolution_deg: float = 0.0  # the sampled angle is rounded to this; 0: not quantised
    command_loss: float = 0.0  # probability that a sample's command is lost (the last one is held)
    seed: int = 0  # the draws of a cell come from this and the cell's own values
    # Model uncertainty, drawn once per drop (relative σ of a normal, truncated at 3σ; off by default):
    mass_spread: float = 0.0  # every body's mass and inertia
    k_total_spread: float = 0.0  # the knee stiffness K_total: the spring and the motor's gain alike (λ is kept)
    knee_rest_spread: float = 0.0  # the spring's rest angle q_d (the controller's set-point stays nominal)
    damping_spread: float = 0.0  # every joint's damping
    samples: int = 1  # independently drawn drops per cell: > 1 adds the outermost grid dimension `sample`


@dataclasses.dataclass(frozen=True)
class Verdict:
    """When a landing is viable: settled in the band by max_settling_s, and high enough at the end; `thresholds`
    holds the robot's own limits (Robot.thresholds: name -> value, e.g. the quadruped's tilt)."""

    settle_band: float = 0.02  # half-width of the settling band, fraction of (drop height - reference final height)
    settle_band_m: float = 0.0  # absolute half-width of the settling band (m); 0: settle_band, relative to the λ = 1
    # reference run (a reference pre-pass is simulated only when this is 0)
    max_settling_s: float = 0.7  # viable only if settled by then
    min_final_height_m: float = 0.3  # viable only if the final height is at least this
    final_window_s: float = 0.2  # the final height is the mean over this last window
    thresholds: tuple[tuple[str, float], ...] = ()  # the robot's own, sorted by name


@dataclasses.dataclass(frozen=True)
class Execution:
    """How a sweep runs; nothing here changes a result (the devices and backend are chosen at run time)."""

    chunk: int = 0  # configurations per device call; 0 = automatic
    max_configs: int = 10**8  # a larger grid is refused before anything is allocated (raise it on purpose)


@dataclasses.dataclass(frozen=True)
class Threshold:
    """A robot's own verdict limit (Robot.thresholds): its default and its allowed range."""

    default: float
    lo: float
    hi: float
    allowed: str  # e.g. "0 .. 180 degrees"
    description: str = ""


GROUPS = {"grid": GridAxes, "settings": ModelSettings, "verdict": Verdict, "execution": Execution}


@dataclasses.dataclass(frozen=True)
class SweepConfig:
    """Everything a sweep depends on, by concern: the grid, the model settings, the verdict and the execution.

    Every field reads flat as well (`config.lam`, `config.chunk`, a robot threshold such as
    `config.max_final_tilt_deg`); `to_dict` and `make_config` use the same flat keys as TOML files and results
    files. Axes are tuples; units are in the field names.
    """

    grid: GridAxes = dataclasses.field(default_factory=GridAxes)
    settings: ModelSettings = dataclasses.field(default_factory=ModelSettings)
    verdict: Verdict = dataclasses.field(default_factory=Verdict)
    execution: Execution = dataclasses.field(default_factory=Execution)

    def __getattr__(self, name: str) -> Any:
        group = GROUP_OF.get(name)  # called only when normal lookup fails: the groups themselves never get here
        if group is not None:
            return getattr(object.__getattribute__(self, group), name)
        limits = {} if name.startswith("_") else dict(object.__getattribute__(self, "verdict").thresholds)
        if name in limits:
            return limits[name]
        raise AttributeError(f"'SweepConfig' has no field {name!r}")

    @property
    def thresholds(self) -> dict[str, float]:
        """The robot's own verdict limits, name -> value."""
        return dict(self.verdict.thresholds)

    def replace(self, **flat: Any) -> SweepConfig:
        """A copy with flat fields replaced (not validated; make_config validates)."""
        groups = {g: {} for g in GROUPS}
        thresholds = self.thresholds
        for key, value in flat.items():
            if key in GROUP_OF:
                groups[GROUP_OF[key]][key] = value
            elif key in thresholds:
                thresholds[key] = value
            else:
                raise unknown_key_error(key, [*FIELDS, *thresholds])
        groups["verdict"]["thresholds"] = tuple(sorted(thresholds.items()))
        return SweepConfig(**{g: dataclasses.replace(getattr(self, g), **v) for g, v in groups.items()})

    @property
    def dims(self) -> tuple[str, ...]:
        """The grid's axes in order: drop_height_m, k_total and the model options when swept (outermost, so that
        identical neighbours still form runs), then lam, delay_ms, freq_hz, duty; `sample` first of all when
        samples > 1 (each sample is a copy of the whole grid, so a cell's samples lie one grid apart)."""
        return ("sample",) * (self.samples > 1) + tuple(a for a in EXTRA_AXES if len(getattr(self, a)) > 1) + AXES

    @property
    def grid_shape(self) -> tuple[int, ...]:
        return tuple(len(getattr(self, a)) for a in self.dims)

    def scalar(self, name: str) -> float:
        """The one value of an axis that a command needs as a single number (e.g. drop_height_m for calibrate)."""
        values = getattr(self, name)
        if len(values) != 1:
            raise ConfigError(f"{name}: this needs one value, got {len(values)} ({list(values)})")
        return values[0]

    @property
    def n_configs(self) -> int:
        return math.prod(self.grid_shape)

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.timestep_s))

    def any_on(self, keys: tuple[str, ...]) -> bool:
        """Whether any of these scalar settings is above 0 (an effect or a spread is on)."""
        return any(getattr(self, k) > 0 for k in keys)

    noisy_loop = property(lambda self: self.any_on(LOOP_EFFECTS),
                          doc="Whether the loop runs the stochastic controller (core/loop_noise.py).")
    spreads = property(lambda self: self.any_on(SPREADS),
                       doc="Whether a model spread is on (each drop draws its own mass, K_total, q_d or damping).")
    stochastic = property(lambda self: self.noisy_loop or self.spreads,
                          doc="Whether anything is drawn or quantised: a loop effect or a model spread.")
    random = property(lambda self: self.spreads or self.any_on(RANDOM_EFFECTS),
                      doc="Whether two drops of one cell can differ: a random loop effect (quantisation alone is "
                          "deterministic) or a model spread.")

    @property
    def sample(self) -> tuple[int, ...]:
        """The sample axis' values, 0 .. samples − 1 (a grid dimension when samples > 1)."""
        return tuple(range(self.samples))

    def to_dict(self, *, execution: bool = True) -> dict[str, Any]:
        """The flat keys and values (lists for axes), the robot's thresholds among them; `execution=False` leaves
        out what does not change a result (chunk, max_configs). The keys of what is drawn (STOCHASTIC_KEYS) only when
        something is, so a deterministic config reads (and hashes) as before they existed."""
        flat = {name: getattr(self, name) for name in FIELDS if (execution or GROUP_OF[name] != "execution")
                and (self.stochastic or name not in STOCHASTIC_KEYS)}
        flat |= self.thresholds
        return {k: list(v) if isinstance(v, tuple) else v for k, v in flat.items()}


AXES = ("lam", "delay_ms", "freq_hz", "duty")
LOOP_EFFECTS = ("delay_jitter_ms", "sensor_noise_deg", "encoder_resolution_deg", "command_loss")
LOOP_KEYS = (*LOOP_EFFECTS, "jitter_dist", "seed")
RANDOM_EFFECTS = ("delay_jitter_ms", "sensor_noise_deg", "command_loss")  # the loop effects that are drawn
SPREADS = ("mass_spread", "k_total_spread", "knee_rest_spread", "damping_spread")
STOCHASTIC_KEYS = (*LOOP_KEYS, *SPREADS, "samples")
MAX_SAMPLES = 100_000
JITTER_DISTS = ("uniform", "normal")
# (lo, hi, allowed) of the model options (axes; an empty tuple keeps the MJCF's value, only where the default is
# empty), then of the scalar settings and criteria.
LIMITS: dict[str, tuple[float, float, str]] = {
    "active_gain": (0.0, 100.0, "0 <= active_gain <= 100 (1 = the virtual spring (1 - lam) * k_total)"),
    "active_kd_nms": (0.0, 10.0, "0 <= active_kd_nms <= 10 Nms/rad"),
    "spring_one_way": (0.0, 1.0, "0 (two-way spring) or 1 (one-way)"),
    "knee_damping_nms": (0.0, 10.0, "0 <= knee_damping_nms <= 10 Nms/rad, or empty for the MJCF's"),
    "floor_friction": (0.0, 10.0, "0 <= floor_friction <= 10, or empty for the MJCF's"),
    "floor_restitution": (0.0, 0.95, "0 <= floor_restitution <= 0.95, or empty for the MJCF's"),
    "hip_servo_kp": (0.0, 1000.0, "0 (ideal hip equality) or 0 < hip_servo_kp <= 1000 Nm/rad"),
    "duration_s": (0.1, 600.0, "0.1 .. 600 s"),
    "min_on_ms": (0.0, 1000.0, "0 .. 1000 ms"),
    "knee_rest_deg": (0.0, 140.0, "0 .. 140 degrees of knee flexion"),
    "torque_limit_nm": (0.0, 1e4, "0 .. 1e4 Nm (use a large value for no bound)"),
    "delay_jitter_ms": (0.0, 100.0, "0 .. 100 ms"),
    "sensor_noise_deg": (0.0, 10.0, "0 .. 10 degrees"),
    "encoder_resolution_deg": (0.0, 10.0, "0 .. 10 degrees (0: not quantised)"),
    "command_loss": (0.0, 0.99, "0 .. 0.99 (a probability)"),
    "seed": (0, 2**31 - 1, "0 .. 2147483647 (an integer)"),
    **{k: (0.0, 0.3, "0 .. 0.3 (a relative σ: 0.05 is 5 %)") for k in SPREADS},
    "samples": (1, MAX_SAMPLES, f"1 .. {MAX_SAMPLES} drops per cell (an integer)"),
    "hip_servo_kd_nms": (0.0, 10.0, "0 .. 10 Nms/rad"),
    "settle_band": (0.0, 1.0, "0 < settle_band <= 1"),
    "settle_band_m": (0.0, 1.0, "0 (relative band) or 0 < settle_band_m <= 1 m"),
    "max_settling_s": (0.0, 600.0, "0 .. 600 s"),
    "min_final_height_m": (-10.0, 10.0, "-10 .. 10 m"),
    "final_window_s": (0.0, 600.0, "0 < final_window_s < duration_s"),
}
MODEL_AXES = {k: LIMITS[k] for k in ("active_gain", "active_kd_nms", "spring_one_way", "knee_damping_nms",
                                      "floor_friction", "floor_restitution", "hip_servo_kp")}
SCALAR_LIMITS = {k: v for k, v in LIMITS.items() if k not in MODEL_AXES}
# Axes that become (leading) grid dimensions only with several values, in this order.
EXTRA_AXES = ("drop_height_m", "k_total", *MODEL_AXES)

# Named grids. 'dense': λ step 0.01 × delay 1 ms × 15 frequencies 20–1000 Hz (roughly log-spaced, each a whole
# number of 1 ms steps) × duty 10–100 % = 101 × 71 × 15 × 10 = 1 075 650 configurations.
_DENSE_PERIODS_MS = (50, 40, 32, 25, 20, 16, 12, 10, 8, 6, 5, 4, 3, 2, 1)
PRESETS: dict[str, dict[str, Any]] = {
    "paper": {},
    "dense": {
        "lam": tuple(round(0.01 * i, 10) for i in range(101)),
        "delay_ms": tuple(float(i) for i in range(71)),
        "freq_hz": tuple(1000.0 / p for p in _DENSE_PERIODS_MS),
        "duty": tuple(round(0.1 * i, 10) for i in range(1, 11)),
    },
    # 'hardware': the paper's hardware grid (its section "Hardware experiments"): λ 0, 0.37, 0.67, 1 × delays 0, 10,
    # 20, 30, 50 ms × 10, 100, 1000 Hz = 60 configurations; every delay and period is a whole number of 1 ms steps
    # (nothing rounds). The paper gives no duty cycle for the hardware, so DC 100 % (plain sample-and-hold). Its
    # spring is the hardware's, which the paper calls one-directional (a tendon that extends the knee): one-way.
    "hardware": {
        "lam": (0.0, 0.37, 0.67, 1.0),
        "delay_ms": (0.0, 10.0, 20.0, 30.0, 50.0),
        "freq_hz": (10.0, 100.0, 1000.0),
        "duty": (1.0,),
        "spring_one_way": (1.0,),
    },
}
# flat key -> its field, and the group that holds it (the order of to_dict)
FIELDS = {f.name: f for g in GROUPS.values() for f in dataclasses.fields(g) if f.name != "thresholds"}
GROUP_OF = {f.name: name for name, g in GROUPS.items() for f in dataclasses.fields(g) if f.name != "thresholds"}
# Keys the generic config held before each robot owned its thresholds: results files of that time store them for
# every robot, so a robot that does not declare one ignores it.
SHARED_THRESHOLDS_BEFORE = ("max_final_tilt_deg", "knee_limit_margin_deg", "base_contact_clearance_m")


def _range_error(name: str, value: Any, allowed: str) -> ConfigError:
    return ConfigError(f"{name}: {value!r} is out of range; allowed: {allowed}")


def _check_axis(name: str, values: tuple[float, ...], lo: float, hi: float, *, lo_open=False, allowed: str) -> None:
    if len(values) == 0:
        raise ConfigError(f"{name}: the axis is empty; give at least one value ({allowed})")
    for v in values:
        bad = not math.isfinite(v) or v > hi or (v <= lo if lo_open else v < lo)
        if bad:
            raise _range_error(name, v, allowed)
    if len(set(values)) != len(values):
        raise ConfigError(f"{name}: values must be distinct, got {list(values)}")


def validate(config: SweepConfig) -> SweepConfig:
    """Raise ConfigError for the first invalid field; return the config unchanged otherwise."""
    dt = config.timestep_s
    if not (math.isfinite(dt) and 1e-5 <= dt <= 0.01):
        raise _range_error("timestep_s", dt, "1e-5 .. 0.01 s")
    _check_axis("lam", config.lam, 0.0, 1.0, allowed="0 <= lam <= 1")
    _check_axis("delay_ms", config.delay_ms, 0.0, 1000.0, allowed="0 <= delay_ms <= 1000 ms, finite")
    _check_axis("freq_hz", config.freq_hz, 0.0, 1.0 / dt, lo_open=True,
                allowed=f"0 < freq_hz <= {1.0 / dt:g} Hz (the physics rate, 1/timestep_s)")
    _check_axis("duty", config.duty, 0.0, 1.0, lo_open=True, allowed="0 < duty <= 1 (a fraction, 0.25 not 25)")
    _check_axis("drop_height_m", config.drop_height_m, 0.05, 10.0, allowed="0.05 .. 10 m")
    _check_axis("k_total", config.k_total, 0.0, 1e4, lo_open=True, allowed="0 < k_total <= 1e4 Nm/rad")
    for name, (lo, hi, allowed) in MODEL_AXES.items():
        values = getattr(config, name)
        if values or FIELDS[name].default != ():  # empty = the MJCF's value, where that is the default
            _check_axis(name, values, lo, hi, allowed=allowed)
    if any(v not in (0.0, 1.0) for v in config.spring_one_way):
        raise _range_error("spring_one_way", next(v for v in config.spring_one_way if v not in (0.0, 1.0)),
                           MODEL_AXES["spring_one_way"][2])
    for name, (lo, hi, allowed) in SCALAR_LIMITS.items():
        v = getattr(config, name)
        if not (isinstance(v, (int, float)) and math.isfinite(v) and lo <= v <= hi):
            raise _range_error(name, v, allowed)
    if config.jitter_dist not in JITTER_DISTS:
        raise ConfigError(f"jitter_dist: {config.jitter_dist!r} is not one of {', '.join(JITTER_DISTS)}")
    if config.samples > 1 and not config.random:
        raise ConfigError(f"samples: {config.samples} samples of a sweep without draws are {config.samples} identical "
                          f"drops (quantisation alone draws nothing); turn on a random loop effect "
                          f"({', '.join(RANDOM_EFFECTS)}) or a model spread ({', '.join(SPREADS)}), or use samples = 1")
    if not 0 < config.final_window_s < config.duration_s:
        raise _range_error("final_window_s", config.final_window_s, f"0 < final_window_s < duration_s ({config.duration_s} s)")
    if config.settle_band <= 0:
        raise _range_error("settle_band", config.settle_band, "0 < settle_band <= 1")
    if min(config.freq_hz) * config.duration_s < 1.0:  # also keeps every period's step count far inside int32
        raise _range_error("freq_hz", min(config.freq_hz), f"{1.0 / config.duration_s:g} <= freq_hz <= {1.0 / dt:g} Hz "
                           f"(a control period of at most duration_s = {config.duration_s:g} s)")
    if max(config.delay_ms) / 1e3 >= config.duration_s:
        raise _range_error("delay_ms", max(config.delay_ms), f"delays shorter than duration_s ({config.duration_s} s)")
    if not (isinstance(config.chunk, int) and 0 <= config.chunk <= 10**8):
        raise _range_error("chunk", config.chunk, "0 (automatic) or 1 .. 1e8 configurations")
    if not (isinstance(config.max_configs, int) and 1 <= config.max_configs <= 10**12):
        raise _range_error("max_configs", config.max_configs, "1 .. 1e12 configurations")
    if config.n_configs > config.max_configs:
        raise ConfigError(f"grid: {' x '.join(map(str, config.grid_shape))} = {config.n_configs} configurations is more "
                          f"than max_configs = {config.max_configs}; pass --max-configs {config.n_configs} to allow it")
    if not (isinstance(config.robot, str) and config.robot):
        raise ConfigError(f"robot: {config.robot!r} is not a robot name")
    if config.model and not Path(config.model).is_file():
        raise ConfigError(f"model: file {config.model!r} does not exist")
    return config


def _coerce(name: str, value: Any) -> Any:
    """Convert a TOML/CLI value to the field's type, or raise a ConfigError naming the field."""
    default = FIELDS[name].default
    if name in AXES or name in EXTRA_AXES:
        seq = value if isinstance(value, (list, tuple)) else [value]
        if any(isinstance(v, bool) for v in seq):  # TOML true is not the number 1
            raise ConfigError(f"{name}: expected a list of numbers, got {value!r}")
        try:
            return tuple(float(v) for v in seq)
        except (TypeError, ValueError):
            raise ConfigError(f"{name}: expected a list of numbers, got {value!r}") from None
    if isinstance(default, str):
        if not isinstance(value, str):
            raise ConfigError(f"{name}: expected a string, got {value!r}")
        return value
    if isinstance(default, int) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{name}: expected an integer, got {value!r}")
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{name}: expected a number, got {value!r}")
    return float(value)


def unknown_key_error(key: str, known: list[str] | None = None) -> ConfigError:
    known = known if known is not None else list(FIELDS)
    hint = difflib.get_close_matches(key, known, n=1)
    return ConfigError(f"{key}: unknown key" + (f"; did you mean {hint[0]!r}?" if hint else f"; known keys: {', '.join(known)}"))


def make_config(overrides: dict[str, Any] | None = None, base: SweepConfig | None = None, *,
                thresholds: Mapping[str, Threshold] | None = None) -> SweepConfig:
    """A validated config: `base` (default: the paper's) with `overrides` (flat keys) applied.

    thresholds: the robot's own verdict limits (Robot.thresholds; `mjxsweep.make_config` passes the robot's): each
    takes its default unless `base` or `overrides` set it, and is checked against its range. Without them only the
    base's thresholds can be changed. Unknown keys are rejected, except the shared thresholds of older files
    (SHARED_THRESHOLDS_BEFORE), which a robot that does not declare them ignores.
    """
    base = base or SweepConfig()
    kept = base.thresholds if (overrides or {}).get("robot", base.robot) == base.robot else {}
    spec = dict(thresholds) if thresholds is not None else {
        k: Threshold(v, -math.inf, math.inf, "a finite number") for k, v in kept.items()}
    limits = {k: float(kept.get(k, t.default)) for k, t in spec.items()}
    values = {}
    for key, value in (overrides or {}).items():
        if key in FIELDS:
            values[key] = _coerce(key, value)
        elif key in spec:
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ConfigError(f"{key}: expected a number, got {value!r}")
            limits[key] = float(value)
        elif key not in SHARED_THRESHOLDS_BEFORE:
            raise unknown_key_error(key, [*FIELDS, *spec])
    for key, v in limits.items():
        t = spec[key]
        if not (math.isfinite(v) and t.lo <= v <= t.hi):
            raise _range_error(key, v, t.allowed)
    config = base.replace(**values)
    verdict = dataclasses.replace(config.verdict, thresholds=tuple(sorted(limits.items())))
    return validate(dataclasses.replace(config, verdict=verdict))


def read_toml(path: str | Path, field: str) -> dict[str, Any]:
    """Parse a TOML file; a missing or malformed file is a ConfigError naming `field`."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ConfigError(f"{field}: file {str(path)!r} does not exist") from None
    except IsADirectoryError:
        raise ConfigError(f"{field}: {path} is a directory, not a TOML file") from None
    except OSError as err:
        raise ConfigError(f"{field}: cannot read {path}: {err.strerror or err}") from None
    except UnicodeDecodeError:
        raise ConfigError(f"{field}: {path} is not a text file (TOML is UTF-8 text)") from None
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"{field}: {path} is not valid TOML: {err}") from None


def load_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML config file into a dict of overrides (validated later by make_config)."""
    path = Path(path)
    data = read_toml(path, "config")
    if "sweep" in data and isinstance(data["sweep"], dict):  # allow a [sweep] table as well as top-level keys
        data = {**{k: v for k, v in data.items() if k != "sweep"}, **data["sweep"]}
    if "model" in data and data["model"] and not Path(data["model"]).is_absolute():
        data["model"] = str((path.parent / data["model"]).resolve())
    return data


def parse_spec(name: str, text: str) -> tuple[float, ...]:
    """Parse an axis given on the command line: `0,0.5,1` or `start:stop:step` (stop included when on the grid)."""
    text = text.strip()
    try:
        if ":" in text:
            parts = [float(p) for p in text.split(":")]
            if len(parts) != 3:
                raise ValueError
            start, stop, step = parts
            if not step > 0 or stop < start:
                raise ConfigError(f"{name}: range {text!r} needs step > 0 and stop >= start")
            n = int(math.floor((stop - start) / step + 1e-9)) + 1
            if n > 10**7:
                raise ConfigError(f"{name}: range {text!r} has {n} values (at most 1e7)")
            return tuple(round(start + i * step, 12) for i in range(n))
        return tuple(float(p) for p in text.split(",") if p.strip())
    except ConfigError:
        raise
    except ValueError:
        raise ConfigError(f"{name}: cannot parse {text!r}; use a comma list (0,0.5,1) or start:stop:step") from None
