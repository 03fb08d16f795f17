"""Two identification files of the same grid, run at two precisions (or on two simulators), cell by cell: how many
verdicts and agreement counts differ, split by an option (default: hip_servo_kp), the histogram of cases agreeing in
each, and the best combinations of the second (docs/quadruped_identification.md).

    python benchmarks/identification_precision.py FLOAT32.h5 FLOAT64.h5 [--by OPTION] [--top N]
"""

from __future__ import annotations

import argparse
import json

import h5py
import numpy as np

from mjxsweep.core.config import MODEL_AXES

AXES = ("model", "criterion", *MODEL_AXES, "drop_3_6_m")


def load(path: str) -> dict:
    with h5py.File(path) as fh:
        out = {k: fh[k][...] for k in ("n_agree", "viable", "admissible", "agrees_with_paper", "settling_time_s")}
        out["axes"] = {k: fh[k][...] for k in AXES if k in fh}
        out["axes"]["model"] = np.array([m.encode() for m in json.loads(fh.attrs["models"])])  # names, not indices
        out["axes"]["criterion"] = np.array([c.encode() for c in json.loads(fh.attrs["criteria"])])
        out["device"] = fh.attrs["device"]
        out["x64"] = json.loads(fh.attrs["versions"]).get("jax_enable_x64", "?")
    return out


def text(v) -> str:
    return v.decode().rsplit("/", 1)[-1] if isinstance(v, bytes) else f"{v:g}"


def label(axes: dict, names: list[str], idx: tuple[int, ...]) -> str:
    return ", ".join(f"{name}={text(axes[name][i])}" for name, i in zip(names, idx))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("first")
    ap.add_argument("second")
    ap.add_argument("--by", default="hip_servo_kp", help="option to split the counts by")
    ap.add_argument("--top", type=int, default=10, help="best combinations of the second file to list")
    args = ap.parse_args()
    a, b = load(args.first), load(args.second)
    if a["n_agree"].shape != b["n_agree"].shape or any(
            not np.array_equal(a["axes"][k], b["axes"][k]) for k in a["axes"]):
        raise SystemExit("the two files are not the same grid")
    names = [k for k in AXES if k in a["axes"]]
    print(f"first:  {args.first} ({a['device']}, jax_enable_x64 {a['x64']})")
    print(f"second: {args.second} ({b['device']}, jax_enable_x64 {b['x64']})")
    by = names.index(args.by)
    print(f"\n| {args.by} | combinations | verdicts differing (of drops) | n_agree differing | best first "
          "| best second |")
    print("| --- | --- | --- | --- | --- | --- |")
    for i, v in enumerate(a["axes"][args.by]):
        sl = (slice(None),) * by + (i,)
        va, vb = a["viable"][sl], b["viable"][sl]
        na, nb = a["n_agree"][sl], b["n_agree"][sl]
        print(f"| {text(v)} | {na.size} | {int((va != vb).sum())} of {va.size} | {int((na != nb).sum())} "
              f"| {na.max()} | {nb.max()} |")
    for name, f in (("first", a), ("second", b)):
        hist = np.bincount(f["n_agree"].ravel(), minlength=8)
        print(f"{name}: combinations agreeing in 0..7: {hist.tolist()}")
    moved = b["n_agree"].astype(int) - a["n_agree"].astype(int)
    print("n_agree second - first:", {int(d): int(n) for d, n in zip(*np.unique(moved, return_counts=True))})
    order = np.argsort(-b["n_agree"].ravel(), kind="stable")[:args.top]
    print(f"\nbest {args.top} of the second (admissible: 1 yes, 0 no, -1 not checked):")
    for flat in order:
        idx = np.unravel_index(flat, b["n_agree"].shape)
        verdicts = "".join("s" if x else "f" for x in b["viable"][idx])
        print(f"  {b['n_agree'][idx]} (first {a['n_agree'][idx]}) admissible {b['admissible'][idx]:+d} "
              f"{verdicts} [{label(b['axes'], names, idx)}]")


if __name__ == "__main__":
    main()
