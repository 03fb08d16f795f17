"""Figures drawn from a results file (never from live simulation state): stability maps and hip trajectories."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from ..analysis.link import agreement, analytic_stable
from ..core.config import ConfigError
from ..robots import ModelError
from ..storage.results import make_dir, read_results, write_figure

FAILED_GREY = "#c8c8c8"


def _edges(values: np.ndarray) -> np.ndarray:
    """Cell edges around (possibly uneven) axis values, for pcolormesh."""
    v = np.asarray(values, float)
    if v.size == 1:
        return np.array([v[0] - 0.5, v[0] + 0.5])
    mid = 0.5 * (v[1:] + v[:-1])
    return np.concatenate([[2 * v[0] - mid[0]], mid, [2 * v[-1] - mid[-1]]])


def draw_map(ax, delay_ms: np.ndarray, lam: np.ndarray, settling: np.ndarray, viable: np.ndarray, *,
             vmax: float, boundary: np.ndarray | None = None, dots: bool | None = None):
    """One λ × delay map: failed cells grey, viable cells coloured by settling time (s). Arrays are (lam, delay)."""
    ax.pcolormesh(_edges(delay_ms), _edges(lam), np.where(viable, np.nan, 1.0), cmap=ListedColormap([FAILED_GREY]),
                  vmin=0, vmax=1, shading="flat")
    mesh = ax.pcolormesh(_edges(delay_ms), _edges(lam), np.where(viable, settling, np.nan), cmap="viridis",
                         vmin=0.0, vmax=vmax, shading="flat")
    dense = lam.size * delay_ms.size > 2000
    if dense and lam.size > 1 and delay_ms.size > 1:  # dense maps: a boundary contour reads better than cells
        ax.contour(delay_ms, lam, viable.astype(float), levels=[0.5], colors="k", linewidths=0.8)
    if boundary is not None and lam.size > 1 and delay_ms.size > 1:
        ax.contour(delay_ms, lam, boundary.astype(float), levels=[0.5], colors="crimson", linewidths=1.2,
                   linestyles="--")
    return mesh


def _first(a) -> np.ndarray:
    """The four core axes of a dataset, at the first value of every leading axis (sample, drop height, K_total,
    model options)."""
    a = np.asarray(a)
    return a[(0,) * (a.ndim - 4)]


def _grid(data: dict[str, Any]):
    """The four core axes and the maps; a swept drop height or K_total is shown at its first value."""
    ax = data["axes"]
    m = data["metrics"]
    return (ax["lam"], ax["delay_s"] * 1e3, ax["freq_hz"], ax["duty"], _first(m["settling_time_s"]),
            _first(m["viable"]).astype(bool))


def plot_map_at(data: dict[str, Any], path: Path, freq_index: int = -1, duty_index: int = -1,
                boundary: np.ndarray | None = None, fig: Figure | None = None) -> Path:
    """The paper's 1 kHz figure: λ × delay at one frequency and duty (default: the highest of each)."""
    lam, delay, freq, duty, settle, viable = _grid(data)
    fi = freq_index % freq.size
    di = duty_index % duty.size
    fig = fig if fig is not None else Figure(figsize=(6.4, 4.8), layout="constrained")
    ax = fig.subplots()
    vmax = float(data["config"]["max_settling_s"])
    mesh = draw_map(ax, delay, lam, settle[:, :, fi, di], viable[:, :, fi, di], vmax=vmax,
                    boundary=None if boundary is None else boundary[:, :, fi, di])
    fig.colorbar(mesh, ax=ax, label="settling time (s), viable landings")
    ax.set_xlabel("sensorimotor delay (ms)")
    ax.set_ylabel(r"passive compliance ratio $\lambda$")
    n_ok = int(viable[:, :, fi, di].sum())
    ax.set_title(f"{freq[fi]:g} Hz, duty {duty[di]:.0%}: {n_ok}/{viable[:, :, fi, di].size} viable (grey: failed)")
    write_figure(fig, path, dpi=130)
    return path


def spread(n: int, most: int) -> np.ndarray:
    """Up to `most` indices spread evenly over range(n), ends included."""
    return np.unique(np.round(np.linspace(0, n - 1, min(n, most))).astype(int))


