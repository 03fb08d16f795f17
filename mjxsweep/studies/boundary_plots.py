"""Figures of a boundary file (boundary.py): the boundary against the delay for every rate (the reader's view of the
paper's Fig. 5), and per panel the boundary over the sweep map of the same grid when one is given; the linearised
leg's analytic boundary beside them."""

from __future__ import annotations

import warnings
from pathlib import Path
from typing import Any

import matplotlib
import numpy as np
from matplotlib.figure import Figure

from ..core.samples import lowest_from_which_all
from ..analysis.link import analytic_stable
from ..core.config import ConfigError
from ..plots.maps import draw_map, spread
from ..robots import ModelError
from ..storage import make_dir, read_results, write_figure
from .boundary import read_boundary

FINE = 401  # λ values of the analytic boundary (step 0.0025)


def analytic_star(data: dict[str, Any]) -> np.ndarray | None:
    """The linearised leg's boundary on the file's columns (λ: the smallest λ from which every λ is stable on a
    0.0025 grid; delay: the largest delay, in whole steps, up to which every delay is stable), or None where the
    linear model does not apply (another robot, swept model axes)."""
    axes, cfg = data["axes"], data["config"]
    if cfg.get("robot", "leg") != "leg" or set(axes) != ({"delay_s", "freq_hz", "duty"} if data["along"] == "lam"
                                                         else {"lam", "freq_hz", "duty"}):
        return None
    try:
        if data["along"] == "lam":
            lam = np.linspace(0.0, 1.0, FINE)
            ok = analytic_stable({"axes": {"lam": lam, **axes}, "config": cfg})  # (lam, delay, freq, duty)
            return lowest_from_which_all(lam, ok)  # every λ at or above is stable
        dt = cfg["timestep_s"]
        hi = float(np.nanmax(np.r_[data["hi"].ravel(), data["star"].ravel(), max(cfg["delay_ms"]) * 1e-3]))
        delay = np.arange(0, int(round(hi / dt)) + 1) * dt
        ok = analytic_stable({"axes": {**axes, "delay_s": delay}, "config": cfg})  # (lam, delay, freq, duty)
        below = np.logical_and.accumulate(ok, 1)  # every delay at or below is stable
        last = below.shape[1] - 1 - np.argmax(np.flip(below, 1), axis=1)
        return np.where(below[:, 0], delay[last], np.nan)
    except (ConfigError, ModelError) as err:
        warnings.warn(f"analytic boundary skipped: {err}", stacklevel=2)
        return None


def _core(a: np.ndarray) -> np.ndarray:
    """(other core axis, freq, duty) of a column-shaped array: swept model axes at their first value."""
    return a[(0,) * (a.ndim - 3)]


def _curve(data: dict[str, Any]):
    """x axis values and label, and the boundary (x, freq, duty) with its bracket."""
    if data["along"] == "lam":
        return data["axes"]["delay_s"] * 1e3, "delay (ms)", r"$\lambda^*$ (smallest λ from which every λ lands)"
    return data["axes"]["lam"], r"$\lambda$", "delay margin (ms): every delay up to it lands"


def plot_boundary_curves(data: dict[str, Any], path: Path, analytic: np.ndarray | None, fig: Figure | None = None) -> Path:
    """The boundary against the other core axis for every rate, one panel per duty (at most 4)."""
    x, xlabel, ylabel = _curve(data)
    star = _core(data["star"])
    scale = 1.0 if data["along"] == "lam" else 1e3
    freq, duty = data["axes"]["freq_hz"], data["axes"]["duty"]
    rows = spread(duty.size, 4)
    fig = fig if fig is not None else Figure(figsize=(4.6 * rows.size + 0.6, 3.8), layout="constrained")
    axes = fig.subplots(1, rows.size, sharey=True, squeeze=False)
    colours = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, freq.size))
    for j, r in enumerate(rows):
        ax = axes[0, j]
        for c in range(freq.size):
            ax.plot(x, star[:, c, r] * scale, "-o", ms=2.5, lw=1.3, color=colours[c], label=f"{freq[c]:g} Hz")
            if analytic is not None:
                ax.plot(x, analytic[:, c, r] * scale, "--", lw=0.9, color=colours[c])
        ax.set_title(f"duty {duty[r]:.0%}" + (" (dashed: linearised leg)" if analytic is not None else ""),
                     fontsize=9)
        ax.set_xlabel(xlabel)
        if j == 0:
            ax.set_ylabel(ylabel, fontsize=9)
    axes[0, -1].legend(fontsize=7, loc="best")
    tol = data["attrs"]["tol"]
    fig.suptitle(f"boundary to {tol:g}{'' if data['along'] == 'lam' else ' ms'} from "
                 f"{int(data['attrs']['n_simulations'])} simulations", fontsize=10)
    write_figure(fig, path, dpi=120)
    return path


