"""Whether the paper's "case 6 fails, case 7 lands" can hold: landing along the path from case 6 to case 7 under
every model of a family (mjxsweep/studies/consistency.py).

    python scripts/case_path.py benchmarks/consistency_cpu.toml --backend native --duty 1,0.5,0.1
    python scripts/case_path.py benchmarks/consistency_gpu.toml --duty 1,0.5,0.1 --json OUT.json   # a GPU job

The family is an identification file's (options, MJCF variants, criteria; its drop_3_6_m and case 7's own height
are the heights unless --heights gives them), times the duties, rest angles, torque limits and height references
given. --max-peak-knee-deg and --min-base-height-m add deflection failure rules, counted one at a time from the
same drops. Prints the counts and, with --json, writes them and every verdict.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mjxsweep.core.config import ConfigError
from mjxsweep.storage import write_bytes_atomic
from mjxsweep.studies.consistency import (
    KEPT,
    PathSpec,
    check_path,
    deflection_rule,
    format_path,
    path_consistency,
    summarize_path,
)
from mjxsweep.studies.identify import load_spec


def numbers(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(","))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec", help="identification file naming the model family")
    p.add_argument("--from-case", type=int, default=6)
    p.add_argument("--to-case", type=int, default=7)
    p.add_argument("--points", type=int, default=5, help="points along the path, both ends included")
    p.add_argument("--duty", type=numbers, default=(1.0,), help="motor windows (fractions of the period)")
    p.add_argument("--heights", type=numbers, default=None, help="drop heights (m) as the paper states them")
    p.add_argument("--knee-rest-deg", type=numbers, default=(), help="spring rest angles q_d (default: the case file's)")
    p.add_argument("--torque-limit", type=numbers, default=(), help="knee torque limits, Nm (default: the case file's)")
    p.add_argument("--reference", default="base", help="base, feet or base,feet: where the drop heights are measured")
    p.add_argument("--max-peak-knee-deg", type=numbers, default=(), help="deflection rules: peak knee flexion limits")
    p.add_argument("--min-base-height-m", type=numbers, default=(), help="deflection rules: lowest base heights")
    p.add_argument("--backend", default="auto")
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None, help="write the counts and every verdict here")
    args = p.parse_args(argv)
    try:
        ident = load_spec(args.spec)
        to = [c for c in ident.cases.cases if c.case == args.to_case]
        heights = args.heights or tuple(sorted({*ident.drop_3_6_m, *(c.drop_height_m for c in to)}))
        spec = check_path(PathSpec(ident, args.from_case, args.to_case, args.points, heights, args.duty,
                                   args.knee_rest_deg, args.torque_limit, tuple(args.reference.split(","))))
        r = path_consistency(spec, device=args.device, backend=args.backend)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    rules = {f"peak knee <= {k:g} deg": summarize_path(spec, deflection_rule(r, max_peak_knee_deg=k))
             for k in args.max_peak_knee_deg}
    rules |= {f"lowest base >= {h:g} m": summarize_path(spec, deflection_rule(r, min_base_height_m=h))
              for h in args.min_base_height_m}
    print(format_path(spec, r, rules))
    if args.json:
        keep = {k: v for k, v in r.items() if k not in KEPT}
        keep |= {k: np.asarray(r[k]).astype(float if k != "viable" else np.int8).round(4).tolist() for k in KEPT}
        keep |= {"shape": list(spec.shape), "axes": {k: list(v) for k, v in spec.axes.items()}, "spec": ident.path,
                 "rules": rules}
        write_bytes_atomic(args.json, json.dumps(keep, default=str).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
