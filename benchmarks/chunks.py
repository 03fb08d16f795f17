"""Engine throughput against chunk size, per robot, in ONE process: where Robot.gpu_chunk comes from.

Usage: python benchmarks/chunks.py [--robot leg|quadruped] [--batch N] [--chunks 16384,65536,...] [--duration S]
       [--json OUT]
"""

from __future__ import annotations

import argparse

import jax

from mjxsweep.engine.bench import bench_engine, write_json
from mjxsweep.robots import robot_config


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robot", default="leg")
    parser.add_argument("--batch", type=int, default=262_144)
    parser.add_argument("--chunks", default="16384,32768,65536,131072,262144")
    parser.add_argument("--duration", type=float, default=2.0)
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--json", help="write the rows as JSON")
    args = parser.parse_args()
    config = robot_config({"duration_s": args.duration, "final_window_s": min(0.2, args.duration / 2)}, args.robot)
    rows = []
    for chunk in map(int, args.chunks.split(",")):
        row = bench_engine(args.batch, config, "mjx", jax.devices(), args.repeats, chunk)
        rows.append(row)
        print(f"{args.robot} chunk {row['chunk']:>7d} x {row['n_chunks']:<4d} compile {row['compile_s']:6.2f} s  "
              f"run {row['run_s']:7.3f} s  {row['config_steps_per_s']:.3g} cfg-steps/s", flush=True)
    write_json(args.json, "chunks", rows, robot=args.robot)


if __name__ == "__main__":
    main()
