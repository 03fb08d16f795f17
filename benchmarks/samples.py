"""The paper grid × N samples of the stochastic loop, beside the deterministic paper grid, in one process.

    python benchmarks/samples.py [--samples 64] [--backend auto|mjx|native] [--json OUT.json] [--out-dir DIR]

Runs, one after the other on the same device: the deterministic paper grid (4725 configurations), then the same
grid with ±5 ms of uniform delay jitter, 0.5° of sensor noise, 5 % command loss and 5 % spreads of mass and K_total,
N samples per cell (N = 64: 302 400 drops). Prints each run's compile and run time, simulations and the ratio of
the sampled run to the deterministic one (the issue's bound: at most N×); with --out-dir it writes both results
files (the maps of docs/robustness.md are drawn from them).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import jax

from mjxsweep import make_config
from mjxsweep.engine import run, run_to_file, select

EFFECTS = {"delay_jitter_ms": 5.0, "sensor_noise_deg": 0.5, "command_loss": 0.05, "mass_spread": 0.05,
           "k_total_spread": 0.05, "seed": 1}


def timed(config, machine, out: Path | None):
    t0 = time.perf_counter()
    if out is not None:
        res = run_to_file(config, out, machine=machine, force=True, progress=False)
    else:
        res = run(config, machine=machine, progress=False)
    wall = time.perf_counter() - t0
    t = res.timings
    return res, {"configurations": config.n_configs, "simulations": int(t.get("n_simulated", 0)),
                 "compile_s": round(t.get("compile_s", 0.0), 3), "run_s": round(t.get("run_s", 0.0), 3),
                 "wall_s": round(wall, 3), "chunk": res.chunk_size, "n_chunks": res.provenance.n_chunks}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=64)
    ap.add_argument("--backend", default="auto")
    ap.add_argument("--device", default=None)
    ap.add_argument("--json", default=None)
    ap.add_argument("--out-dir", default=None)
    ap.add_argument("--quick", action="store_true", help="a 3 λ × 2 delay × 2 rate grid of 0.5 s (checks the script)")
    args = ap.parse_args(argv)
    machine = select(args.device, args.backend)
    out = Path(args.out_dir) if args.out_dir else None
    grid = {"lam": [0, 0.5, 1], "delay_ms": [0, 30], "freq_hz": [100, 1000], "duration_s": 0.5} if args.quick else {}
    det_cfg = make_config(grid)
    noisy_cfg = make_config({**grid, **EFFECTS, "samples": args.samples})
    rows = {}
    print(f"device      {machine.description}, backend {machine.backend}, {machine.simulator}")
    for name, cfg in (("deterministic", det_cfg), (f"x{args.samples}", noisy_cfg)):
        res, row = timed(cfg, machine, None if out is None else out / f"paper_{name}.h5")
        rows[name] = row
        share = float(res.metrics["viable"].mean())
        row["viable_share"] = round(share, 4)
        print(f"{name:<13} {row['configurations']:>7} drops, {row['simulations']:>7} simulations: compile "
              f"{row['compile_s']:.2f} s, run {row['run_s']:.2f} s, wall {row['wall_s']:.2f} s; viable {share:.1%}")
    ratio = rows[f"x{args.samples}"]["run_s"] / max(rows["deterministic"]["run_s"], 1e-9)
    print(f"ratio       run time x{args.samples} / deterministic = {ratio:.2f} (the bound: {args.samples})")
    if args.json:
        Path(args.json).write_text(json.dumps({"device": machine.description, "backend": machine.backend,
                                               "simulator": machine.simulator,
                                               "x64": bool(jax.config.jax_enable_x64), "effects": EFFECTS,
                                               "samples": args.samples, "runs": rows, "ratio": ratio}, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
