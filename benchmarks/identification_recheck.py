"""Re-simulate the best combinations of an identification file on another simulator (default: MuJoCo C, float64)
and compare their verdicts case by case: an agreement that only one simulator gives rests on the edge of a
criterion, not on the model (docs/quadruped_identification.md).

    python benchmarks/identification_recheck.py IDENT.h5 [--min-agree N] [--near-edge S] [--backend native|mjx]

With --near-edge S it rechecks the combinations that would agree in at least N (default: the file's best) if every
case it gets wrong whose settling time lies within S s of the settling limit (above it, or below it while viable)
flipped: the candidates of a verdict that another simulator or precision might turn.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import h5py
import numpy as np

from mjxsweep.core.config import MODEL_AXES
from mjxsweep.studies.identify import identify, load_spec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("ident", help="identification file (HDF5)")
    ap.add_argument("--min-agree", type=int, default=None, help="recheck combinations agreeing in at least N "
                    "(default: the file's best)")
    ap.add_argument("--near-edge", type=float, default=None, metavar="S", help="recheck the combinations that reach "
                    "N if their wrong cases within S s of the settling limit flipped (quadruped criterion)")
    ap.add_argument("--backend", choices=("native", "mjx"), default="native")
    args = ap.parse_args()
    with h5py.File(args.ident) as fh:
        cfg = json.loads(fh.attrs["config"])
        n_agree, viable = fh["n_agree"][...], fh["viable"][...]
        settle, status, agrees = fh["settling_time_s"][...], fh["status"][...], fh["agrees_with_paper"][...] > 0
        axes = {k: fh[k][...] for k in (*MODEL_AXES, "drop_3_6_m")}
        first = fh.attrs["device"]
    # the file's MJCF paths are those of the machine that ran it: find them again by their shipped names
    spec = load_spec(cfg["path"], models=[Path(m).name for m in cfg["models"]])
    spec = dataclasses.replace(spec, criteria=tuple(cfg["criteria"]), duration_s=cfg["duration_s"])
    k = n_agree.max() if args.min_agree is None else args.min_agree
    if args.near_edge is None:
        rows = np.argwhere(n_agree >= k)
        what = f"agreeing in >= {k}"
    else:
        limit, s = spec.cases.config.max_settling_s, args.near_edge
        near = ((status == 1) & (settle > limit) & (settle <= limit + s)) | \
            ((viable > 0) & (settle > limit - s) & (settle <= limit))
        rows = np.argwhere((n_agree < k) & (n_agree + (near & ~agrees).sum(-1) >= k))
        what = f"agreeing in < {k} that reach {k} if their wrong cases within {s:g} s of the {limit:g} s limit flipped"
    print(f"{args.ident} ({first}): {len(rows)} combinations {what}, again on {args.backend}")
    same_all = 0
    for row in rows:
        m, c, *opt = row
        one = dataclasses.replace(spec, models=(spec.models[m],), criteria=(spec.criteria[c],),
                                  options={a: (float(axes[a][i]),) for a, i in zip(MODEL_AXES, opt[:-1])},
                                  drop_3_6_m=(float(axes["drop_3_6_m"][opt[-1]]),))
        again = identify(one, backend=args.backend, progress=False, leg=False)
        v0 = viable[tuple(row)].astype(int)
        v1 = again["viable"].reshape(-1).astype(int)
        same_all += bool((v0 == v1).all())
        desc = ", ".join(f"{a}={float(axes[a][i]):g}" for a, i in zip(MODEL_AXES, opt[:-1])) + \
            f", drop_3_6_m={float(axes['drop_3_6_m'][opt[-1]]):g}"
        print(f"- {spec.models[m].rsplit('/', 1)[-1]}, {spec.criteria[c]}: {desc}\n  file {v0.tolist()} "
              f"({int(n_agree[tuple(row)])}), {args.backend} {v1.tolist()} ({int(again['n_agree'].max())})")
    print(f"same verdicts in all cases: {same_all} of {len(rows)}")


if __name__ == "__main__":
    main()
