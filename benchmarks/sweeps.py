"""Whole commands timed in fresh processes, side by side in ONE run: the paper grid (cold, then a rerun with the
caches warm), the dense preset, 10^6 configurations x 2 s, the quadruped's cases; for one or more source trees (an
old checkout beside this one gives a before/after on the same machine).

Usage: python benchmarks/sweeps.py [--tree NAME=PATH ...] [--case NAME ...] [--repeats N] [--json OUT]
A tree is a directory holding a `mjxsweep` package (default: this checkout, as `new=.`). Each tree gets its own
compile cache, empty at the start. Rows alternate between the trees, so drifts of the machine hit both alike.
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

from mjxsweep.engine.bench import measure, write_json

CASES = {  # name -> command arguments (after `python -m mjxsweep`)
    "paper_cold": ["sweep", "--no-plots", "--quiet", "--force"],
    "paper_warm": ["sweep", "--no-plots", "--quiet", "--force"],  # the same again: the caches are warm now
    "paper_mjx": ["sweep", "--backend", "mjx", "--no-plots", "--quiet", "--force"],  # a CPU's non-default backend
    "dense": ["sweep", "--preset", "dense", "--no-plots", "--quiet", "--force"],
    "bench_1m": ["bench", "--batch", "1048576", "--repeats", "2", "--native", "0", "--pybullet", "0"],
    "quadruped_cases": ["quadruped", "--no-images"],
}


def run(tree: Path, cache: Path, out: Path, args: list[str]) -> dict:
    """One command in a new process (results to `out`); its wall time and the compile / run seconds it reports."""
    cmd = [sys.executable, "-m", "mjxsweep", *args] + (["--out", str(out)] if args[0] != "bench" else [])
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tree), os.environ.get("PYTHONPATH", "")]),
           "MJXSWEEP_CACHE_DIR": str(cache)}
    holder = {}

    def once():
        holder["proc"] = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=900)

    t = measure(once)
    proc = holder["proc"]
    if proc.returncode != 0:
        return {"error": proc.stderr.strip().splitlines()[-1] if proc.stderr.strip() else f"exit {proc.returncode}"}
    text = proc.stdout
    row = {"wall_s": t["best_s"]}
    for key, pattern in (("compile_s", r"^compile\s+([\d.]+) s"), ("run_s", r"^run\s+([\d.]+) s")):
        if m := re.search(pattern, text, re.M):
            row[key] = float(m.group(1))
    if args[0] == "bench":  # the engine row: backend batch chunks compile run rate
        m = re.findall(r"^mjx\s+(\d+)\s+(\d+ x \d+)\s+([\d.]+)\s+([\d.]+)\s+([\d.e+]+)", text, re.M)
        if m:
            row.update(chunks=m[-1][1], compile_s=float(m[-1][2]), run_s=float(m[-1][3]), rate=float(m[-1][4]))
    if args[0] == "quadruped":
        cells = [line.split("|") for line in text.splitlines() if line.startswith("| ") and line[2].isdigit()]
        row["verdicts"] = "".join("s" if c[7].strip() == "success" else "f" for c in cells)  # column "ours"
    if m := re.search(r"^status\s+(.*)$", text, re.M):
        row["status"] = m.group(1)
    if m := re.search(r"^device\s+(.*?),", text, re.M):
        row["device"] = m.group(1)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--tree", action="append", default=[], help="NAME=PATH of a tree with a mjxsweep package")
    parser.add_argument("--case", action="append", choices=tuple(CASES),
                        help="default: all but paper_mjx, in order")
    parser.add_argument("--repeats", type=int, default=1, help="runs of each case per tree (each a new process)")
    parser.add_argument("--json", help="write the rows as JSON")
    parser.add_argument("--keep", help="keep each tree's result files here, as TREE/CASE.h5")
    args = parser.parse_args()
    trees = dict(t.split("=", 1) for t in args.tree) or {"new": "."}
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for case in args.case or [c for c in CASES if c != "paper_mjx"]:
            for _ in range(args.repeats):
                for name, path in trees.items():
                    work = Path(tmp) / name
                    files = Path(args.keep) / name if args.keep else work
                    files.mkdir(parents=True, exist_ok=True)
                    row = {"case": case, "tree": name,
                           **run(Path(path).resolve(), work / "cache", files / f"{case}.h5", CASES[case])}
                    rows.append(row)
                    print("  ".join(f"{k}={v:.3f}" if isinstance(v, float) else f"{k}={v}" for k, v in row.items()),
                          flush=True)
    write_json(args.json, "sweeps", rows, trees=trees)


if __name__ == "__main__":
    main()
