"""Whether the paper's "case 6 fails, case 7 lands" can hold: landing along the path from case 6 to case 7 under
every model of a family (mjxsweep/studies/consistency.py).

    python scripts/case_path.py benchmarks/consistency_cpu.toml --backend native --duty 1,0.5,0.1
    python scripts/case_path.py benchmarks/consistency_gpu.toml --duty 1,0.5,0.1 --json OUT.json   # a GPU job

The family is an identification file's (options, MJCF variants, criteria; its drop_3_6_m are the heights, with
case 7's own 1.2 m), times the duties given. Prints the counts and, with --json, writes them and every verdict.
"""

from __future__ import annotations

import argparse
import json
import sys

import numpy as np

from mjxsweep.core.config import ConfigError
from mjxsweep.storage import write_bytes_atomic
from mjxsweep.studies.consistency import PathSpec, check_path, format_path, path_consistency
from mjxsweep.studies.identify import load_spec


def numbers(text: str) -> tuple[float, ...]:
    return tuple(float(x) for x in text.split(","))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("spec", help="identification file naming the model family")
    p.add_argument("--from-case", type=int, default=6)
    p.add_argument("--to-case", type=int, default=7)
    p.add_argument("--points", type=int, default=5, help="points along the path, both ends included")
    p.add_argument("--duty", type=numbers, default=(1.0,), help="motor windows (fractions of the period), comma-separated")
    p.add_argument("--backend", default="auto")
    p.add_argument("--device", default=None)
    p.add_argument("--json", default=None, help="write the counts and every verdict here")
    args = p.parse_args(argv)
    try:
        ident = load_spec(args.spec)
        to = [c for c in ident.cases.cases if c.case == args.to_case]
        heights = tuple(sorted({*ident.drop_3_6_m, *(c.drop_height_m for c in to)}))
        spec = check_path(PathSpec(ident, args.from_case, args.to_case, args.points, heights, args.duty))
        r = path_consistency(spec, device=args.device, backend=args.backend)
    except ConfigError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    print(format_path(spec, r))
    if args.json:
        keep = {k: v for k, v in r.items() if k not in ("viable", "settling_time_s")}
        keep |= {"viable": np.asarray(r["viable"], np.int8).tolist(), "shape": list(spec.shape),
                 "axes": ["model", "criterion", *ident.options, "duty", "height", "s"], "spec": ident.path,
                 "heights_m": list(heights), "duties": list(args.duty), "s": spec.s.tolist()}
        write_bytes_atomic(args.json, json.dumps(keep, default=str).encode())
    return 0


if __name__ == "__main__":
    sys.exit(main())
