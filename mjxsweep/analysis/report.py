"""Files from the reduced-order analysis: `analysis.h5` on the simulation's grid axes, and the paper-style figures.

Everything here is host-side NumPy/h5py/matplotlib (Agg); the numbers come from `mjxsweep.analysis.pendulum`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import time
from pathlib import Path

import matplotlib
import numpy as np
from matplotlib.cm import ScalarMappable
from matplotlib.colors import Normalize
from matplotlib.figure import Figure

from ..storage import make_dir, write_atomic, write_figure, write_labelled, write_scale
from . import pendulum as an

PAPER_LAM = tuple(round(0.05 * i, 10) for i in range(21))
PAPER_DELAY_S = tuple(round(0.005 * i, 10) for i in range(15))  # 0 .. 70 ms
PAPER_FREQ_HZ = (20.0, 50.0, 100.0, 250.0, 1000.0)
PAPER_DUTY = (0.25, 0.5, 1.0)
FIGURE_LAM = (0.0, 0.7)  # the paper's two cases: fully active, and 70 % passive
AXES = ("lam", "delay_s", "freq_hz", "duty")
UNITS = {"lam": "1 (passive fraction)", "delay_s": "s", "freq_hz": "Hz", "duty": "1 (fraction of the period)"}


def scalar_report(params: an.PendulumParams, lam: float, delay_s: float, freq_hz: float, duty: float,
                  dt: float = 5e-4, min_on_s: float = 1e-3, order: int = 3) -> dict:
    """Plain-Python numbers for one configuration (for a CLI `--json`).

    Keys: lam, delay_s, freq_hz, duty, k_passive, k_active (Nm/rad); critical_delay_s (exact) and
    pade_critical_delay_s (Padé-`order`), math.inf when stable for every delay; delay_lower_bound_s = B/K_a
    (math.inf at λ = 1); dominant_pole_real/imag (1/s,
    Padé model at delay_s); spectral_radius (sampled loop, < 1 stable) and growth_rate_per_s = f·ln ρ (1/s);
    stable_continuous, stable_pade, stable_sampled (bools). Note json.dumps writes math.inf as `Infinity` (pass allow_nan=False to forbid it).
    """
    rho = float(an.stability_map(params, [lam], [delay_s], [freq_hz], [duty], dt=dt,  # first: its checks of the
                                 min_on_s=min_on_s)["spectral_radius"].item())  # axes, dt and memory
    k_passive, k_active = params.gains(lam)
    plant = (params.inertia, params.damping, k_passive, k_active, params.mgl)
    crit = an.critical_delay(*plant)
    crit_pade = an.pade_critical_delay(*plant, order=order)
    pole = an.poles(*plant, delay_s, order=order)[0]
    return {
        "lam": float(lam), "delay_s": float(delay_s), "freq_hz": float(freq_hz), "duty": float(duty),
        "k_passive": float(k_passive), "k_active": float(k_active),
        "critical_delay_s": float(crit), "pade_critical_delay_s": float(crit_pade),
        "delay_lower_bound_s": float(an.delay_lower_bound(params, lam)),
        "dominant_pole_real": float(pole.real), "dominant_pole_imag": float(abs(pole.imag)),
        "spectral_radius": float(rho), "growth_rate_per_s": float(freq_hz * np.log(rho)) if rho > 0 else -math.inf,
        "stable_continuous": bool(delay_s < crit), "stable_pade": bool(pole.real < 0), "stable_sampled": bool(rho < 1),
    }


def _write_h5(path: Path, result: dict, params: an.PendulumParams, dt: float, min_on_s: float) -> None:
    """analysis.h5: axes as HDF5 dimension scales, grid datasets attached to them (storage's atomic, sealed writer)."""

    def fill(f) -> None:
        f.attrs["params"] = json.dumps(dataclasses.asdict(params))
        f.attrs["dt_s"] = dt
        f.attrs["min_on_s"] = min_on_s
        f.attrs["model"] = ("I θ'' + B θ' + (K_p + mgl) θ + K_a θ(t − τ) = 0, "
                            "K_p = λ K_total, K_a = (1 − λ) K_total; "
                            "sampled-data loop with the simulation's timing (mjxsweep.analysis.pendulum.spectral_radius)")
        scales = {name: write_scale(f, name, np.asarray(result[name], dtype=np.float64), UNITS[name]) for name in AXES}
        grid = {
            "spectral_radius": (result["spectral_radius"].astype(np.float64), "1 (|eigenvalue| per control period)"),
            # uint8, not HDF5's bool enum, so netCDF readers (xarray/h5netcdf) take it too.
            "stable": (result["stable"].astype(np.uint8), "1 = stable (spectral_radius < 1), 0 = unstable"),
            "growth_rate_per_s": (result["growth_rate_per_s"].astype(np.float64),
                                  "1/s (freq_hz · ln spectral_radius)"),
        }
        for name, (data, units) in grid.items():
            write_labelled(f, name, data, [scales[a] for a in AXES], units, label=True)
        for name, doc in (("critical_delay_s", "exact continuous-time delay margin (inf: stable for every delay)"),
                          ("pade_critical_delay_s", "delay margin of the Padé-3 model (inf: stable for every delay)")):
            write_labelled(f, name, np.asarray(result[name], dtype=np.float64), [scales["lam"]], "s", doc, label=True)
    write_atomic(path, fill)


def _plant(params: an.PendulumParams, lam: float) -> tuple[float, float, float, float, float]:
    k_passive, k_active = params.gains(lam)
    return params.inertia, params.damping, k_passive, k_active, params.mgl


def _params_label(params: an.PendulumParams) -> str:
    return (f"I = {params.inertia:.4g} kg·m², B = {params.damping:.4g} Nms/rad, K_total = {params.k_total:.5g} Nm/rad, "
            f"mgl = {params.mgl:.4g} Nm/rad")


def _fig_poles(path: Path, params: an.PendulumParams, fig: Figure | None = None) -> None:
    """Padé-3 pole map over delays 0..60 ms: λ = 0 (×) and λ = 0.7 (○), coloured by delay; full view and zoom."""
    delays = np.linspace(0.0, 0.06, 25)
    cmap = matplotlib.colormaps["viridis"]
    fig = fig if fig is not None else Figure(figsize=(12.5, 4.8))
    axes = fig.subplots(1, 2)
    dominant = []
    for lam, marker in zip(FIGURE_LAM, ("x", "o")):
        for d in delays:
            p = an.poles(*_plant(params, lam), d)
            dominant.append(p[0])
            style = dict(marker=marker, color=cmap(d / delays[-1]), s=22, linewidths=1.0)
            if marker == "o":
                style.update(facecolors="none", edgecolors=cmap(d / delays[-1]))
                style.pop("color")
            for ax in axes:
                ax.scatter(p.real, p.imag, **style)
    dominant = np.array(dominant)
    # The Padé poles of small delays sit near −4.6/τ (off to −∞ as τ → 0): the wide view stops at ~10 ms.
    axes[0].set_xlim(-500.0, 20.0)
    axes[0].set_ylim(-500.0, 500.0)
    pad = 1.0 + 0.1 * np.ptp(dominant.real)
    axes[1].set_xlim(dominant.real.min() - pad, max(dominant.real.max() + pad, 1.0))
    axes[1].set_ylim(0.0, 1.2 * np.abs(dominant.imag).max() + 1.0)
    axes[0].set_title("Padé-3 poles, delay 0–60 ms: × λ=0, ○ λ=0.7")
    axes[1].set_title("zoom: dominant poles (upper half)")
    fig.suptitle(_params_label(params), fontsize=9)
    for ax in axes:
        ax.axvline(0.0, color="k", lw=0.8)
        ax.axhline(0.0, color="0.7", lw=0.5)
        ax.set_xlabel("Re s (1/s)")
        ax.set_ylabel("Im s (rad/s)")
    sm = ScalarMappable(cmap=cmap, norm=Normalize(0, 1e3 * delays[-1]))
    fig.colorbar(sm, ax=axes, label="delay (ms)")
    write_figure(fig, path, dpi=120)


def _fig_step(path: Path, params: an.PendulumParams, delays=(0.0, 0.02, 0.04, 0.06, 0.12, 0.18), fig: Figure | None = None) -> None:
    """Unit-step responses, Padé-3 (dashed) vs the exact delay (solid), for λ = 0 and λ = 0.7."""
    fig = fig if fig is not None else Figure(figsize=(11, 4))
    axes = fig.subplots(1, 2, sharey=True)
    cmap = matplotlib.colormaps["plasma"]
    for ax, lam in zip(axes, FIGURE_LAM):
        for i, d in enumerate(delays):
            color = cmap(i / max(len(delays) - 1, 1) * 0.85)
            t, th = an.step_response(*_plant(params, lam), d, t_end=1.5, dt=2e-4, exact=True)
            tp, thp = an.step_response(*_plant(params, lam), d, t_end=1.5, dt=2e-4, exact=False)
            ax.plot(t, th, color=color, lw=1.4, label=f"{1e3 * d:g} ms")
            ax.plot(tp, thp, color=color, lw=1.0, ls="--")
        ax.set_title(f"λ = {lam:g}: exact delay (solid), Padé-3 (dashed)")
        ax.set_xlabel("t (s)")
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("θ / θ_d step")
    axes[0].legend(title="delay", fontsize=8)
    fig.tight_layout()
    write_figure(fig, path, dpi=120)


def _fig_critical(path: Path, params: an.PendulumParams, grid_delay_max_s: float, fig: Figure | None = None) -> None:
    """Exact and Padé-3 delay margins vs λ (ms), with the lower bound B/K_a; λ where the loop is stable for every
    delay is marked."""
    lam = np.linspace(0.0, 1.0, 201)
    exact = np.array([an.critical_delay(*_plant(params, x)) for x in lam])
    pade = np.array([an.pade_critical_delay(*_plant(params, x)) for x in lam])
    bound = np.array([an.delay_lower_bound(params, x) for x in lam])
    fig = fig if fig is not None else Figure(figsize=(6.5, 4.2))
    ax = fig.subplots()
    ax.plot(lam, 1e3 * exact, "k-", lw=1.6, label="exact (crossing frequency)")
    ax.plot(lam, 1e3 * pade, "C1--", lw=1.4, label="Padé-3 model")
    ax.plot(lam, np.where(np.isfinite(bound), 1e3 * bound, np.nan), "C3:", lw=1.4,
            label="lower bound B/K_a (any I, mgl)")
    ax.axhspan(0.0, 1e3 * grid_delay_max_s, color="C0", alpha=0.1, label="delays of the grid")
    always = ~np.isfinite(exact)
    if always.any():
        ax.axvspan(lam[always].min(), 1.0, color="C2", alpha=0.12, label="stable for every delay (exact)")
    finite = np.concatenate([exact[np.isfinite(exact)], pade[np.isfinite(pade)]])
    # The margin soars at the edge of the always-stable range; cap the axis so the small-λ margins stay legible.
    cap = max(3.0 * grid_delay_max_s, 2.0 * exact[0] if np.isfinite(exact[0]) else 0.0)
    top = 1e3 * max(min(finite.max(), cap) if finite.size else 0.0, grid_delay_max_s)
    ax.set_ylim(0.0, 1.15 * top + 1.0)
    ax.set_xlim(0.0, 1.0)
    ax.set_xlabel("λ (passive fraction)")
    ax.set_ylabel("critical delay (ms)")
    ax.set_title(_params_label(params), fontsize=7)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    write_figure(fig, path, dpi=120)


def _edges(x: np.ndarray) -> np.ndarray:
    """Cell edges for pcolormesh of centres x (n,) -> (n + 1,); a single value gets a unit-width cell."""
    if x.size == 1:
        return np.array([x[0] - 0.5, x[0] + 0.5])
    mid = 0.5 * (x[1:] + x[:-1])
    return np.concatenate([[2 * x[0] - mid[0]], mid, [2 * x[-1] - mid[-1]]])


def _fig_sampled(path: Path, result: dict, fig: Figure | None = None) -> None:
    """Stable / unstable over λ × delay, panels duty (rows) × frequency (columns).

    Colour is the growth rate f·ln ρ (1/s) on a scale split at 0 (greens stable, reds unstable), so the margin
    shows even where every cell is stable and compares across frequencies (ρ itself is per control period);
    dots mark unstable cells, the black line is the continuous-time critical delay (when in range).
    """
    lam, delay, freq, duty = (np.asarray(result[k]) for k in AXES)
    rate = np.clip(np.asarray(result["growth_rate_per_s"]), -1e3, 1e3)
    crit = 1e3 * np.asarray(result["critical_delay_s"])
    bound = max(float(np.abs(rate).max()), 1e-3)
    norm = matplotlib.colors.TwoSlopeNorm(vmin=-bound, vcenter=0.0, vmax=bound)
    fig = fig if fig is not None else Figure(figsize=(2.6 * freq.size + 1.5, 2.4 * duty.size + 1.0))
    axes = fig.subplots(duty.size, freq.size, squeeze=False, sharex=True, sharey=True)
    mesh = None
    for r, u in enumerate(duty):
        for c, f in enumerate(freq):
            ax = axes[r, c]
            mesh = ax.pcolormesh(_edges(lam), _edges(1e3 * delay), rate[:, :, c, r].T, cmap="RdYlGn_r", norm=norm,
                                 shading="flat")
            unstable = ~np.asarray(result["stable"])[:, :, c, r].T  # (delay, lam)
            yy, xx = np.nonzero(unstable)
            ax.plot(lam[xx], 1e3 * delay[yy], "k.", ms=2)
            ax.plot(lam, np.where(np.isfinite(crit), crit, np.nan), "k-", lw=1.0)
            ax.set_ylim(_edges(1e3 * delay)[[0, -1]])
            ax.set_title(f"{f:g} Hz, duty {u:g}\n{int(unstable.sum())}/{unstable.size} unstable", fontsize=8)
            if c == 0:
                ax.set_ylabel("delay (ms)", fontsize=8)
            if r == duty.size - 1:
                ax.set_xlabel("λ", fontsize=8)
    fig.colorbar(mesh, ax=axes, label="growth rate f·ln ρ (1/s); < 0 stable, dots: unstable cells")
    fig.suptitle("sampled-data loop with the simulation's timing; black line: continuous-time critical delay",
                 fontsize=9)
    write_figure(fig, path, dpi=110)


def run_analysis(out_dir, params: an.PendulumParams | None = None, lam=None, delay_s=None, freq_hz=None,
                 duty=None, dt: float = 5e-4, min_on_s: float = 1e-3) -> dict:
    """Compute the stability map on the grid and write `analysis.h5` plus four PNG figures into `out_dir`.

    Defaults: PendulumParams.paper() and the paper's grid (21 λ × 15 delays 0..70 ms × 5 freqs × 3 duty).
    Returns {"h5", "poles_png", "step_png", "critical_delay_png", "sampled_map_png"} (str paths) and scalars:
    critical_delay_s / pade_critical_delay_s / delay_lower_bound_s at λ = 0 and 0.7 (keys "..._lam0",
    "..._lam0.7", inf = never unstable), n_cells, n_stable, max_spectral_radius, max_growth_rate_per_s, elapsed_s.
    """
    t0 = time.perf_counter()
    out = Path(out_dir)
    params = params if params is not None else an.PendulumParams.paper()
    result = an.stability_map(params,
                              PAPER_LAM if lam is None else lam,
                              PAPER_DELAY_S if delay_s is None else delay_s,
                              PAPER_FREQ_HZ if freq_hz is None else freq_hz,
                              PAPER_DUTY if duty is None else duty, dt=dt, min_on_s=min_on_s)
    make_dir(out, "out_dir")  # after the inputs are checked: a refused run leaves nothing
    paths = {
        "h5": out / "analysis.h5",
        "poles_png": out / "analysis_poles.png",
        "step_png": out / "analysis_step.png",
        "critical_delay_png": out / "analysis_critical_delay.png",
        "sampled_map_png": out / "analysis_sampled_map.png",
    }
    _write_h5(paths["h5"], result, params, dt, min_on_s)
    _fig_poles(paths["poles_png"], params)
    _fig_step(paths["step_png"], params)
    _fig_critical(paths["critical_delay_png"], params, float(np.max(result["delay_s"])))
    _fig_sampled(paths["sampled_map_png"], result)
    report: dict = {k: str(v) for k, v in paths.items()}
    for lam_fig in FIGURE_LAM:
        plant = _plant(params, lam_fig)
        report[f"critical_delay_s_lam{lam_fig:g}"] = an.critical_delay(*plant)
        report[f"pade_critical_delay_s_lam{lam_fig:g}"] = an.pade_critical_delay(*plant)
        report[f"delay_lower_bound_s_lam{lam_fig:g}"] = an.delay_lower_bound(params, lam_fig)
    report["n_cells"] = int(result["stable"].size)
    report["n_stable"] = int(result["stable"].sum())
    report["max_spectral_radius"] = float(result["spectral_radius"].max())
    report["max_growth_rate_per_s"] = float(result["growth_rate_per_s"].max())
    report["elapsed_s"] = time.perf_counter() - t0
    return report
