"""Compare the verdicts of two finished sweeps of the same grid (e.g. CPU vs GPU, or MJX vs MuJoCo C).

A differing `viable` verdict counts as "near a threshold" when, in either file, the settling time is within
`--settle-margin` of max_settling_s or the final height within `--height-margin` of min_final_height_m.
Usage: python scripts/compare_files.py A.h5 B.h5 [--settle-margin 0.02] [--height-margin 0.001]
"""

import argparse
import json

import numpy as np

from mjxsweep.analysis.verdicts import differing_cells
from mjxsweep.storage.results import read_results


def compare(a_path: str, b_path: str, settle_margin: float = 0.02, height_margin: float = 1e-3) -> dict:
    a, b = read_results(a_path), read_results(b_path)
    diff, near_any = differing_cells(a, b, settle_margin, height_margin)
    dh = np.abs(a["metrics"]["final_height_m"] - b["metrics"]["final_height_m"])
    sa, sb = a["metrics"]["settling_time_s"], b["metrics"]["settling_time_s"]
    finite = np.isfinite(sa) & np.isfinite(sb)  # never settled (inf) on either side: no difference to take
    ds = np.abs(sa[finite] - sb[finite])
    return {
        "cells": int(diff.size), "verdicts_differ": int(diff.sum()), "differ_near_threshold": int((diff & near_any).sum()),
        "differ_far_from_threshold": int((diff & ~near_any).sum()),
        "settle_margin_s": settle_margin, "height_margin_m": height_margin,
        "final_height_abs_diff_m": {"median": float(np.nanmedian(dh)), "p99": float(np.nanpercentile(dh, 99)),
                                    "max": float(np.nanmax(dh))},
        "settling_abs_diff_s": {"median": float(np.median(ds)), "p99": float(np.percentile(ds, 99)),
                                "max": float(ds.max())},
        "a": {"device": a["attrs"].get("device"), "backend": a["attrs"].get("backend", "mjx")},
        "b": {"device": b["attrs"].get("device"), "backend": b["attrs"].get("backend", "mjx")},
        "far_cells": [dict(zip(("lam", "delay_s", "freq_hz", "duty"), (float(a["axes"][k][i]) for k, i in
                      zip(("lam", "delay_s", "freq_hz", "duty"), idx))))
                      for idx in np.argwhere(diff & ~near_any)[:10]],
    }


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("a")
    ap.add_argument("b")
    ap.add_argument("--settle-margin", type=float, default=0.02)
    ap.add_argument("--height-margin", type=float, default=1e-3)
    args = ap.parse_args()
    print(json.dumps(compare(args.a, args.b, args.settle_margin, args.height_margin), indent=2))
