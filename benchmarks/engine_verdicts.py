"""Verdicts of two or more engines on the same grid, cell by cell: agreement, where they differ and why, the leg's
two headline claims under each, and a map of the cells where they part.

    python benchmarks/engine_verdicts.py PYBULLET.h5 NATIVE.h5 [MJX.h5] --map docs/figures/engines_paper_grid.png

The first file is compared with each other one. A differing cell is explained by the pair of statuses (e.g.
"ok -> not_settled"), and counted as near a threshold when either file's settling time is within --settle-margin
of max_settling_s or its final height within --height-margin of min_final_height_m.
"""

from __future__ import annotations

import argparse
import collections
import json

import numpy as np
from matplotlib.colors import ListedColormap
from matplotlib.figure import Figure

from mjxsweep.analysis.claims import leg_claims
from mjxsweep.analysis.verdicts import differing_cells
from mjxsweep.core.metrics import STATUS_TABLE
from mjxsweep.storage.results import read_results, write_figure

def load(path: str) -> dict:
    d = read_results(path)
    d["name"] = d["attrs"].get("simulator") or d["attrs"].get("backend", "?")
    return d


def claims(d: dict) -> dict:
    ax = d["axes"]
    return leg_claims(d["metrics"]["viable"].astype(bool), np.asarray(ax["lam"]), np.asarray(ax["delay_s"]) * 1e3,
                      np.asarray(ax["freq_hz"]))


def compare(a: dict, b: dict, settle_margin: float, height_margin: float) -> dict:
    diff, near_any = differing_cells(a, b, settle_margin, height_margin)
    va, vb = a["metrics"]["viable"].astype(bool), b["metrics"]["viable"].astype(bool)
    pairs = collections.Counter(f"{STATUS_TABLE[int(x)]} -> {STATUS_TABLE[int(y)]}"
                                for x, y in zip(a["metrics"]["status"][diff], b["metrics"]["status"][diff]))
    freq = np.asarray(a["axes"]["freq_hz"])
    lam = np.asarray(a["axes"]["lam"])
    by_freq = {f"{f:g} Hz": float(1 - diff[:, :, k, :].mean()) for k, f in enumerate(freq)}
    by_lam = {"lam < 0.5": float(1 - diff[lam < 0.5].mean()), "lam >= 0.5": float(1 - diff[lam >= 0.5].mean())}
    dh = np.abs(a["metrics"]["final_height_m"] - b["metrics"]["final_height_m"])
    return {"a": a["name"], "b": b["name"], "cells": int(va.size), "agree": int((~diff).sum()),
            "agreement": float(1 - diff.mean()), "only_a_lands": int((va & ~vb).sum()),
            "only_b_lands": int((~va & vb).sum()), "differ_near_threshold": int((diff & near_any).sum()),
            "status_pairs": dict(pairs.most_common()), "agreement_by_freq": by_freq, "agreement_by_lam": by_lam,
            "viable_share": {"a": float(va.mean()), "b": float(vb.mean())},
            "final_height_abs_diff_m": {"median": float(np.nanmedian(dh)), "p99": float(np.nanpercentile(dh, 99))}}


def draw(a: dict, others: list[dict], path: str) -> None:
    """One row per compared file, one panel per rate, at the largest duty: λ against delay, coloured by which of the
    two engines lands the cell."""
    ax_ = a["axes"]
    freq, lam, delay = np.asarray(ax_["freq_hz"]), np.asarray(ax_["lam"]), np.asarray(ax_["delay_s"]) * 1e3
    duty = len(ax_["duty"]) - 1
    cmap = ListedColormap(["#c8c8c8", "#1f77b4", "#ff7f0e", "#2ca02c"])  # both fail, only A, only B, both land
    fig = Figure(figsize=(2.6 * len(freq), 2.5 * len(others) + 0.6), layout="constrained")
    axes = fig.subplots(len(others), len(freq), squeeze=False, sharex=True, sharey=True)
    for r, b in enumerate(others):
        va = a["metrics"]["viable"].astype(bool)[:, :, :, duty]
        vb = b["metrics"]["viable"].astype(bool)[:, :, :, duty]
        code = va.astype(int) + 2 * vb.astype(int)  # 0 both fail, 1 only a, 2 only b, 3 both
        code = np.where(code == 1, 1, np.where(code == 2, 2, np.where(code == 3, 3, 0)))
        for k, f in enumerate(freq):
            ax = axes[r, k]
            ax.pcolormesh(delay, lam, code[:, :, k], cmap=cmap, vmin=-0.5, vmax=3.5, shading="nearest")
            n = int((va[:, :, k] != vb[:, :, k]).sum())
            ax.set_title(f"{f:g} Hz: {n} differ", fontsize=8)
            if k == 0:
                ax.set_ylabel(f"λ\n({a['name']} vs\n{b['name']})", fontsize=7)
            if r == len(others) - 1:
                ax.set_xlabel("delay (ms)", fontsize=8)
    fig.suptitle(f"duty {float(ax_['duty'][duty]):.0%}: green both land, grey both fail, blue only {a['name']}, "
                 f"orange only the other", fontsize=8)
    write_figure(fig, path, dpi=110)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first")
    ap.add_argument("others", nargs="+")
    ap.add_argument("--settle-margin", type=float, default=0.02)
    ap.add_argument("--height-margin", type=float, default=1e-3)
    ap.add_argument("--map", default=None, help="write the map of differing cells here")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    a = load(args.first)
    others = [load(p) for p in args.others]
    out = {"claims": {d["name"]: claims(d) for d in [a, *others]},
           "comparisons": [compare(a, b, args.settle_margin, args.height_margin) for b in others]}
    print(json.dumps(out, indent=2))
    if args.map:
        draw(a, others, args.map)
        print(f"figure {args.map}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(out, fh, indent=2)


if __name__ == "__main__":
    main()