def draw_panels(freq: np.ndarray, duty: np.ndarray, path: Path, draw, label: str, max_cols: int = 5,
                max_rows: int = 4, fig: Figure | None = None) -> Path:
    """Duty cycle (rows) × control frequency (columns) panels (dense grids: an even subset): `draw(ax, c, r)` draws
    panel (frequency c, duty r) and returns its mesh and title; one colour bar with `label`."""
    cols, rows = spread(freq.size, max_cols), spread(duty.size, max_rows)
    fig = fig if fig is not None else Figure(figsize=(2.6 * cols.size + 1.2, 2.3 * rows.size + 0.6), layout="constrained")
    axes = fig.subplots(rows.size, cols.size, sharex=True, sharey=True, squeeze=False)
    mesh = None
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            ax = axes[i, j]
            mesh, title = draw(ax, c, r)
            ax.set_title(title, fontsize=9)
            if i == rows.size - 1:
                ax.set_xlabel("delay (ms)")
            if j == 0:
                ax.set_ylabel(r"$\lambda$")
    fig.colorbar(mesh, ax=axes, label=label, shrink=0.8)
    write_figure(fig, path, dpi=110)
    return path


def plot_panels(data: dict[str, Any], path: Path, boundary: np.ndarray | None = None,
                max_cols: int = 5, max_rows: int = 4, fig: Figure | None = None) -> Path:
    """Duty cycle (rows) × control frequency (columns) panels of λ × delay maps (dense grids: an even subset)."""
    lam, delay, freq, duty, settle, viable = _grid(data)
    vmax = float(data["config"]["max_settling_s"])

    def draw(ax, c, r):
        mesh = draw_map(ax, delay, lam, settle[:, :, c, r], viable[:, :, c, r], vmax=vmax,
                        boundary=None if boundary is None else boundary[:, :, c, r])
        return mesh, f"{freq[c]:.4g} Hz, DC {duty[r]:.0%}: {viable[:, :, c, r].mean():.0%}"
    return draw_panels(freq, duty, path, draw, "settling time (s); grey: failed", max_cols, max_rows, fig)


PROBABILITY_LEVELS = (0.5, 0.95)  # the contours drawn on P(viable) maps


def draw_probability(ax, delay_ms: np.ndarray, lam: np.ndarray, p: np.ndarray,
                     levels: tuple[float, ...] = PROBABILITY_LEVELS):
    """One λ × delay map of P(viable) (arrays (lam, delay)), with contours at `levels`."""
    mesh = ax.pcolormesh(_edges(delay_ms), _edges(lam), p, cmap="cividis", vmin=0.0, vmax=1.0, shading="flat")
    if lam.size > 1 and delay_ms.size > 1 and np.ptp(p) > 0:
        cs = ax.contour(delay_ms, lam, p, levels=list(levels), colors=["w", "crimson"][:len(levels)],
                        linewidths=1.0)
        ax.clabel(cs, fontsize=6, fmt="%.2g")
    return mesh


def plot_probability_panels(data: dict[str, Any], path: Path, max_cols: int = 5, max_rows: int = 4,
                            fig: Figure | None = None) -> Path:
    """Duty (rows) × frequency (columns) panels of P(viable) over λ × delay, from a samples file."""
    lam, delay, freq, duty = (data["axes"][k] for k in ("lam", "delay_s", "freq_hz", "duty"))
    p = _first(data["metrics"]["p_viable"])
    draw = lambda ax, c, r: (draw_probability(ax, delay * 1e3, lam, p[:, :, c, r]), f"{freq[c]:.4g} Hz, DC {duty[r]:.0%}")
    return draw_panels(freq, duty, path, draw, f"P(viable) of {len(data['axes']['sample'])} drops per cell; contours "
                       "0.5 (white), 0.95 (red)", max_cols, max_rows, fig)


def plot_probability_beside(deterministic: dict[str, Any], sampled: dict[str, Any], path: Path, duty_index: int = -1,
                            max_cols: int = 5, title: str = "") -> Path:
    """Per rate (columns): the deterministic map (top) above P(viable) of the sampled file (bottom), at one duty;
    both files over the same λ, delay, rate and duty axes."""
    lam, delay, freq, duty, settle, viable = _grid(deterministic)
    for k in ("lam", "delay_s", "freq_hz", "duty"):
        if not np.allclose(deterministic["axes"][k], sampled["axes"][k]):
            raise ConfigError(f"{k}: the two files' axes differ; give a deterministic and a sampled file of one grid")
    p = _first(sampled["metrics"]["p_viable"])
    d = duty_index % duty.size
    cols = spread(freq.size, max_cols)
    fig = Figure(figsize=(2.6 * cols.size + 1.4, 5.0), layout="constrained")
    axes = fig.subplots(2, cols.size, sharex=True, sharey=True, squeeze=False)
    vmax = float(deterministic["config"]["max_settling_s"])
    top = bottom = None
    for j, c in enumerate(cols):
        top = draw_map(axes[0, j], delay, lam, settle[:, :, c, d], viable[:, :, c, d], vmax=vmax)
        axes[0, j].set_title(f"{freq[c]:.4g} Hz, DC {duty[d]:.0%}", fontsize=9)
        bottom = draw_probability(axes[1, j], delay, lam, p[:, :, c, d])
        axes[1, j].set_xlabel("delay (ms)")
    axes[0, 0].set_ylabel("deterministic\n" + r"$\lambda$")
    axes[1, 0].set_ylabel("P(viable)\n" + r"$\lambda$")
    fig.colorbar(top, ax=axes[0, :], label="settling (s); grey: failed", shrink=0.9)
    fig.colorbar(bottom, ax=axes[1, :], label=f"P(viable), {len(sampled['axes']['sample'])} drops", shrink=0.9)
    if title:
        fig.suptitle(title, fontsize=9)
    write_figure(fig, path, dpi=110)
    return path


