"""λ* of a boundary file against a sweep file of the same columns: per column, does the boundary lie in the grid's
bracketing step (between the grid's λ* and the λ below it), and what does each disagreement look like. A boundary
searched with samples (λ*_p) is compared with the sweep's P(viable) ≥ p, from a sweep of the same samples.

    python benchmarks/boundary_vs_grid.py BOUNDARY.h5 SWEEP.h5 [--json OUT.json]
"""

from __future__ import annotations

import argparse
import json

import numpy as np

from mjxsweep.studies.boundary import read_boundary
from mjxsweep.core.samples import lowest_from_which_all, reaches
from mjxsweep.storage.results import read_results


def grid_star(lam: np.ndarray, viable: np.ndarray) -> np.ndarray:
    """The smallest grid λ from which every grid λ lands ((lam, ...) viable), NaN where λ = 1 fails."""
    return lowest_from_which_all(lam, viable)


def compare(boundary_path: str, sweep_path: str) -> dict:
    b, s = read_boundary(boundary_path), read_results(sweep_path)
    lam = s["axes"]["lam"]
    samples = int(b["attrs"].get("samples", 1))
    if samples > 1:  # λ*_p: the grid's cells that land with probability >= p (the same drops: the same keys)
        if "p_viable" not in s["metrics"] or len(s["axes"]["sample"]) != samples:
            raise SystemExit(f"the boundary has {samples} samples per value; give a sweep with the same samples")
        viable = reaches(s["metrics"]["p_viable"], float(b["attrs"]["p"]))
    else:
        viable = s["metrics"]["viable"].astype(bool)
    g = grid_star(lam, viable)
    star = b["star"]
    if star.shape != g.shape:
        raise SystemExit(f"columns differ: boundary {star.shape}, sweep {g.shape}")
    step = float(np.max(np.diff(lam)))
    both_nan = np.isnan(star) & np.isnan(g)
    inside = both_nan | ((star <= g + 1e-6) & (star > g - step - 1e-6))
    # the search's own bracket (lo, hi] of the highest transition overlaps the grid's bracketing step (g - step, g]
    last = np.maximum(b["n_transitions"] - 1, 0)[..., None]
    b_lo = np.take_along_axis(b["lo"], last, -1)[..., 0]
    b_lo = np.where(b["n_transitions"] > 0, b_lo, star)
    overlap = both_nan | ((b_lo <= g + 1e-6) & (star > g - step - 1e-6))
    out = []
    for idx in np.argwhere(~inside):
        i = tuple(idx)
        col = viable[(slice(None),) + i]
        flips = np.flatnonzero(col[1:] != col[:-1])
        out.append({"delay_ms": float(s["axes"]["delay_s"][i[0]] * 1e3), "freq_hz": float(s["axes"]["freq_hz"][i[1]]),
                    "duty": float(s["axes"]["duty"][i[2]]), "lam_star": float(star[i]), "grid_lam_star": float(g[i]),
                    "bracket": [float(b_lo[i]), float(star[i])], "brackets_overlap": bool(overlap[i]),
                    "grid_transitions_at": [float(lam[k + 1]) for k in flips],
                    "boundary_transitions": int(b["n_transitions"][i])})
    n = int(star.size)
    return {"columns": n, "inside_bracketing_step": int(inside.sum()), "share": float(inside.mean()),
            "brackets_overlap": int(overlap.sum()),
            "grid_step": step, "n_simulations_boundary": int(b["attrs"]["n_simulations"]),
            "tol": float(b["attrs"]["tol"]), "grid_equivalent": int(b["attrs"]["grid_equivalent"]),
            "disagreements": out}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("boundary")
    p.add_argument("sweep")
    p.add_argument("--json")
    args = p.parse_args()
    rep = compare(args.boundary, args.sweep)
    print(f"{rep['inside_bracketing_step']} of {rep['columns']} columns ({rep['share']:.1%}) have λ* inside the "
          f"grid's bracketing step ({rep['grid_step']:g}); boundary: {rep['n_simulations_boundary']} simulations at "
          f"tol {rep['tol']:g} (a grid at that step: {rep['grid_equivalent']}, "
          f"{rep['grid_equivalent'] / rep['n_simulations_boundary']:.0f}x more)")
    print(f"{rep['brackets_overlap']} of {rep['columns']} columns: the search's bracket of λ* overlaps the grid's "
          "bracketing step (both hold the true boundary)")
    for d in rep["disagreements"][:40]:
        print(f"  {d}")
    if len(rep["disagreements"]) > 40:
        print(f"  ... {len(rep['disagreements']) - 40} more")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rep, fh, indent=1)


if __name__ == "__main__":
    main()
