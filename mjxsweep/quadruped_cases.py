"""The quadruped's case file: robot settings, success criteria and the paper's cases, loaded from TOML and validated.

Every check runs on the host before anything compiles; a failure is one `ConfigError` line naming the case
(or table), the field, the value and the allowed range, e.g. `case 3: lam: 1.5 is out of range; allowed: 0 <= lam <= 1`.
"""

from __future__ import annotations

import dataclasses
import math
from importlib import resources
from pathlib import Path
from typing import Any

from .config import ConfigError, read_toml, unknown_key_error

CASES_TOML = "quadruped_cases.toml"


@dataclasses.dataclass(frozen=True)
class QuadSettings:
    """Robot and run settings shared by every case (units in the names)."""

    duration_s: float = 10.0  # simulated time after release
    timestep_s: float = 0.001  # physics step; delays and control periods are rounded to whole steps
    knee_rest_deg: float = 24.13  # spring rest angle q_d (knee flexion); see docs/quadruped.md
    torque_limit_nm: float = 2.7  # |motor torque| bound at each knee
    min_on_ms: float = 1.0  # shortest motor window: a = max(min_on, duty / f)
    snapshot_s: tuple[float, ...] = (0.0, 4.0, 10.0)  # times of the returned qpos snapshots (and images)
    model: str = ""  # MJCF path; "" = the shipped models/quadruped.xml

    @property
    def n_steps(self) -> int:
        return int(round(self.duration_s / self.timestep_s))


@dataclasses.dataclass(frozen=True)
class QuadCriteria:
    """What a successful landing is; every condition is checked per run, the thresholds are data, not code."""

    settle_band_m: float = 0.005  # base height within ± this of its final value ...
    max_settling_s: float = 5.0  # ... from this time after release on, at the latest
    min_final_height_m: float = 0.2  # final base height at least this (standing: 0.319 m)
    max_final_tilt_deg: float = 10.0  # |pitch| and |roll| over the final window below this
    knee_limit_margin_deg: float = 2.0  # a knee within this of its range limit in the final window = folded
    base_contact_clearance_m: float = 0.0  # base box lowest corner at or below this height, ever = base-floor contact
    final_window_s: float = 0.5  # final height = mean base height over this last window


@dataclasses.dataclass(frozen=True)
class QuadCase:
    """One drop of the paper's quadruped experiment."""

    case: int
    k_total: float  # Nm/rad per knee, passive + active
    lam: float  # passive fraction λ
    freq_hz: float  # control rate
    delay_ms: float  # sensorimotor delay
    drop_height_m: float  # base height above the floor at release
    duty: float = 1.0  # motor window as a fraction of the control period
    paper_success: bool | None = None  # the paper's verdict (None: not reported)


@dataclasses.dataclass(frozen=True)
class CaseFile:
    settings: QuadSettings
    criteria: QuadCriteria
    cases: tuple[QuadCase, ...]
    path: str = ""

    def to_dict(self) -> dict[str, Any]:
        as_dict = lambda obj: {k: (list(v) if isinstance(v, tuple) else v) for k, v in dataclasses.asdict(obj).items()}
        return {"settings": as_dict(self.settings), "criteria": as_dict(self.criteria),
                "cases": [dataclasses.asdict(c) for c in self.cases], "path": self.path}


def default_cases_path() -> Path:
    """The shipped case file (the paper's seven cases)."""
    return Path(str(resources.files("mjxsweep.models") / CASES_TOML))