def plot_boundary_panels(data: dict[str, Any], path: Path, analytic: np.ndarray | None,
                         sweep: dict[str, Any] | None, fig: Figure | None = None) -> Path:
    """Duty (rows) × rate (columns) panels: the sweep's map when given, the boundary (black) and the analytic one
    (dashed red)."""
    freq, duty = data["axes"]["freq_hz"], data["axes"]["duty"]
    cols, rows = spread(freq.size, 5), spread(duty.size, 4)
    fig = fig if fig is not None else Figure(figsize=(2.6 * cols.size + 1.2, 2.3 * rows.size + 0.6), layout="constrained")
    axes = fig.subplots(rows.size, cols.size, sharex=True, sharey=True, squeeze=False)
    lam_along = data["along"] == "lam"
    other = data["axes"]["delay_s"] * 1e3 if lam_along else data["axes"]["lam"]
    mesh = None
    for i, r in enumerate(rows):
        for j, c in enumerate(cols):
            ax = axes[i, j]
            if sweep is not None:
                s_lam, s_delay = sweep["axes"]["lam"], sweep["axes"]["delay_s"] * 1e3
                fi = int(np.argmin(abs(sweep["axes"]["freq_hz"] - freq[c])))
                di = int(np.argmin(abs(sweep["axes"]["duty"] - duty[r])))
                m = sweep["metrics"]
                mesh = draw_map(ax, s_delay, s_lam, m["settling_time_s"][..., fi, di],
                                m["viable"][..., fi, di].astype(bool), vmax=float(sweep["config"]["max_settling_s"]))
            star = _core(data["star"])[:, c, r]
            if lam_along:
                ax.plot(other, star, "k-", lw=1.3, drawstyle="default")
                if analytic is not None:
                    ax.plot(other, analytic[:, c, r], "--", color="crimson", lw=1.0)
            else:
                ax.plot(star * 1e3, other, "k-", lw=1.3)
                if analytic is not None:
                    ax.plot(analytic[:, c, r] * 1e3, other, "--", color="crimson", lw=1.0)
            ax.set_title(f"{freq[c]:.4g} Hz, DC {duty[r]:.0%}", fontsize=9)
            if i == rows.size - 1:
                ax.set_xlabel("delay (ms)")
            if j == 0:
                ax.set_ylabel(r"$\lambda$")
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, label="settling time (s); grey: failed", shrink=0.8)
    fig.suptitle("black: the searched boundary" + ("; dashed red: linearised leg" if analytic is not None else ""),
                 fontsize=10)
    write_figure(fig, path, dpi=110)
    return path


def plot_boundary_file(path: str | Path, out_dir: str | Path | None = None, over: str | Path | None = None,
                       overlay: bool = True) -> list[Path]:
    """Every figure of a boundary file; `over`: a sweep file of the same columns whose maps the panels show."""
    path = Path(path)
    data = read_boundary(path)
    out_dir = Path(out_dir) if out_dir else path.parent
    make_dir(out_dir, "out_dir")
    analytic = analytic_star(data) if overlay else None
    sweep = read_results(over) if over else None
    if sweep is not None and "sample" in sweep["axes"]:
        raise ConfigError(f"over: {over} holds samples; give a deterministic sweep of the same columns")
    if sweep is not None and len(sweep["axes"]) != 4:
        raise ConfigError(f"over: {over} has swept model axes ({', '.join(sweep['axes'])}); give a sweep over λ, "
                          "delay, rate and duty only")
    if sweep is not None:
        for k in ("freq_hz", "duty"):
            if not all(np.isclose(sweep["axes"][k], v, rtol=1e-6).any() for v in data["axes"][k]):
                raise ConfigError(f"over: {over} lacks some of the boundary file's {k} values "
                                  f"({data['axes'][k].tolist()}); give a sweep of the same rates and duties")
    return [plot_boundary_curves(data, out_dir / f"{path.stem}_curves.png", analytic),
            plot_boundary_panels(data, out_dir / f"{path.stem}_panels.png", analytic, sweep)]
