"""λ*_p from results files: the boundary of P(viable) ≥ p along λ per delay, rate and duty (with its 95 % interval
from the Wilson ends), how far it moves from the deterministic λ*, and the figure of λ*_p against delay per rate
for several files (e.g. jitter levels). Files in, arrays and figures out; nothing is simulated here.

For a samples file λ*_p is `core.samples.lam_star_p` of `p_viable` (the point estimate), and its interval's ends
are λ*_p of `p_viable_hi` (lower end: the smallest λ from which no larger λ is surely below p) and of
`p_viable_lo` (upper end: from which every larger λ surely reaches p, at 95 %). For a deterministic file it is
the same scan of `viable` (p = 1 or 0), the grid's λ*.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from ..core.config import ConfigError
from ..core.samples import lam_star_p
from ..storage import read_results, write_figure

CORE = ("lam", "delay_s", "freq_hz", "duty")


def _check(data: dict[str, Any], path) -> None:
    dims = [d for d in data["axes"] if d != "sample"]
    if tuple(dims) != CORE:
        raise ConfigError(f"file: {path} has the axes {', '.join(dims)}; λ*_p needs a sweep over λ, delay, rate and "
                          "duty only (and samples)")


def lam_star_of(path: str | Path, p: float = 0.95) -> dict[str, Any]:
    """λ*_p (delay, freq, duty) of a results file, with `lo` and `hi` (its interval; equal to it for a deterministic
    file), the axes and the number of samples (1: deterministic)."""
    data = read_results(path)
    _check(data, path)
    lam = np.asarray(data["axes"]["lam"], float)
    m = data["metrics"]
    if "p_viable" in m:
        star, lo, hi = (lam_star_p(m[k], lam, p, axis=0) for k in ("p_viable", "p_viable_hi", "p_viable_lo"))
        n = len(data["axes"]["sample"])
    else:
        star = lo = hi = lam_star_p(np.asarray(m["viable"], float), lam, 0.5, axis=0)
        n = 1
    return {"star": star, "lo": lo, "hi": hi, "samples": n, "p": p, "config": data["config"],
            "delay_ms": np.asarray(data["axes"]["delay_s"]) * 1e3, "freq_hz": np.asarray(data["axes"]["freq_hz"]),
            "duty": np.asarray(data["axes"]["duty"])}


def shifts(reference: dict[str, Any], other: dict[str, Any]) -> dict[str, Any]:
    """How far `other`'s λ*_p lies from `reference`'s (both from lam_star_of over the same delays, rates and duties):
    the shift per cell (nan where either is nan), and per (freq, duty) its mean and max over the delays where both
    exist, and the delays where only the reference has a λ* (no λ reaches p any more)."""
    for k in ("delay_ms", "freq_hz", "duty"):
        if not np.allclose(reference[k], other[k]):
            raise ConfigError(f"{k}: the two files' axes differ")
    d = other["star"] - reference["star"]
    both = np.isfinite(d)
    mean = np.where(both.any(axis=0), np.nansum(np.where(both, d, 0), axis=0) / np.maximum(both.sum(axis=0), 1),
                    np.nan)
    peak = np.where(both.any(axis=0), np.max(np.where(both, d, -np.inf), axis=0), np.nan)
    lost = np.isfinite(reference["star"]) & np.isnan(other["star"])
    return {"shift": d, "mean": mean, "max": peak, "lost": lost}


def plot_lam_star_curves(files: dict[str, str | Path], path: str | Path, p: float = 0.95, duty_index: int = -1,
                         title: str = "") -> Path:
    """λ*_p against delay, one panel per rate, one line per file (label -> path; e.g. jitter levels), at one duty;
    the shaded band is each samples file's 95 % interval."""
    stars = {label: lam_star_of(f, p) for label, f in files.items()}
    first = next(iter(stars.values()))
    freq = first["freq_hz"]
    fig = Figure(figsize=(2.9 * freq.size + 0.6, 3.3), layout="constrained")
    axes = fig.subplots(1, freq.size, sharey=True, squeeze=False)[0]
    colours = [f"C{i}" for i in range(len(stars))]
    for (label, s), colour in zip(stars.items(), colours):
        d = duty_index % s["duty"].size
        for c, ax in enumerate(axes):
            ax.plot(s["delay_ms"], s["star"][:, c, d], "o-", ms=3, lw=1.3, color=colour,
                    label=label if c == 0 else None)
            if s["samples"] > 1:
                ax.fill_between(s["delay_ms"], s["lo"][:, c, d], s["hi"][:, c, d], color=colour, alpha=0.18, lw=0)
    for c, ax in enumerate(axes):
        ax.set_title(f"{freq[c]:.4g} Hz, DC {first['duty'][duty_index % first['duty'].size]:.0%}", fontsize=9)
        ax.set_xlabel("delay (ms)")
        ax.set_ylim(-0.03, 1.03)
    axes[0].set_ylabel(rf"$\lambda^*_{{{p:g}}}$ (missing: no $\lambda$ reaches p)")
    axes[0].legend(fontsize=7, loc="lower right")
    if title:
        fig.suptitle(title, fontsize=9)
    return write_figure(fig, Path(path), dpi=120)
