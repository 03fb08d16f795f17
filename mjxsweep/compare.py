"""Sim-to-real: compare a measured hip-height trajectory of a drop test with the simulation of the same configuration.

CSV format (documented in docs/compare.md): optional header lines `# key = value` for lam, freq_hz, delay_ms, duty
(and any SweepConfig scalar such as drop_height_m), then a header row `time_s,hip_height_m` and one row per sample.
Time 0 is the release; any sampling rate. Command-line values override the header.

e_sim2real, as in the paper, is the mean squared error of the vertical hip trajectory normalised by the maximum
leg length: mean(((h_measured − h_sim) / L)²), with L = 0.32 m for the leg; the RMS error in mm is reported too.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .config import FIELDS, ConfigError, SweepConfig, make_config, unknown_key_error  # noqa: E402
from .grid import delay_steps, on_steps, period_steps  # noqa: E402
from .oracle import plain_rollout  # noqa: E402
from .robots import get_robot  # noqa: E402

CONFIG_KEYS = ("lam", "freq_hz", "delay_ms", "duty")


def read_measured(path: str | Path) -> tuple[dict[str, float], np.ndarray, np.ndarray]:
    """Header values, times (s) and hip heights (m) of a measured CSV; errors name the line."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"measured: file {str(path)!r} does not exist")
    header: dict[str, float] = {}
    rows: list[tuple[float, float]] = []
    with path.open(newline="") as fh:
        names = None
        for lineno, line in enumerate(fh, 1):
            text = line.strip()
            if not text:
                continue
            if text.startswith("#"):
                if "=" in text:
                    key, value = (p.strip() for p in text[1:].split("=", 1))
                    try:
                        header[key] = float(value)
                    except ValueError:
                        raise ConfigError(f"measured: line {lineno}: {key} = {value!r} is not a number") from None
                continue
            cells = next(csv.reader([text]))
            if names is None:
                names = [c.strip() for c in cells]
                if names[:2] != ["time_s", "hip_height_m"]:
                    raise ConfigError(f"measured: line {lineno}: the columns must be time_s,hip_height_m (got {names})")
                continue
            try:
                rows.append((float(cells[0]), float(cells[1])))
            except (ValueError, IndexError):
                raise ConfigError(f"measured: line {lineno}: expected two numbers, got {text!r}") from None
            if not all(map(math.isfinite, rows[-1])):
                raise ConfigError(f"measured: line {lineno}: {text!r} is not a finite time and height")
    if len(rows) < 10:
        raise ConfigError(f"measured: {path} has {len(rows)} samples; at least 10 are needed")
    t, h = np.array(rows).T
    if np.any(np.diff(t) <= 0):
        raise ConfigError("measured: time_s must increase strictly")
    return header, t, h


def simulate_configuration(config: SweepConfig, lam: float, freq_hz: float, delay_ms: float, duty: float,
                           duration_s: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Hip heights (m) of one configuration on MuJoCo C, at t_j = (j+1)·dt; and the leg length (m)."""
    dt = config.timestep_s
    robot = get_robot(config.robot)
    m = robot.load(config.model or None, timestep_s=dt)
    layout = robot.layout(m)
    per = int(period_steps(np.array([freq_hz]), dt)[0])
    out = plain_rollout(robot, m, lam=lam, k_total=config.scalar("k_total"), q_ref=math.radians(config.knee_rest_deg),
                        delay=int(delay_steps(np.array([delay_ms * 1e-3]), dt)[0]), period=per,
                        on=int(on_steps(np.array([per]), np.array([duty]), config.min_on_ms * 1e-3, dt)[0]),
                        torque_limit=config.torque_limit_nm, drop_height_m=config.scalar("drop_height_m"),
                        n_steps=int(math.ceil(duration_s / dt)), layout=layout)
    t = dt * np.arange(1, out["heights"].size + 1)
    return t, out["heights"], layout.leg_length_m


def e_sim2real(t_meas, h_meas, t_sim, h_sim, leg_length: float, offset_s: float = 0.0) -> dict[str, float]:
    """Errors over the measured samples that the (shifted) simulation covers."""
    t = np.asarray(t_meas) + offset_s
    inside = (t >= t_sim[0]) & (t <= t_sim[-1])
    sim = np.interp(t[inside], t_sim, h_sim)
    err = np.asarray(h_meas)[inside] - sim
    return {"e_sim2real": float(np.mean((err / leg_length) ** 2)), "rmse_m": float(np.sqrt(np.mean(err**2))),
            "samples": int(inside.sum())}


def best_offset(t_meas, h_meas, t_sim, h_sim, leg_length: float, search_s: float = 0.1, step_s: float = 1e-3) -> float:
    """Time shift (s, added to the measured times) within ± search_s that minimises e_sim2real."""
    shifts = np.arange(-search_s, search_s + step_s / 2, step_s)
    errs = [e_sim2real(t_meas, h_meas, t_sim, h_sim, leg_length, s)["e_sim2real"] for s in shifts]
    return float(shifts[int(np.argmin(errs))])


def compare_measured(path: str | Path, overrides: dict[str, Any] | None = None, offset: float | str = "auto",
                     plot_path: str | Path | None = None) -> dict[str, Any]:
    """Compare a measured CSV with its simulation; returns the errors, the configuration and the offset used."""
    header, t, h = read_measured(path)
    values = {**header, **{k: v for k, v in (overrides or {}).items() if v is not None}}
    missing = [k for k in CONFIG_KEYS if k not in values]
    if missing:
        raise ConfigError(f"measured: {', '.join(missing)} not given in the CSV header or on the command line")
    extra = {k: v for k, v in values.items() if k not in CONFIG_KEYS}
    for k in extra:
        if k not in FIELDS:
            raise unknown_key_error(k)
    config = make_config({"lam": [values["lam"]], "freq_hz": [values["freq_hz"]], "delay_ms": [values["delay_ms"]],
                          "duty": [values["duty"]], **extra})
    t_sim, h_sim, leg = simulate_configuration(config, values["lam"], values["freq_hz"], values["delay_ms"],
                                               values["duty"], duration_s=float(t[-1]) + 0.2)
    shift = best_offset(t, h, t_sim, h_sim, leg) if offset == "auto" else float(offset)
    result = {**e_sim2real(t, h, t_sim, h_sim, leg, shift), "offset_s": shift, "leg_length_m": leg,
              **{k: float(values[k]) for k in CONFIG_KEYS}}
    if plot_path is not None:
        fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
        ax.plot(t_sim, h_sim, "k-", lw=1.5, label="simulation (MuJoCo C)")
        ax.plot(t + shift, h, ".", ms=2.5, color="tab:red", label=f"measured (shifted {shift * 1e3:+.0f} ms)")
        ax.set_xlabel("time since release (s)")
        ax.set_ylabel("hip height (m)")
        ax.set_title(f"λ={values['lam']:g}, {values['freq_hz']:g} Hz, {values['delay_ms']:g} ms, DC {values['duty']:.0%}: "
                     f"e_sim2real = {result['e_sim2real']:.2e}, RMS {result['rmse_m'] * 1e3:.1f} mm")
        ax.legend()
        fig.savefig(plot_path, dpi=130)
        plt.close(fig)
        result["figure"] = str(plot_path)
    return result