def plot_trajectories(data: dict[str, Any], path: Path, max_lines: int = 8, fig: Figure | None = None) -> Path:
    """Hip height over time for kept configurations (viable coloured, failed grey) and the λ = 1 reference."""
    tr = data.get("trajectories")
    fig = fig if fig is not None else Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.subplots()
    if tr is not None:
        dt = tr["dt_s"]
        flat = tr["flat_index"]
        viable = data["metrics"]["viable"].reshape(-1)[flat].astype(bool)
        order = np.r_[np.flatnonzero(viable)[: max_lines // 2], np.flatnonzero(~viable)[: max_lines // 2]]
        t = dt * np.arange(1, tr["hip_height_m"].shape[1] + 1)
        for j in order:
            label = (f"λ={tr['lam'][j]:.2f}, {tr['delay_s'][j] * 1e3:.0f} ms, {tr['freq_hz'][j]:g} Hz, "
                     f"DC {tr['duty'][j]:.0%}")
            style = dict(lw=1.2) if viable[j] else dict(color="0.6", lw=1.0, ls="-")
            ax.plot(t, tr["hip_height_m"][j], label=label + ("" if viable[j] else " (failed)"), **style)
    ref = data.get("reference")
    if ref is not None:
        h = ref["heights"]
        t = data["config"]["timestep_s"] * 10 * np.arange(1, h.size + 1)
        ax.plot(t, h, "k--", lw=1.5, label="reference λ = 1")
    ax.axhline(float(data["config"]["min_final_height_m"]), color="crimson", lw=0.8, ls=":", label="min final height")
    ax.set_xlabel("time since release (s)")
    ax.set_ylabel("hip height (m)")
    ax.legend(fontsize=7, loc="upper right")
    write_figure(fig, path, dpi=130)
    return path


def analytic_overlay(data: dict[str, Any]) -> tuple[np.ndarray | None, list[dict]]:
    """The linearised leg's sampled-data stability verdict on the file's grid, and the verdict agreement reports
    ('stable': asymptotic stability; 'response': the linear leg scored by the simulation's own rules)."""
    if data["config"].get("robot", "leg") != "leg" or len(data["axes"]) != 4:
        return None, []  # the linearised model is the single leg's, on the four core axes
    try:
        stable = analytic_stable(data)
        return stable, [agreement(data, "stable"), agreement(data, "response")]
    except (ConfigError, ModelError) as err:  # a custom model without the leg's joints: no analytic link
        warnings.warn(f"analytic overlay skipped: {err}", stacklevel=2)
        return None, []


def plot_file(path: str | Path, out_dir: str | Path | None = None, overlay: bool = True) -> list[Path]:
    """Redraw every figure of a results file into `out_dir` (default: next to the file); a samples file adds its
    P(viable) panels (its maps are those of sample 0).

    With `overlay`, the analytic stability boundary (dashed red: stable to its left/above) is drawn on the maps.
    """
    path = Path(path)
    data = read_results(path)
    out_dir = Path(out_dir) if out_dir else path.parent
    make_dir(out_dir, "out_dir")
    stem = path.stem
    boundary = analytic_overlay(data)[0] if overlay else None
    figures = [plot_map_at(data, out_dir / f"{stem}_map.png", boundary=boundary),
               plot_panels(data, out_dir / f"{stem}_panels.png", boundary=boundary),
               plot_trajectories(data, out_dir / f"{stem}_trajectories.png")]
    if "p_viable" in data["metrics"]:  # a samples file: its maps above are sample 0's
        figures.append(plot_probability_panels(data, out_dir / f"{stem}_p_viable.png"))
    return figures