# field -> (low, high, low_open, allowed text); ranges checked on the host
_SETTINGS_RANGES = {
    "duration_s": (0.1, 600.0, False, "0.1 .. 600 s"),
    "timestep_s": (1e-5, 0.01, False, "1e-5 .. 0.01 s"),
    "knee_rest_deg": (0.0, 140.0, False, "0 .. 140 degrees of knee flexion"),
    "torque_limit_nm": (0.0, 1e4, False, "0 .. 1e4 Nm (a large value for no bound)"),
    "min_on_ms": (0.0, 1000.0, False, "0 .. 1000 ms"),
}
_CRITERIA_RANGES = {
    "settle_band_m": (0.0, 1.0, True, "0 < settle_band_m <= 1 m"),
    "max_settling_s": (0.0, 600.0, False, "0 .. 600 s"),
    "min_final_height_m": (-10.0, 10.0, False, "-10 .. 10 m"),
    "max_final_tilt_deg": (0.0, 180.0, True, "0 < max_final_tilt_deg <= 180 degrees"),
    "knee_limit_margin_deg": (0.0, 90.0, False, "0 .. 90 degrees"),
    "base_contact_clearance_m": (-1.0, 1.0, False, "-1 .. 1 m"),
    "final_window_s": (0.0, 600.0, True, "0 < final_window_s < duration_s"),
}


