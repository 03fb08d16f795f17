"""Benchmark: MJX sweep throughput at several batch sizes, and the MuJoCo C baseline, in ONE run on this device.

Reported per row: compile time, run time (best of `repeats`), configuration-steps per second, bytes per config.
MJX runs a batch the way a sweep does: in chunks of the sweep's automatic size for the device (or `chunk`).
"""

from __future__ import annotations

import math
import time

import jax
import numpy as np

from .config import ConfigError, SweepConfig, make_config
from .model import load_model
from .native import native_rollout
from .sweep import auto_chunk_limit, describe_device, leg_params, pick_device, prepare, simulate_chunk


def _random_params(config: SweepConfig, n: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    period = rng.choice([1, 4, 10, 20, 50], n)
    duty = rng.choice([0.25, 0.5, 1.0], n)
    on = np.clip(np.maximum(1, np.floor(duty * period + 0.5)), 1, period)
    return leg_params(config, rng.uniform(0, 1, n), rng.integers(0, 71, n), period, on)


def bench_mjx(batch: int, config: SweepConfig, device: jax.Device, repeats: int = 2, chunk: int = 0) -> dict:
    """Compile one chunk program and run `batch` random configurations through it chunk by chunk, as a sweep does
    (`chunk` rows each, 0: the sweep's automatic chunk for this device; at most `batch`; the last chunk is padded).
    Returns timings and throughput (configuration-steps of the `batch` configurations per run second)."""
    size = min(batch, chunk or auto_chunk_limit(device, config.n_steps))
    n_chunks = -(-batch // size)
    with jax.default_device(device):
        sim = prepare(config, history_len=71 + 50 + 1, device=device)
        params = _random_params(config, n_chunks * size)
        chunks = [jax.tree_util.tree_map(lambda x: x[i * size:(i + 1) * size], params) for i in range(n_chunks)]
        t0 = time.perf_counter()
        exe = simulate_chunk.lower(sim.model, sim.data0, chunks[0], sim.spec).compile()
        compile_s = time.perf_counter() - t0
        runs = []
        for _ in range(repeats):
            t1 = time.perf_counter()
            previous = None
            for p in chunks:  # the next chunk is queued before the previous one is waited for: two in flight
                out = exe(sim.model, sim.data0, p)
                jax.block_until_ready(previous)
                previous = out
            jax.block_until_ready(previous)
            runs.append(time.perf_counter() - t1)
        mem = None
        try:
            mem = exe.memory_analysis()
        except Exception:  # not every backend reports it
            pass
    run_s = min(runs)
    temp = getattr(mem, "temp_size_in_bytes", None) if mem is not None else None
    out_b = getattr(mem, "output_size_in_bytes", None) if mem is not None else None
    per_cfg = None if temp is None else (temp + (out_b or 0)) / size
    return {"backend": "mjx", "batch": batch, "chunk": size, "n_chunks": n_chunks, "n_steps": config.n_steps,
            "compile_s": compile_s, "run_s": run_s, "config_steps_per_s": batch * config.n_steps / run_s,
            "bytes_per_config": per_cfg}


def _serial_baseline(name: str, drop, config: SweepConfig, n_configs: int) -> dict:
    """Time `drop(**run)` (one landing, plain-Python controller, one core) over `n_configs` landings: λ from 0 to 1,
    a 20-step delay, a 4-step period, a 2-step window."""
    t0 = time.perf_counter()
    for i in range(n_configs):
        drop(lam=i / max(n_configs - 1, 1), k_total=config.k_total, q_ref=math.radians(config.knee_rest_deg),
             delay=20, period=4, on=2, torque_limit=config.torque_limit_nm, drop_height_m=config.drop_height_m,
             n_steps=config.n_steps)
    run_s = time.perf_counter() - t0
    return {"backend": name, "batch": 1, "n_steps": config.n_steps, "compile_s": 0.0, "run_s": run_s / n_configs,
            "config_steps_per_s": n_configs * config.n_steps / run_s, "bytes_per_config": None}


def bench_native(config: SweepConfig, n_configs: int = 8) -> dict:
    """MuJoCo C `mj_step` with the plain-Python controller, one core: the serial baseline."""
    m = load_model(timestep_s=config.timestep_s)
    return _serial_baseline("mujoco-c+python", lambda **run: native_rollout(m, **run), config, n_configs)


def bench_pybullet(config: SweepConfig, n_configs: int = 4) -> dict:
    """PyBullet (the paper's engine) with the same plain-Python controller, one core, the landings of
    `bench_native`. Needs the optional `bench` extra."""
    from .pybullet_leg import PyBulletLeg

    leg = PyBulletLeg(config.timestep_s)
    try:
        return _serial_baseline("pybullet+python", leg.drop, config, n_configs)
    finally:
        leg.close()


def bench_native_batched(batch: int, config: SweepConfig) -> dict:
    """The 'native' sweep backend: MuJoCo C over the batch with threaded mujoco.rollout, one run."""
    from .native import NativeBackend

    backend = NativeBackend(config, history_len=71 + 50 + 1)
    params = _random_params(config, batch)
    t0 = time.perf_counter()
    backend(params)
    run_s = time.perf_counter() - t0
    return {"backend": f"native x{backend.nthread}", "batch": batch, "n_steps": config.n_steps, "compile_s": 0.0,
            "run_s": run_s, "config_steps_per_s": batch * config.n_steps / run_s, "bytes_per_config": None}


def run_bench(batches: list[int], duration_s: float = 2.0, device: str | None = None, repeats: int = 2,
              native_configs: int = 8, native_batches: list[int] = (), pybullet_configs: int = 4,
              chunk: int = 0) -> dict:
    """All rows in one run: the serial baselines (MuJoCo C; PyBullet when installed), then the sweep backends
    (MJX in chunks of `chunk` rows; 0: the sweep's automatic chunk)."""
    from .pybullet_leg import available

    if chunk < 0:
        raise ConfigError(f"chunk: {chunk!r} is out of range; allowed: 0 (automatic) or a number of rows >= 1")
    config = make_config({"duration_s": duration_s, "final_window_s": min(0.2, duration_s / 2)})
    dev = pick_device(device)
    rows = [bench_native(config, native_configs)] if native_configs else []
    if pybullet_configs and available():
        rows.append(bench_pybullet(config, pybullet_configs))
    rows += [bench_native_batched(b, config) for b in native_batches]
    rows += [bench_mjx(b, config, dev, repeats, chunk) for b in batches]
    return {"device": describe_device(dev), "jax": jax.__version__, "duration_s": duration_s, "rows": rows}


def format_table(result: dict) -> str:
    lines = [f"device {result['device']}, jax {result['jax']}, {result['duration_s']:g} s per configuration",
             f"{'backend':18s} {'batch':>8s} {'chunk':>14s} {'compile s':>10s} {'run s':>10s} {'cfg-steps/s':>12s} "
             f"{'B/config':>10s}"]
    for r in result["rows"]:
        bpc = "-" if r["bytes_per_config"] is None else f"{r['bytes_per_config']:.0f}"
        chunks = f"{r['n_chunks']} x {r['chunk']}" if "chunk" in r else "-"
        lines.append(f"{r['backend']:18s} {r['batch']:8d} {chunks:>14s} {r['compile_s']:10.2f} {r['run_s']:10.3f} "
                     f"{r['config_steps_per_s']:12.3g} {bpc:>10s}")
    return "\n".join(lines)
