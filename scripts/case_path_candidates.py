"""The models that land case 7 and fail case 6 on the path (scripts/case_path.py --json), run through all seven
cases on another backend: is any of them a 7 of 7?

    python scripts/case_path_candidates.py benchmarks/results/2026-12-21_gpu-h100_case-path.json --backend native

Cases 3-6 take every height of the path, each its own (the paper does not state them). Prints each model's
verdicts and its best agreement with per-case heights and with one shared height, beside the baselines.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from mjxsweep.studies.consistency import PathSpec, candidate_cases, describe_model, summarize_path
from mjxsweep.studies.identify import load_spec


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("json", help="output of scripts/case_path.py --json")
    p.add_argument("--spec", default=None, help="the identification file of the run (default: the one it names, "
                   "looked up under benchmarks/ when its path is not here)")
    p.add_argument("--backend", default="auto")
    p.add_argument("--all-landing", action="store_true", help="every model that lands case 7, not only those that "
                   "also fail case 6 somewhere")
    p.add_argument("--then", default=None, help="rerun the best models (most agreeing cases) on this backend too, "
                   "e.g. pybullet")
    p.add_argument("--neighbours", action="store_true", help="also run every neighbour of the best models (one "
                   "step along one axis of the family) on the first backend: is the best a knife edge?")
    args = p.parse_args(argv)
    with open(args.json) as fh:
        saved = json.load(fh)
    path = Path(args.spec or saved["spec"])
    ident = load_spec(path if path.is_file() else Path("benchmarks") / path.name)  # a run on another machine
    axes = saved["axes"]
    if isinstance(axes, dict):
        spec = PathSpec(ident, saved["from_case"], saved["to_case"], len(axes["s"]), tuple(axes["height_m"]),
                        tuple(axes["duty"]), tuple(axes["knee_rest_deg"]), tuple(axes["torque_limit_nm"]),
                        tuple(axes["reference"]))
        viable = np.asarray(saved["viable"], bool).reshape(saved["shape"])
    else:  # a file of the first version: no q_d, torque-limit or reference axes
        spec = PathSpec(ident, saved["from_case"], saved["to_case"], len(saved["s"]), tuple(saved["heights_m"]),
                        tuple(saved["duties"]))
        shape = list(saved["shape"])
        viable = np.asarray(saved["viable"], bool).reshape(shape[:2] + [1, 1, 1] + shape[2:])
    heights = list(spec.heights_m)
    lands_b = viable[..., heights.index(spec.case(spec.to_case).drop_height_m), -1]
    pick = lands_b if args.all_landing else lands_b & ~viable[..., :, 0].all(axis=-1)
    models = [tuple(int(x) for x in idx) for idx in np.argwhere(pick)]
    check = summarize_path(spec, viable)
    print(f"{len(models)} models from {args.json} ({check['n_b_without_a_any']} land case {spec.to_case} and fail "
          f"case {spec.from_case} somewhere)")
    r = report(spec, models, args.backend)
    best = [m for m, n in zip(models, r["n_agree_free"]) if n == r["n_agree_free"].max(initial=0)]
    if args.neighbours and best:
        names = list(spec.axes)[:-2]
        near = sorted({idx[:k] + (idx[k] + d,) + idx[k + 1:] for idx in best for k in range(len(names))
                       for d in (-1, 1) if 0 <= idx[k] + d < spec.shape[k]} - set(best))
        print(f"\nthe {len(near)} neighbours of the {len(best)} best (one step along one axis), on {args.backend}:")
        rn = report(spec, near, args.backend)
        for idx in best:
            steps = [(names[k], rn["n_agree_free"][near.index(n)]) for k in range(len(names)) for d in (-1, 1)
                     if (n := idx[:k] + (idx[k] + d,) + idx[k + 1:]) in near]
            print(f"neighbours of [{describe_model(spec, idx)}]: " + ", ".join(f"{a} {n}" for a, n in steps))
    if args.then:
        print(f"\nthe {len(best)} best, again on {args.then}:")
        report(spec, best, args.then)
    return 0


def report(spec: PathSpec, models: list[tuple[int, ...]], backend: str) -> dict:
    ident = spec.ident
    heights = list(spec.heights_m)
    r = candidate_cases(spec, models, backend=backend)
    six = [c.case for c in ident.cases.cases].index(spec.from_case)
    seven = [c.case for c in ident.cases.cases].index(spec.to_case)
    still = (r["viable"][:, seven, heights.index(spec.case(spec.to_case).drop_height_m)]
             & ~r["viable"][:, six, :].all(axis=1))
    cases = [c.case for c in ident.cases.cases]
    paper = "".join("s" if c.paper_success else "f" for c in ident.cases.cases)
    lands = sum(c.paper_success is True for c in ident.cases.cases)
    n = r["n_reported"]
    print(f"{r['simulator']}; paper {paper}; baselines: every case lands {lands} of {n}, every case fails {n - lands}; "
          f"{int(still.sum())} of {len(models)} land case {spec.to_case} and fail case {spec.from_case} somewhere here")
    for m, idx in enumerate(models):
        v = r["viable"][m]
        verdicts = " ".join("".join("s" if v[c, h] else "f" for h in range(len(heights))) if cases[c] in (3, 4, 5, 6)
                            else ("s" if v[c, 0] else "f") for c in range(len(cases)))
        print(f"{r['n_agree_free'][m]} free / {r['n_agree_shared'][m]} shared | {verdicts} | {describe_model(spec, idx)}")
    best_free, best_shared = int(r["n_agree_free"].max(initial=0)), int(r["n_agree_shared"].max(initial=0))
    print(f"best        {best_free} of {n} with a height per case 3-6 ({int((r['n_agree_free'] == n).sum())} models "
          f"at {n}); {best_shared} of {n} with one shared height")
    return r


if __name__ == "__main__":
    sys.exit(main())
