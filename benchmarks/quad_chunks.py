"""Quadruped sweep throughput against chunk size, one process (for choosing quadruped.GPU_MAX_CHUNK).

Each chunk size sweeps the same grid twice (the first includes the compile); the second run is reported.
Usage: python benchmarks/quad_chunks.py [--chunks 32768,65536,131072] [--lam-n 128] [--duration 0.6]
The grid is 2 drop heights × lam-n λ × 64 delays × 4 rates × 2 duties (131 072 configurations at lam-n 128).
"""

import argparse
import dataclasses

import numpy as np

from mjxsweep.quadruped import sweep_quadruped
from mjxsweep.quadruped_cases import load_cases


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--chunks", default="32768,65536,131072")
    ap.add_argument("--lam-n", type=int, default=128)
    ap.add_argument("--duration", type=float, default=0.6)
    ap.add_argument("--device", default=None)
    args = ap.parse_args()
    axes = {"drop_height_m": [0.8, 1.0], "lam": np.linspace(0.0, 1.0, args.lam_n).tolist(),
            "delay_ms": list(range(64)), "freq_hz": [100, 250, 500, 1000], "duty": [0.5, 1.0]}
    for chunk in (int(c) for c in args.chunks.split(",")):
        first, second = {}, {}
        sweep_quadruped(axes, args.duration, chunk=chunk, device=args.device, timings=first)
        m = sweep_quadruped(axes, args.duration, chunk=chunk, device=args.device, timings=second)
        n = m["viable"].size
        steps = n * dataclasses.replace(load_cases().settings, duration_s=args.duration).n_steps
        print(f"{second['device']}: batch {n}, chunk {second['chunk_size']} x {second['n_chunks']}, "
              f"first sweep {first['run_s']:.2f} s (compile included), second {second['run_s']:.3f} s, "
              f"{steps / second['run_s']:.3g} cfg-steps/s, viable share {np.mean(m['viable']):.4f}", flush=True)


if __name__ == "__main__":
    main()
