"""A/B of GPU knobs in ONE run: solver (Newton vs CG, 2/4) × scan unroll (1 vs 4) at two batch sizes.

Usage (GPU machine): python benchmarks/gpu_ab.py   Prints compile and run times and configuration-steps/s.
"""

import dataclasses
import time

import jax
import mujoco

from mjxsweep._mjx import mjx
from mjxsweep.bench import _random_params
from mjxsweep.config import make_config
from mjxsweep.sweep import describe_device, prepare, simulate_chunk


def main(batches=(4725, 65536), duration_s=2.0):
    cfg = make_config({"duration_s": duration_s})
    dev = jax.devices()[0]
    print(describe_device(dev), "jax", jax.__version__)
    print(f"{'solver':8s} {'unroll':>6s} {'batch':>7s} {'compile s':>9s} {'run s':>8s} {'cfg-steps/s':>12s}")
    for solver in ("NEWTON", "CG"):
        for unroll in (1, 4):
            sim = prepare(cfg, 128, dev)
            sim.mj_model.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver}")
            model = mjx.put_model(sim.mj_model, device=dev)
            spec = dataclasses.replace(sim.spec, unroll=unroll)
            for b in batches:
                p = _random_params(cfg, b)
                t0 = time.perf_counter()
                exe = simulate_chunk.lower(model, sim.data0, p, spec).compile()
                c = time.perf_counter() - t0
                jax.block_until_ready(exe(model, sim.data0, p))  # warm-up
                t1 = time.perf_counter()
                jax.block_until_ready(exe(model, sim.data0, p))
                r = time.perf_counter() - t1
                print(f"{solver:8s} {unroll:6d} {b:7d} {c:9.2f} {r:8.3f} {b * cfg.n_steps / r:12.3g}", flush=True)


if __name__ == "__main__":
    main()