def _number(where: str, name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ConfigError(f"{where}{name}: expected a number, got {value!r}")
    return float(value)


def _check_range(where: str, name: str, value: float, lo: float, hi: float, lo_open: bool, allowed: str) -> None:
    if not math.isfinite(value) or value > hi or (value <= lo if lo_open else value < lo):
        raise ConfigError(f"{where}{name}: {value!r} is out of range; allowed: {allowed}")


def _fields(cls) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _table(cls, raw: Any, where: str, ranges: dict) -> Any:
    """Build a settings/criteria dataclass from a TOML table: unknown keys rejected, numbers range-checked."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where.rstrip(': ')}: expected a table, got {raw!r}")
    fields = _fields(cls)
    values: dict[str, Any] = {}
    for key, value in raw.items():
        if key not in fields:
            raise ConfigError(f"{where}{unknown_key_error(key, list(fields))}")
        default = fields[key].default
        if isinstance(default, str):
            if not isinstance(value, str):
                raise ConfigError(f"{where}{key}: expected a string, got {value!r}")
            values[key] = value
        elif isinstance(default, tuple):
            if not isinstance(value, list):
                raise ConfigError(f"{where}{key}: expected a list of numbers, got {value!r}")
            values[key] = tuple(_number(where, key, v) for v in value)
        else:
            values[key] = _number(where, key, value)
    obj = cls(**values)
    for name, (lo, hi, lo_open, allowed) in ranges.items():
        _check_range(where, name, getattr(obj, name), lo, hi, lo_open, allowed)
    return obj


def check_value(where: str, name: str, value: float, settings: QuadSettings, min_drop_m: float) -> None:
    """Range check of one per-configuration value (a case field or a sweep axis value); `where` prefixes the message."""
    dt = settings.timestep_s
    limits = {
        "k_total": (0.0, 1e3, True, "0 < k_total <= 1000 Nm/rad"),
        "lam": (0.0, 1.0, False, "0 <= lam <= 1"),
        "freq_hz": (0.0, 1.0 / dt, True, f"0 < freq_hz <= {1.0 / dt:g} Hz (the physics rate, 1/timestep_s)"),
        "drop_height_m": (min_drop_m, 10.0, False, f"{min_drop_m:.3f} .. 10 m (the feet must start above the floor)"),
        "duty": (0.0, 1.0, True, "0 < duty <= 1 (a fraction, 0.25 not 25)"),
    }
    if name == "delay_ms":
        if not (math.isfinite(value) and 0.0 <= value < settings.duration_s * 1e3):
            raise ConfigError(f"{where}delay_ms: {value!r} is out of range; allowed: 0 <= delay_ms < duration_s "
                              f"({settings.duration_s:g} s)")
        return
    _check_range(where, name, value, *limits[name])


def min_drop_height_m(settings: QuadSettings) -> float:
    """Lowest drop height at which the feet of the released robot (knees at the rest angle) clear the floor."""
    from .quadruped_model import load_quadruped, quad_layout

    layout = quad_layout(load_quadruped(settings.model or None))
    return layout.feet_clear_height(math.radians(settings.knee_rest_deg))


def parse_cases(data: dict[str, Any], path: str = "") -> CaseFile:
    """Validate the dict of a case file (as read from TOML) into a CaseFile, or raise one ConfigError."""
    known = ("settings", "criteria", "case")
    for key in data:
        if key not in known:
            raise ConfigError(f"case file: {unknown_key_error(key, list(known))}")
    settings = _table(QuadSettings, data.get("settings", {}), "settings: ", _SETTINGS_RANGES)
    criteria = _table(QuadCriteria, data.get("criteria", {}), "criteria: ", _CRITERIA_RANGES)
    if not criteria.final_window_s < settings.duration_s:
        raise ConfigError(f"criteria: final_window_s: {criteria.final_window_s!r} is out of range; allowed: "
                          f"0 < final_window_s < duration_s ({settings.duration_s:g} s)")
    for t in settings.snapshot_s:
        if not 0.0 <= t <= settings.duration_s:
            raise ConfigError(f"settings: snapshot_s: {t!r} is out of range; allowed: 0 .. duration_s "
                              f"({settings.duration_s:g} s)")
    if settings.model and not Path(settings.model).is_file():
        raise ConfigError(f"settings: model: file {settings.model!r} does not exist")
    raw_cases = data.get("case", [])
    if not isinstance(raw_cases, list) or not raw_cases:
        raise ConfigError("case file: no [[case]] tables; give at least one case")
    fields = _fields(QuadCase)
    min_drop = min_drop_height_m(settings)
    cases = []
    for pos, raw in enumerate(raw_cases, start=1):
        label = raw.get("case", f"#{pos}") if isinstance(raw, dict) else f"#{pos}"
        where = f"case {label}: "
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}expected a [[case]] table, got {raw!r}")
        for key in raw:
            if key not in fields:
                raise ConfigError(f"{where}{unknown_key_error(key, list(fields))}")
        required = [n for n, f in fields.items() if f.default is dataclasses.MISSING]
        missing = [n for n in required if n not in raw]
        if missing:
            raise ConfigError(f"{where}{missing[0]}: missing; every case needs {', '.join(required)}")
        number = raw["case"]
        if isinstance(number, bool) or not isinstance(number, int) or number < 0:
            raise ConfigError(f"{where}case: expected a non-negative integer, got {number!r}")
        paper = raw.get("paper_success")
        if paper is not None and not isinstance(paper, bool):
            raise ConfigError(f"{where}paper_success: expected true or false, got {paper!r}")
        values = {n: _number(where, n, raw[n]) for n in ("k_total", "lam", "freq_hz", "delay_ms", "drop_height_m")}
        values["duty"] = _number(where, "duty", raw.get("duty", 1.0))
        for name, value in values.items():
            check_value(where, name, value, settings, min_drop)
        cases.append(QuadCase(case=number, paper_success=paper, **values))
    numbers = [c.case for c in cases]
    dup = sorted({n for n in numbers if numbers.count(n) > 1})
    if dup:
        raise ConfigError(f"case {dup[0]}: case: the number appears more than once; case numbers must be distinct")
    return CaseFile(settings=settings, criteria=criteria, cases=tuple(cases), path=path)


def load_cases(path: str | Path | None = None) -> CaseFile:
    """Read and validate a case file (default: the shipped paper cases)."""
    path = Path(path) if path else default_cases_path()
    data = read_toml(path, "cases")
    settings = data.get("settings")
    if isinstance(settings, dict) and settings.get("model") and not Path(settings["model"]).is_absolute():
        data["settings"] = {**settings, "model": str((path.parent / settings["model"]).resolve())}
    return parse_cases(data, str(path))


__all__ = ["CaseFile", "QuadCase", "QuadCriteria", "QuadSettings", "check_value", "default_cases_path", "load_cases",
           "min_drop_height_m", "parse_cases"]
