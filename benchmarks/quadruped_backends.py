"""The cases of a case file on both simulators side by side: per case the verdict and settling time on MJX (float32)
and on MuJoCo C (float64), the largest base-height difference, and when the two first differ by more than 1 mm.
A verdict that flips between the simulators sits on the edge of its criterion (docs/quadruped_identification.md).
Under JAX_ENABLE_X64=1 MJX's physics is float64 too: the check of a float32 verdict.

    [JAX_ENABLE_X64=1] python benchmarks/quadruped_backends.py [CASE_FILE] [--device cpu|gpu]
"""

from __future__ import annotations

import argparse

import numpy as np

from mjxsweep.studies.cases import load_cases, simulate_cases


def verdict(viable) -> str:
    return "success" if viable else "failure"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cases", nargs="?", default=None, help="case file (default: the shipped quadruped_cases.toml)")
    ap.add_argument("--device", choices=("cpu", "gpu"), default=None)
    args = ap.parse_args()
    case_file = load_cases(args.cases)
    runs = {b: simulate_cases(case_file, device=args.device, backend=b) for b in ("mjx", "native")}
    dt = case_file.config.timestep_s
    print(f"{case_file.path}: {runs['mjx']['simulator']} on {runs['mjx']['device']} against "
          f"{runs['native']['simulator']}")
    print("| case | MJX | settle s | MuJoCo C | settle s | max abs dh mm | first dh > 1 mm at s |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for i, c in enumerate(case_file.cases):
        m, n = runs["mjx"]["metrics"], runs["native"]["metrics"]
        dh = np.abs(runs["mjx"]["base_height_m"][i] - runs["native"]["base_height_m"][i])
        over = np.flatnonzero(dh > 1e-3)
        print(f"| {c.case} | {verdict(m['viable'][i])} | {m['settling_time_s'][i]:.2f} | {verdict(n['viable'][i])} "
              f"| {n['settling_time_s'][i]:.2f} | {dh.max() * 1e3:.2f} | "
              f"{'-' if over.size == 0 else format(over[0] * dt, '.3f')} |")


if __name__ == "__main__":
    main()
