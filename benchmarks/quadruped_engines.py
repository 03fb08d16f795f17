"""The seven quadruped cases of one or more case files on MJX, MuJoCo C and PyBullet: one Markdown table with a row
per case, the paper's verdict, then each engine's verdict and deciding margin, and the agreement counts beside the
all-land and all-fail baselines.

    python benchmarks/quadruped_engines.py quadruped_cases.toml quadruped_cases_identified.toml [--backends mjx,native,pybullet]

A verdict's margin is the one that decides it: a failure's is the margin of its status's rule (< 0); a success's is
the smallest of its margins in units of its threshold's scale (settling 5 s, height 0.1 m, tilt 10°, knee 10°,
clearance 0.1 m), printed in its own unit. Each engine runs in its own process-wide precision: MJX in JAX's float
type (float32 unless JAX_ENABLE_X64=1), MuJoCo C and PyBullet in float64.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from mjxsweep.studies.cases import agreement_line, load_cases, run_cases

RULE = {"not_settled": "margin_settling_s", "fell": "margin_final_height_m", "tipped": "margin_tilt_deg",
        "knee_at_limit": "margin_knee_deg", "base_contact": "margin_base_clearance_m",
        "deflected": "margin_peak_knee_deg"}
SCALE = {"margin_settling_s": (5.0, "s", "settle"), "margin_final_height_m": (0.1, "m", "height"),
         "margin_tilt_deg": (10.0, "°", "tilt"), "margin_knee_deg": (10.0, "°", "knee"),
         "margin_base_clearance_m": (0.1, "m", "clearance"), "margin_peak_knee_deg": (10.0, "°", "peak knee"),
         "margin_min_base_m": (0.1, "m", "lowest base")}


def deciding(row: dict) -> str:
    margins = {k: row[k] for k in SCALE if k in row}
    name = RULE.get(row["status_name"]) if not row["viable"] else min(margins, key=lambda k: margins[k] / SCALE[k][0])
    if name is None:
        return "diverged"
    scale, unit, label = SCALE[name]
    return f"{label} {margins[name]:+.3g} {unit}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="+")
    ap.add_argument("--backends", default="mjx,native,pybullet")
    args = ap.parse_args()
    backends = args.backends.split(",")
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for f in args.cases:
            for b in backends:
                r = run_cases(load_cases(f), Path(tmp) / f"{Path(f).stem}_{b}.h5", images=False, backend=b)
                results[f, b] = r
                print(f"{f} on {r['simulator']}: {agreement_line(r['rows'])}", flush=True)
    first = results[args.cases[0], backends[0]]["rows"]
    head = "| case | paper | " + " | ".join(f"{Path(f).stem}: {results[f, b]['simulator']}" for f in args.cases
                                             for b in backends) + " |"
    print("\n" + head + "\n|" + " --- |" * (head.count("|") - 1))
    for i, row in enumerate(first):
        paper = "—" if row["paper_success"] is None else ("s" if row["paper_success"] else "f")
        cells = []
        for f in args.cases:
            for b in backends:
                r = results[f, b]["rows"][i]
                mark = "" if r["agrees_with_paper"] else "**"
                cells.append(f"{mark}{'s' if r['viable'] else 'f'}{mark} ({deciding(r)})")
        print(f"| {row['case']} | {paper} | " + " | ".join(cells) + " |")
    counts = []
    for f in args.cases:
        for b in backends:
            rows = results[f, b]["rows"]
            counts.append(str(sum(bool(r["agrees_with_paper"]) for r in rows if r["paper_success"] is not None)))
    n = sum(r["paper_success"] is not None for r in first)
    lands = sum(bool(r["paper_success"]) for r in first if r["paper_success"] is not None)
    print(f"| agree (all land {lands}/{n}, all fail {n - lands}/{n}) | | " + " | ".join(f"{c}/{n}" for c in counts) + " |")


if __name__ == "__main__":
    main()
