"""Sim-to-real as the paper measures it: measured hip-height drops against ONE engine batch of their configurations.

Input (docs/compare.md): one measured CSV, a folder of them, or a manifest (CSV or TOML) that lists measured CSVs
with their λ, control rate, duty and delay. A measured CSV has optional `# key = value` header lines, then a header
row with the columns time_s and hip_height_m (time 0 = release, any sampling rate). Everything is read and
validated on the host before anything is simulated; bad input is one ConfigError naming the drop and the field.

e_sim2real, the paper's sim-to-real error: the RMS difference of the measured and simulated hip heights over the
measured samples, normalised by the maximum leg length L (0.32 m for the leg), in percent,

    e_sim2real = 100 % · sqrt(mean_i((h_measured(t_i) − h_sim(t_i + offset))²)) / L,

called good below 6 % (GOOD_PCT). Its square, mean_i(((h_measured − h_sim) / L)²) = (e_sim2real / 100 %)², is
reported as e_sim2real_sq. The offset is 0 unless given or searched (`align`).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import io
import json
import math
import time
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib import patheffects
from matplotlib.cm import ScalarMappable
from matplotlib.colors import TwoSlopeNorm
from matplotlib.figure import Figure
from matplotlib.patches import Patch, Rectangle

from ..core.config import (AXES, EXTRA_AXES, FIELDS, MODEL_AXES, SHARED_THRESHOLDS_BEFORE, ConfigError, SweepConfig,
                           read_toml, unknown_key_error)
from ..core.grid import points
from ..core.metrics import STATUS_TABLE, Status
from ..engine import SaveAt, run, simulate_points, validate
from ..plots.maps import FAILED_GREY
from ..robots import ROBOTS, get_robot, make_config, robot_config
from ..storage import OutputLock, StorageError, check_writable, write_bytes_atomic, write_figure

GOOD_PCT = 6.0  # the paper's threshold of a good sim-to-real agreement (e_sim2real in %)
CONFIG_KEYS = AXES  # every drop needs these: lam, delay_ms, freq_hz, duty
POINT_KEYS = (*AXES, "drop_height_m", "k_total", *MODEL_AXES)  # may differ from drop to drop (one batch row each)
# one value for the whole batch: the config's scalar keys and every robot's own thresholds
COMMON_KEYS = tuple(k for k in FIELDS if k not in AXES and k not in EXTRA_AXES) + tuple(sorted(
    {*SHARED_THRESHOLDS_BEFORE, *(k for r in ROBOTS.values() for k in r.thresholds)}))
VERDICT_KEY = "viable"  # the experimenter's verdict of a drop (else it is judged from the measured trajectory)
SEARCH_S, SEARCH_STEP_S = 0.1, 1e-3  # --align: shifts within ±0.1 s in 1 ms steps
VERDICT_SMOOTH_S = 0.02  # running mean over 20 ms of the measured heights before the verdict (sensor noise)
CELL_NAMES = {"good": f"good (viable in both, < {GOOD_PCT:g} %)", "viable_high_error": "viable in both, e ≥ 6 %",
              "failed_both": "failed in both", "disagree": "verdicts disagree"}
TABLE_COLUMNS = ("drop", *POINT_KEYS, "e_sim2real_pct", "e_sim2real_sq", "rmse_m", "samples", "offset_s", "aligned",
                 "sim_status", "sim_viable", "sim_settling_time_s", "sim_final_height_m", "real_status", "real_viable",
                 "real_verdict", "real_settling_time_s", "real_final_height_m", "cell")


@dataclasses.dataclass(frozen=True)
class Drop:
    """One measured drop, validated: its samples and the configuration it was run with."""

    name: str  # the CSV as given (messages, the table)
    time_s: np.ndarray  # (n,) seconds since release, strictly increasing
    hip_height_m: np.ndarray  # (n,) m
    point: dict[str, float]  # every POINT_KEYS name -> value (a model option NaN: the MJCF's)
    viable: bool | None  # the experimenter's verdict; None: judged from the trajectory


# --------------------------------------------------------------------------------------------------- reading


def _parse_value(key: str, value: Any, where: str, folder: Path | None = None) -> Any:
    """A header, manifest or TOML value of `key` in the type its field needs (finite numbers only); a relative
    `model` path is relative to `folder` (the file's)."""
    if key == VERDICT_KEY:
        text = str(value).strip().lower()
        if isinstance(value, bool) or text in ("1", "1.0", "true", "yes", "0", "0.0", "false", "no"):
            return bool(value) if isinstance(value, bool) else text in ("1", "1.0", "true", "yes")
        raise ConfigError(f"{where}viable: {value!r} is not a verdict; use true or false (1 or 0)")
    if key in FIELDS and isinstance(FIELDS[key].default, str):
        text = str(value).strip()
        return str((folder / text).resolve()) if key == "model" and text and folder and not Path(text).is_absolute() \
            else text
    if isinstance(value, bool):
        raise ConfigError(f"{where}{key}: expected a number, got {value!r}")
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{where}{key}: {value!r} is not a number") from None
    if not math.isfinite(number):
        raise ConfigError(f"{where}{key}: {value!r} is not a finite number")
    return int(number) if key in ("chunk", "max_configs") and number.is_integer() else number


def _check_key(key: str, where: str, extra: tuple[str, ...] = ()) -> None:
    known = [*FIELDS, *COMMON_KEYS, VERDICT_KEY, *extra]
    if key not in known:
        raise ConfigError(where + str(unknown_key_error(key, known)))


def _rows(path: Path, field: str = "measured"):
    """(line number, cells) of the non-empty, non-comment lines; the `# key = value` lines as (lineno, key, value)."""
    rows, header = [], []
    try:
        content = path.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError:
        raise ConfigError(f"{field}: {path} is not a text file (a CSV is UTF-8 text)") from None
    except OSError as err:
        raise ConfigError(f"{field}: cannot read {path}: {err.strerror or err}") from None
    for lineno, line in enumerate(content.splitlines(), 1):
        text = line.strip()
        if not text:
            continue
        if text.startswith("#"):
            if "=" in text:
                key, value = (p.strip() for p in text[1:].split("=", 1))
                header.append((lineno, key, value))
            continue
        rows.append((lineno, [c.strip() for c in next(csv.reader([text]))]))
    return rows, header


def _check_columns(names: list[str], at: str) -> None:
    """A header row names each column once."""
    if len(set(names)) != len(names):
        raise ConfigError(f"{at}a column is named twice ({','.join(names)})")


def _header(head: list[tuple[int, str, str]], where: str, folder: Path) -> dict[str, Any]:
    """The `# key = value` lines as values; a key given twice is an error, not the last value."""
    out: dict[str, Any] = {}
    for lineno, key, value in head:
        _check_key(key, f"{where}line {lineno}: ")
        if key in out:
            raise ConfigError(f"{where}line {lineno}: {key} is given twice in the header")
        out[key] = _parse_value(key, value, f"{where}line {lineno}: ", folder)
    return out


def read_measured(path: str | Path) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Header values, times (s) and hip heights (m) of a measured CSV; errors name the file, line and field."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"measured: file {str(path)!r} does not exist")
    where = f"measured {path}: "
    rows, head = _rows(path)
    header = _header(head, where, path.parent)
    if not rows:
        raise ConfigError(f"{where}no header row; the columns must include time_s,hip_height_m")
    lineno, names = rows[0]
    missing = [c for c in ("time_s", "hip_height_m") if c not in names]
    if missing:
        raise ConfigError(f"{where}line {lineno}: column {', '.join(missing)} missing; the columns must include "
                          f"time_s,hip_height_m (got {','.join(names)})")
    _check_columns(names, f"{where}line {lineno}: ")
    it, ih = names.index("time_s"), names.index("hip_height_m")
    samples = []
    for lineno, cells in rows[1:]:
        try:
            sample = (float(cells[it]), float(cells[ih]))
        except (ValueError, IndexError):
            raise ConfigError(f"{where}line {lineno}: expected numbers in time_s and hip_height_m, got "
                              f"{','.join(cells)!r}") from None
        if not all(map(math.isfinite, sample)):
            raise ConfigError(f"{where}line {lineno}: {','.join(cells)!r} is not a finite time and height")
        samples.append(sample)
    if len(samples) < 10:
        raise ConfigError(f"{where}{len(samples)} samples; at least 10 are needed")
    t, h = np.array(samples).T
    if np.any(np.diff(t) <= 0):
        raise ConfigError(f"{where}time_s must increase strictly")
    return header, t, h


def _is_manifest_csv(path: Path) -> bool:
    rows, _ = _rows(path)
    return bool(rows) and "file" in rows[0][1]


def _read_csv_manifest(path: Path) -> tuple[list[tuple[Path, dict, str]], dict[str, Any]]:
    rows, head = _rows(path, "manifest")
    where = f"manifest {path}: "
    settings = _header(head, where, path.parent)
    if not rows:
        raise ConfigError(f"{where}no header row; a manifest needs the columns file,{','.join(CONFIG_KEYS)}")
    lineno, names = rows[0]
    _check_columns(names, f"{where}line {lineno}: ")
    missing = [c for c in ("file", *CONFIG_KEYS) if c not in names]
    if missing:
        raise ConfigError(f"{where}line {lineno}: column {', '.join(missing)} missing; a manifest needs the columns "
                          f"file,{','.join(CONFIG_KEYS)} (optional: viable, drop_height_m, k_total, model options)")
    for name in names:
        _check_key(name, f"{where}line {lineno}: column ", extra=("file",))
    entries = []
    for lineno, cells in rows[1:]:
        at = f"{where}line {lineno}: "
        if len(cells) != len(names):
            raise ConfigError(f"{at}{len(cells)} cells for {len(names)} columns ({','.join(names)})")
        values = {}
        for name, cell in zip(names, cells):
            if name == "file":
                continue
            if cell == "":
                if name in CONFIG_KEYS:
                    raise ConfigError(f"{at}{name} is empty; every drop needs {', '.join(CONFIG_KEYS)}")
                continue
            values[name] = _parse_value(name, cell, at)
        file = cells[names.index("file")]
        if not file:
            raise ConfigError(f"{at}file is empty")
        entries.append((path.parent / file, values, at))
    if not entries:
        raise ConfigError(f"{where}lists no drops")
    return entries, settings


def _read_toml_manifest(path: Path) -> tuple[list[tuple[Path, dict, str]], dict[str, Any]]:
    data = read_toml(path, "manifest")
    where = f"manifest {path}: "
    for key in data:
        if key not in ("settings", "drop"):
            raise ConfigError(where + str(unknown_key_error(key, ["settings", "drop"])))
    settings_raw = data.get("settings", {})
    if not isinstance(settings_raw, dict):
        raise ConfigError(f"{where}settings: expected a table [settings]")
    settings = {}
    for key, value in settings_raw.items():
        _check_key(key, f"{where}settings: ")
        settings[key] = _parse_value(key, value, f"{where}settings: ", path.parent)
    drops = data.get("drop", [])
    if not isinstance(drops, list) or not all(isinstance(d, dict) for d in drops):
        raise ConfigError(f"{where}drop: expected an array of tables [[drop]]")
    if not drops:
        raise ConfigError(f"{where}lists no drops; add [[drop]] tables with file, {', '.join(CONFIG_KEYS)}")
    entries = []
    for i, raw in enumerate(drops, 1):
        at = f"{where}drop {i}: "
        for key in raw:
            _check_key(key, at, extra=("file",))
        missing = [k for k in ("file", *CONFIG_KEYS) if k not in raw]
        if missing:
            raise ConfigError(f"{at}{', '.join(missing)} missing; every [[drop]] needs file, {', '.join(CONFIG_KEYS)}")
        if not isinstance(raw["file"], str) or not raw["file"]:
            raise ConfigError(f"{at}file: expected a file name, got {raw['file']!r}")
        values = {k: _parse_value(k, v, at) for k, v in raw.items() if k != "file"}
        entries.append((path.parent / raw["file"], values, at))
    return entries, settings


def _merge(into: dict[str, Any], origin: dict[str, str], values: dict[str, Any], where: str, name: str) -> None:
    """Add `values` (from `where`) to a drop's values; two sources that disagree are an error naming both."""
    for key, value in values.items():
        if key in into and into[key] != value:
            raise ConfigError(f"{name}: {key}: {into[key]!r} in {origin[key]} but {value!r} in {where.rstrip(': ')}")
        into[key], origin[key] = value, where.rstrip(": ")


def source_mode(source: str | Path) -> str:
    """'folder', 'manifest' or 'csv' (one measured CSV); a missing path is a ConfigError."""
    path = Path(source)
    if path.is_dir():
        return "folder"
    if not path.exists():
        raise ConfigError(f"measured: {str(path)!r} does not exist (give a measured CSV, a folder of them or a "
                          "manifest .csv/.toml)")
    if path.suffix.lower() == ".toml" or _is_manifest_csv(path):
        return "manifest"
    return "csv"


def load_drops(source: str | Path, overrides: dict[str, Any] | None = None
               ) -> tuple[list[Drop], SweepConfig]:
    """Read and validate every drop of `source` (a measured CSV, a folder of them, or a manifest) and the settings
    they share; `overrides` (lam, freq_hz, delay_ms, duty) apply to a single CSV only. Returns the drops and the
    batch's config (its duration covers the longest record). Nothing is simulated."""
    path = Path(source)
    mode = source_mode(path)
    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    if overrides and mode != "csv":
        flag = "--" + next(iter(overrides)).replace("_", "-")
        raise ConfigError(f"{next(iter(overrides))}: {flag} applies to one measured CSV; a {mode} gives each drop's "
                          "values (manifest columns or CSV headers)")
    settings: dict[str, Any] = {}
    if mode == "folder":
        files = sorted(p for p in path.iterdir() if p.suffix.lower() == ".csv" and p.is_file())
        if not files:
            raise ConfigError(f"measured: folder {str(path)!r} holds no .csv files")
        entries = [(f, {}, "") for f in files]
    elif mode == "manifest":
        entries, settings = (_read_toml_manifest if path.suffix.lower() == ".toml" else _read_csv_manifest)(path)
    else:
        entries = [(path, {}, "")]

    raw = []
    for file, values, at in entries:
        if mode == "folder" and _is_manifest_csv(file):
            raise ConfigError(f"measured {file}: a manifest inside a folder of drops; pass the manifest itself")
        header, t, h = read_measured(file)
        name = str(file)
        merged, origin = {}, {}
        _merge(merged, origin, settings, "the manifest's settings: ", name)
        _merge(merged, origin, header, "its header: ", name)
        _merge(merged, origin, values, at or "the manifest: ", name)
        merged.update(overrides)
        missing = [k for k in CONFIG_KEYS if k not in merged]
        if missing:
            raise ConfigError(f"measured {name}: {', '.join(missing)} not given (CSV header"
                              + (", manifest" if mode == "manifest" else ", or the command line") + ")")
        raw.append((name, t, h, merged))

    common = {}
    for key in COMMON_KEYS:
        given = {name: m[key] for name, _, _, m in raw if key in m}
        if not given:
            continue
        a = next(iter(given))
        other = next((n for n, _, _, m in raw if key not in m or m[key] != given[a]), None)
        if other is not None:
            got = f"{given[other]!r}" if other in given else "nothing"
            raise ConfigError(f"{key}: {given[a]!r} for {a} but {got} for {other}; a setting shared by the batch "
                              "needs one value for every drop (put it in the manifest's settings)")
        common[key] = given[next(iter(given))]
    try:
        base = robot_config(common)
    except ConfigError as err:
        raise ConfigError(f"settings: {err}") from None
    robot = get_robot(base.robot)
    mj_model = robot.load(base.model or None, timestep_s=base.timestep_s)

    drops = []
    for name, t, h, merged in raw:
        given = {k: [merged[k]] for k in POINT_KEYS if k in merged}
        try:
            cfg = make_config(given, base=base)
            validate(cfg, robot, mj_model)
        except ConfigError as err:
            raise ConfigError(f"measured {name}: {err}") from None
        point = {k: float(getattr(cfg, k)[0]) if getattr(cfg, k) else math.nan for k in POINT_KEYS}
        viable = merged.get(VERDICT_KEY)
        if viable is None and t[-1] < cfg.max_settling_s + cfg.final_window_s:
            raise ConfigError(f"measured {name}: time_s ends at {t[-1]:g} s; judging the landing needs a record of at "
                              f"least max_settling_s + final_window_s = {cfg.max_settling_s + cfg.final_window_s:g} s "
                              "(or give its verdict: viable = true/false)")
        drops.append(Drop(name=name, time_s=t, hip_height_m=h, point=point, viable=viable))

    dt = base.timestep_s
    longest = max(d.time_s[-1] for d in drops)
    duration = max(base.duration_s, math.ceil(longest / dt - 1e-9) * dt)
    try:
        config = make_config({"duration_s": round(duration, 9)}, base=base)
    except ConfigError as err:
        raise ConfigError(f"measured: the longest record ({longest:g} s) sets the simulated time: {err}") from None
    return drops, config


# --------------------------------------------------------------------------------------------------- scoring


def e_sim2real(t_meas, h_meas, t_sim, h_sim, leg_length: float, offset_s: float = 0.0) -> dict[str, float]:
    """The errors over the measured samples that the (shifted) simulation covers: e_sim2real_pct (RMSE / L in %),
    e_sim2real_sq (mean((Δh / L)²)), rmse_m, samples. t_*: (n,) s; h_*: (n,) m; offset_s is added to t_meas."""
    t = np.asarray(t_meas, float) + offset_s
    inside = (t >= t_sim[0]) & (t <= t_sim[-1])
    err = np.asarray(h_meas, float)[inside] - np.interp(t[inside], t_sim, h_sim)
    if err.size == 0:
        return {"e_sim2real_pct": math.nan, "e_sim2real_sq": math.nan, "rmse_m": math.nan, "samples": 0}
    sq = float(np.mean((err / leg_length) ** 2))
    return {"e_sim2real_pct": 100.0 * math.sqrt(sq), "e_sim2real_sq": sq, "rmse_m": float(np.sqrt(np.mean(err**2))),
            "samples": int(err.size)}


def best_offset(t_meas, h_meas, t_sim, h_sim, leg_length: float, search_s: float = SEARCH_S,
                step_s: float = SEARCH_STEP_S) -> float:
    """The time shift (s, added to the measured times) within ± search_s that minimises e_sim2real."""
    shifts = np.round(np.arange(-search_s, search_s + step_s / 2, step_s), 9)
    errs = [e_sim2real(t_meas, h_meas, t_sim, h_sim, leg_length, s)["e_sim2real_pct"] for s in shifts]
    return float(shifts[int(np.nanargmin(errs))])


def _running_mean(t: np.ndarray, h: np.ndarray, width_s: float) -> np.ndarray:
    """Mean of the samples within ± width_s / 2 of each sample (any sampling)."""
    c = np.concatenate([[0.0], np.cumsum(h)])
    lo = np.searchsorted(t, t - width_s / 2, side="left")
    hi = np.searchsorted(t, t + width_s / 2, side="right")
    return (c[hi] - c[lo]) / (hi - lo)


def judge_measured(t: np.ndarray, h: np.ndarray, band_m: float, config: SweepConfig) -> dict[str, Any]:
    """The sweep's verdict rules on a measured trajectory (t: (n,) s since release, h: (n,) m): the final height is
    the mean over the record's last final_window_s, the settling time the first sample after the last one outside
    final ± band_m (heights smoothed over VERDICT_SMOOTH_S first); fell below min_final_height_m, or not settled by
    max_settling_s."""
    smooth = _running_mean(t, h, VERDICT_SMOOTH_S)
    final = float(np.mean(h[t >= t[-1] - config.final_window_s]))
    outside = np.flatnonzero(np.abs(smooth - final) > band_m)
    settle = float(t[0]) if outside.size == 0 else math.inf if outside[-1] == t.size - 1 else float(t[outside[-1] + 1])
    status = Status.FELL if final < config.min_final_height_m else \
        Status.NOT_SETTLED if settle > config.max_settling_s else Status.OK
    return {"status": STATUS_TABLE[int(status)], "viable": status == Status.OK, "settling_time_s": settle,
            "final_height_m": final}


def cell_of(sim_viable: bool, real_viable: bool, e_pct: float) -> str:
    """The map's class of a drop: disagree, failed_both, good (viable in both, e < GOOD_PCT) or viable_high_error."""
    if sim_viable != real_viable:
        return "disagree"
    if not sim_viable:
        return "failed_both"
    return "good" if e_pct < GOOD_PCT else "viable_high_error"


def simulate_drops(config: SweepConfig, drops: list[Drop], *, backend: str = "auto", device: str | None = None
                   ) -> dict[str, Any]:
    """Every drop's configuration as ONE batch through the sweep engine (no dedupe; the λ = 1 references of a
    relative band first). Returns heights (n, n_steps) m at t_j = (j+1)·dt, the engine's metrics (n,), the settling
    band (n,) m each verdict used, timings, device and backend."""
    grid = points(config, **{k: np.array([d.point[k] for d in drops]) for k in POINT_KEYS})
    res = run(config, device=device, backend=backend, progress=False, dedupe=False, grid=grid,
              save=SaveAt(outputs=True))
    n_refs = res.n_references
    return {"heights": np.asarray(res.outputs.heights[n_refs:], float), "metrics": res.metrics, "band_m": res.band_m,
            "timings": res.timings, "device": res.device, "backend": res.backend, "n_refs": n_refs}


def compare_drops(drops: list[Drop], config: SweepConfig, *, offset_s: float = 0.0, align: bool = False,
                  backend: str = "auto", device: str | None = None) -> dict[str, Any]:
    """Simulate the drops as one batch and score each: a dict with rows (one per drop, TABLE_COLUMNS), summary,
    the simulated heights (n, n_steps), settings, timings."""
    t0 = time.perf_counter()
    sim = simulate_drops(config, drops, backend=backend, device=device)
    robot = get_robot(config.robot)
    leg = robot.layout(robot.load(config.model or None, timestep_s=config.timestep_s)).leg_length_m
    dt = config.timestep_s
    t_sim = dt * np.arange(sim["heights"].shape[1] + 1)
    rows = []
    for i, d in enumerate(drops):
        h_sim = np.concatenate([[d.point["drop_height_m"]], sim["heights"][i]])  # t = 0: the release
        shift = best_offset(d.time_s, d.hip_height_m, t_sim, h_sim, leg) if align else float(offset_s)
        err = e_sim2real(d.time_s, d.hip_height_m, t_sim, h_sim, leg, shift)
        real = judge_measured(d.time_s + shift, d.hip_height_m, float(sim["band_m"][i]), config)
        real_viable = real["viable"] if d.viable is None else bool(d.viable)
        sim_viable = bool(sim["metrics"]["viable"][i])
        rows.append({"drop": d.name, **d.point, **err, "offset_s": shift, "aligned": align,
                     "sim_status": STATUS_TABLE[int(sim["metrics"]["status"][i])], "sim_viable": sim_viable,
                     "sim_settling_time_s": float(sim["metrics"]["settling_time_s"][i]),
                     "sim_final_height_m": float(sim["metrics"]["final_height_m"][i]),
                     "real_status": real["status"] if d.viable is None else
                     ("ok (given)" if d.viable else "failed (given)"),
                     "real_viable": real_viable, "real_verdict": "trajectory" if d.viable is None else "given",
                     "real_settling_time_s": real["settling_time_s"], "real_final_height_m": real["final_height_m"],
                     "band_m": float(sim["band_m"][i]),
                     "cell": cell_of(sim_viable, real_viable, err["e_sim2real_pct"])})
    sim["timings"]["wall_s"] = time.perf_counter() - t0
    return {"rows": rows, "summary": summarize(rows), "leg_length_m": leg, "threshold_pct": GOOD_PCT,
            "aligned": align, "heights": sim["heights"], "t_sim": t_sim, "timings": sim["timings"],
            "device": sim["device"], "backend": sim["backend"], "n_refs": sim["n_refs"],
            "settings": {k: v for k, v in config.to_dict().items() if k in COMMON_KEYS}}


def summarize(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts per cell class and the error statistics over the drops viable in both."""
    cells = [r["cell"] for r in rows]
    viable = [r["e_sim2real_pct"] for r in rows if r["sim_viable"] and r["real_viable"]]
    return {"drops": len(rows), "agree": sum(c != "disagree" for c in cells),
            **{c: cells.count(c) for c in CELL_NAMES},
            "sim_only_viable": sum(r["sim_viable"] and not r["real_viable"] for r in rows),
            "real_only_viable": sum(r["real_viable"] and not r["sim_viable"] for r in rows),
            "median_e_pct_viable": float(np.median(viable)) if viable else math.nan,
            "max_e_pct_viable": float(np.max(viable)) if viable else math.nan,
            "max_e_pct": float(np.nanmax([r["e_sim2real_pct"] for r in rows]))}


# --------------------------------------------------------------------------------------------------- front ends


def _check_out(path: str | Path | None, field: str, force: bool, inputs: list[Path]) -> None:
    if path is None:
        return
    if any(Path(path).resolve() == p.resolve() for p in inputs):
        raise ConfigError(f"{field}: {path} is one of the measured inputs; give another file name")
    try:
        check_writable(Path(path), force=force, field=field)
    except StorageError as err:  # checked with the inputs, before anything is simulated
        raise ConfigError(str(err)) from None


def run_compare(source: str | Path, overrides: dict[str, Any] | None = None, *, offset_s: float | None = None,
                align: bool = False, plot_path: str | Path | None = None, json_path: str | Path | None = None,
                csv_path: str | Path | None = None, backend: str = "auto", device: str | None = None,
                force: bool = True) -> dict[str, Any]:
    """Compare a measured CSV, a folder of them or a manifest with ONE simulation batch; write the figure (the
    trajectories for one CSV, the map over the grid for several), JSON and CSV when asked. Everything is checked
    before anything is simulated: an output that exists is overwritten only with `force` (the CLI's --force; in a
    notebook a rerun overwrites), and never when it is one of the measured inputs."""
    if align and offset_s is not None:
        raise ConfigError("offset: give --offset S or --align (search the shift), not both")
    if offset_s is not None and not (isinstance(offset_s, (int, float)) and math.isfinite(offset_s)
                                     and abs(offset_s) <= 10.0):
        raise ConfigError(f"offset: {offset_s!r} s is out of range; allowed: a finite shift, -10 <= offset <= 10 s")
    src = Path(source)
    inputs = [src, *(src.glob("*") if src.is_dir() else [])]
    outs = [(path, field) for path, field in ((plot_path, "plot"), (json_path, "json"), (csv_path, "csv")) if path]
    for path, field in outs:
        _check_out(path, field, force, inputs)
    mode = source_mode(source)
    drops, config = load_drops(source, overrides)
    with contextlib.ExitStack() as held:  # one writer per output, each checked again under its lock
        for path, field in outs:
            held.enter_context(OutputLock(Path(path)))
            _check_out(path, field, force, inputs)
        result = compare_drops(drops, config, offset_s=offset_s or 0.0, align=align, backend=backend, device=device)
        result["mode"] = mode
        if plot_path is not None:
            if mode == "csv":
                plot_trajectory(result, drops[0], plot_path)
            else:
                plot_map(result["rows"], plot_path)
            result["figure"] = str(plot_path)
        if json_path is not None:
            write_bytes_atomic(Path(json_path), (json.dumps(json_report(result), indent=2) + "\n").encode(),
                               field="json")
        if csv_path is not None:
            table = io.StringIO(newline="")
            w = csv.DictWriter(table, fieldnames=TABLE_COLUMNS, extrasaction="ignore")
            w.writeheader()
            w.writerows(result["rows"])
            write_bytes_atomic(Path(csv_path), table.getvalue().encode(), field="csv")
    return result


def compare_measured(path: str | Path, overrides: dict[str, Any] | None = None, *, offset_s: float | None = None,
                     align: bool = False, plot_path: str | Path | None = None, backend: str = "auto",
                     device: str | None = None) -> dict[str, Any]:
    """One measured CSV against its simulation: the drop's row (errors, verdicts, offset) plus leg_length_m."""
    if source_mode(path) != "csv":
        raise ConfigError(f"measured: {path} is not one measured CSV; use run_compare for a folder or manifest")
    res = run_compare(path, overrides, offset_s=offset_s, align=align, plot_path=plot_path, backend=backend,
                      device=device)
    return {**res["rows"][0], "leg_length_m": res["leg_length_m"], **({"figure": res["figure"]} if "figure" in res
                                                                         else {})}


DEFINITION = (f"e_sim2real = 100 % * RMSE(h_measured - h_sim) / L over the measured samples, L = the maximum leg "
              f"length; good below {GOOD_PCT:g} %; e_sim2real_sq = mean(((h_measured - h_sim) / L)^2) = "
              "(e_sim2real / 100 %)^2 (docs/compare.md)")


def report(result: dict[str, Any]) -> dict[str, Any]:
    """The JSON document of a comparison (no arrays)."""
    return {"definition": DEFINITION, "threshold_pct": GOOD_PCT, "leg_length_m": result["leg_length_m"],
            "aligned": result["aligned"], "summary": result["summary"], "rows": result["rows"],
            "settings": result["settings"], "backend": result["backend"], "device": result["device"],
            "timings": result["timings"], "figure": result.get("figure")}


def json_report(result: dict[str, Any]) -> dict[str, Any]:
    """`report(result)` as plain JSON data (what --json writes)."""
    return _jsonable(report(result))


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.bool_):
        return bool(x)
    return x


def format_table(result: dict[str, Any]) -> str:
    """The comparison as a text table (one row per drop) and a summary."""
    rows, s = result["rows"], result["summary"]
    name_w = min(40, max(4, *(len(Path(r["drop"]).name) for r in rows)))
    head = (f"{'drop':<{name_w}} {'λ':>5} {'Hz':>6} {'ms':>5} {'duty':>5} {'e %':>6} {'(Δh/L)²':>9} {'RMSE mm':>8}"
            + (f" {'shift ms':>8}" if result["aligned"] else "") + f"  {'sim':<12} {'hardware':<14} cell")
    lines = [head]
    for r in rows:
        lines.append(f"{Path(r['drop']).name[:name_w]:<{name_w}} {r['lam']:5.2f} {r['freq_hz']:6g} {r['delay_ms']:5g} "
                     f"{r['duty']:5.2f} {r['e_sim2real_pct']:6.2f} {r['e_sim2real_sq']:9.2e} {r['rmse_m'] * 1e3:8.2f}"
                     + (f" {r['offset_s'] * 1e3:+8.0f}" if result["aligned"] else "")
                     + f"  {r['sim_status']:<12} {r['real_status']:<14} {CELL_NAMES[r['cell']]}")
    t = result["timings"]
    viable = s["good"] + s["viable_high_error"]
    lines += [
        "",
        DEFINITION.replace("the maximum leg length", f"{result['leg_length_m']:.3f} m"),
        f"drops       {s['drops']}: verdicts agree {s['agree']} (viable in both {viable}, of them good {s['good']}; "
        f"failed in both {s['failed_both']}), disagree {s['disagree']} (simulation only viable {s['sim_only_viable']}, "
        f"hardware only {s['real_only_viable']})",
        f"e_sim2real  viable in both: median {s['median_e_pct_viable']:.2f} %, max {s['max_e_pct_viable']:.2f} %; "
        f"all drops: max {s['max_e_pct']:.2f} %" + ("; measured times shifted by --align (±0.1 s)" if result["aligned"]
                                                     else ""),
        f"simulated   {s['drops']} drop(s) + {result['n_refs']} λ = 1 reference(s) in one batch, "
        f"{result['settings']['duration_s']:g} s each, backend {result['backend']} on {result['device']}, "
        f"{t.get('run_s', 0.0):.1f} s",
    ]
    if result.get("figure"):
        lines.append(f"figure      {result['figure']}")
    return "\n".join(lines)


# --------------------------------------------------------------------------------------------------- figures


def plot_trajectory(result: dict[str, Any], drop: Drop, path: str | Path, fig: Figure | None = None) -> Path:
    """Measured and simulated hip heights of one drop."""
    r = result["rows"][0]
    shift = r["offset_s"]
    fig = fig if fig is not None else Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    h_sim = np.concatenate([[drop.point["drop_height_m"]], result["heights"][0]])
    ax.plot(result["t_sim"], h_sim, "k-", lw=1.5, label=f"simulation ({result['backend']}): {r['sim_status']}")
    label = f"measured: {r['real_status']}" + (f" (shifted {shift * 1e3:+.0f} ms)" if shift else "")
    ax.plot(drop.time_s + shift, drop.hip_height_m, ".", ms=2.5, color="tab:red", label=label)
    ax.set_xlabel("time since release (s)")
    ax.set_ylabel("hip height (m)")
    ax.set_title(f"λ={r['lam']:g}, {r['freq_hz']:g} Hz, {r['delay_ms']:g} ms, DC {r['duty']:.0%}: "
                 f"e_sim2real = {r['e_sim2real_pct']:.2f} % (RMS {r['rmse_m'] * 1e3:.1f} mm)")
    ax.legend()
    write_figure(fig, path, dpi=130)
    return Path(path)


def plot_map(rows: list[dict[str, Any]], path: str | Path, threshold_pct: float = GOOD_PCT, fig: Figure | None = None) -> Path:
    """The paper's sim-to-real map: one λ × delay panel per control rate (and duty); a cell's colour is e_sim2real
    (the colour turns from red to blue at the threshold, marked on the colour bar), grey where both verdicts are
    failures, hatched with a black frame where they disagree, blank where nothing was measured. Repeated drops of
    one cell: the mean error, and the count."""
    lams = sorted({r["lam"] for r in rows})
    delays = sorted({r["delay_ms"] for r in rows})
    panels = sorted({(r["freq_hz"], r["duty"]) for r in rows}, key=lambda p: (-p[0], -p[1]))
    vmax = 3 * threshold_pct
    norm = TwoSlopeNorm(vmin=0.0, vcenter=threshold_pct, vmax=vmax)
    cmap = matplotlib.colormaps["RdYlBu"]
    outline = [patheffects.withStroke(linewidth=2.0, foreground="w")]
    blank = False
    fig = fig if fig is not None else Figure(figsize=((0.55 * len(delays) + 1.0) * len(panels) + 1.6,
                                                       0.5 * len(lams) + 2.4), layout="constrained")
    axes = fig.subplots(1, len(panels), squeeze=False)
    for ax, (freq, duty) in zip(axes[0], panels):
        for iy, lam in enumerate(lams):
            for ix, delay in enumerate(delays):
                cell = [r for r in rows
                        if (r["lam"], r["delay_ms"], r["freq_hz"], r["duty"]) == (lam, delay, freq, duty)]
                if not cell:
                    blank = True
                    ax.add_patch(Rectangle((ix - 0.5, iy - 0.5), 1, 1, facecolor="white", edgecolor="0.85", lw=0.5))
                    continue
                e = float(np.mean([r["e_sim2real_pct"] for r in cell]))
                kinds = {r["cell"] for r in cell}
                failed = kinds == {"failed_both"}
                face = FAILED_GREY if failed else cmap(norm(min(e, vmax)))
                ax.add_patch(Rectangle((ix - 0.5, iy - 0.5), 1, 1, facecolor=face, edgecolor="white", lw=1.0))
                text = f"{e:.1f}" + (f" ×{len(cell)}" if len(cell) > 1 else "")
                if "disagree" in kinds:
                    ax.add_patch(Rectangle((ix - 0.44, iy - 0.44), 0.88, 0.88, fill=False, hatch="//", lw=0,
                                           edgecolor=(0, 0, 0, 0.3)))
                    ax.add_patch(Rectangle((ix - 0.44, iy - 0.44), 0.88, 0.88, fill=False, edgecolor="k", lw=1.8))
                    d = next(r for r in cell if r["cell"] == "disagree")
                    text += "\n" + ("S✓ H✗" if d["sim_viable"] else "S✗ H✓")
                ax.text(ix, iy, text, ha="center", va="center", fontsize=7, path_effects=outline,
                        color="0.25" if failed else "k",
                        fontweight="bold" if not failed and e < threshold_pct else "normal")
        ax.set_xlim(-0.5, len(delays) - 0.5)
        ax.set_ylim(-0.5, len(lams) - 0.5)
        ax.set_xticks(range(len(delays)), [f"{d:g}" for d in delays])
        ax.set_yticks(range(len(lams)), [f"{v:g}" for v in lams])
        ax.set_xlabel("sensorimotor delay (ms)")
        ax.set_aspect("equal")
        ax.set_title(f"{freq:g} Hz" + (f", DC {duty:.0%}" if len({p[1] for p in panels}) > 1 else ""))
    axes[0][0].set_ylabel("passive ratio λ")
    bar = fig.colorbar(ScalarMappable(norm=norm, cmap=cmap), ax=axes[0].tolist(), shrink=0.9, pad=0.02,
                       extend="max", ticks=[0, threshold_pct / 2, threshold_pct, 2 * threshold_pct, vmax])
    bar.set_label(f"e_sim2real = RMSE / L (%); good below {threshold_pct:g} %")
    bar.ax.axhline(threshold_pct, color="k", lw=2.5)
    s = summarize(rows)
    handles = [Patch(facecolor=FAILED_GREY, label="failed in both (simulation and hardware)"),
               Patch(facecolor="white", edgecolor="k", hatch="//", lw=1.5,
                     label="verdicts disagree (S simulation, H hardware: ✓ viable, ✗ failed)"),
               Patch(facecolor=cmap(norm(1.0)), label=f"viable in both; bold: e_sim2real < {threshold_pct:g} %")]
    if blank:
        handles.append(Patch(facecolor="white", edgecolor="0.7", label="not measured"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8, frameon=False)
    fig.suptitle(f"Sim-to-real over {s['drops']} drops: verdicts agree in {s['agree']}; good (viable in both, "
                 f"e_sim2real < {threshold_pct:g} %) {s['good']}; failed in both {s['failed_both']}; disagree "
                 f"{s['disagree']}", fontsize=10)
    write_figure(fig, path, dpi=130)
    return Path(path)


# --------------------------------------------------------------------------------------------------- synthetic data


def synthetic_drops(drops: list[dict[str, float]], *, config: SweepConfig | None = None,
                    knee_damping_nms: float | None = 0.08, offset_s: float = 0.008, noise_m: float = 5e-4,
                    sample_hz: float = 200.0, record_s: float = 2.0, seed: int = 0, backend: str = "auto",
                    device: str | None = None) -> list[dict[str, Any]]:
    """Stand-ins for hardware drops: ONE engine batch of a PERTURBED model, sampled like a recorder.

    drops: dicts with lam, freq_hz, delay_ms, duty (and optionally drop_height_m, k_total, model options), the
    nominal configurations. The model differs from the shipped one by its knee damping (knee_damping_nms, Nms/rad,
    for every drop; None: the MJCF's 0.05), the recorder's clock starts offset_s after the release (a sample at
    recorder time τ is the height at τ + offset_s, so `align` should find +offset_s), the recorder samples at
    sample_hz for record_s seconds and adds Gaussian noise of noise_m (m) from a generator seeded with `seed`.
    knee_damping_nms=None, offset_s=0 and noise_m=0 give an exact copy of the simulation (at whole physics steps).
    Returns one dict per drop: its nominal values and "time_s", "hip_height_m" (n,) arrays.
    """
    config = config or robot_config({})
    dt = config.timestep_s
    sim_s = max(config.duration_s, math.ceil((record_s + max(offset_s, 0.0)) / dt + 1) * dt)
    cfg = make_config({"duration_s": round(sim_s, 9)}, base=config)
    col = lambda k, default: np.array([float(d.get(k, default)) for d in drops])
    options = {k: col(k, math.nan if not getattr(cfg, k) else getattr(cfg, k)[0]) for k in MODEL_AXES}
    if knee_damping_nms is not None:
        options["knee_damping_nms"] = np.full(len(drops), float(knee_damping_nms))
    heights = simulate_points(cfg, col("lam", 0), col("delay_ms", 0), col("freq_hz", 0), col("duty", 1),
                              col("drop_height_m", cfg.drop_height_m[0]), col("k_total", cfg.k_total[0]),
                              device=device, backend=backend, **options)
    t_sim = dt * np.arange(heights.shape[1] + 1)
    rng = np.random.default_rng(seed)
    t = np.arange(int(math.floor(record_s * sample_hz + 1e-9)) + 1) / sample_hz
    out = []
    for i, d in enumerate(drops):
        h_sim = np.concatenate([[col("drop_height_m", cfg.drop_height_m[0])[i]], np.asarray(heights[i], float)])
        h = np.interp(t + offset_s, t_sim, h_sim) + (rng.normal(0.0, noise_m, t.size) if noise_m else 0.0)
        out.append({**d, "time_s": t.copy(), "hip_height_m": h})
    return out


def write_measured(path: str | Path, time_s, hip_height_m, header: dict[str, Any] | None = None) -> Path:
    """A measured CSV: `# key = value` header lines, then time_s,hip_height_m (µs and 0.1 µm resolution)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    lines = [f"# {k} = {v}" for k, v in (header or {}).items()] + ["time_s,hip_height_m"]
    lines += [f"{a:.6f},{b:.7f}" for a, b in zip(time_s, hip_height_m)]
    path.write_text("\n".join(lines) + "\n")
    return path


def drop_file_name(d: dict[str, Any]) -> str:
    return f"lam{d['lam']:g}_{d['freq_hz']:g}hz_{d['delay_ms']:g}ms_dc{d['duty']:g}.csv"


def write_drop_set(folder: str | Path, measurements: list[dict[str, Any]], *, settings: dict[str, Any] | None = None,
                   manifest: str | None = "manifest.toml") -> Path:
    """Write measurements (from synthetic_drops, or any dicts with the drop's values and time_s, hip_height_m) as
    one CSV per drop (its values in the header) and, when `manifest` is a name, a TOML manifest listing them with
    `settings` (shared config values). Returns the folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    listed = []
    for m in measurements:
        values = {k: v for k, v in m.items() if k not in ("time_s", "hip_height_m")}
        name = drop_file_name(values)
        write_measured(folder / name, m["time_s"], m["hip_height_m"], {**(settings or {}), **values})
        listed.append((name, values))
    if manifest:
        fmt = lambda v: str(v).lower() if isinstance(v, bool) else repr(v) if isinstance(v, str) else f"{v:g}"
        lines = ["# measured drops (docs/compare.md)"]
        if settings:
            lines += ["[settings]", *(f"{k} = {fmt(v)}" for k, v in settings.items())]
        for name, values in listed:
            lines += ["", "[[drop]]", f'file = "{name}"', *(f"{k} = {fmt(v)}" for k, v in values.items())]
        (folder / manifest).write_text("\n".join(lines) + "\n")
    return folder
