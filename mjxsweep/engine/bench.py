"""Benchmarks through one harness: `measure` (warm-up, repeats, best and median) and `environment` (device,
versions, time), used by `mjxsweep bench` and by every file in benchmarks/; results as JSON.

Rows of `run_bench`, all in ONE run on this device: the serial baselines (MuJoCo C + the plain-Python controller;
PyBullet, the paper's engine, when installed), then the sweep engine's backends on random configurations, the
way a sweep runs them (MJX in chunks of the sweep's automatic size, two in flight; MuJoCo C threaded).
"""

from __future__ import annotations

import datetime
import json
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import jax
import numpy as np

from ..core.config import ConfigError, SweepConfig
from ..core.grid import FlatGrid
from .oracle import plain_rollout
from .pybullet_leg import PyBulletLeg, available as pybullet_available
from ..robots import get_robot, robot_config
from ..storage.results import versions
from .backends import describe_devices, make_backend, pick_devices, run_params
from .plan import auto_chunk_limit, make_plan


def measure(fn: Callable[[], object], *, warmup: int = 0, repeats: int = 1) -> dict[str, float]:
    """Run `fn` `warmup` times untimed, then `repeats` times timed (wall clock, seconds)."""
    for _ in range(warmup):
        fn()
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        runs.append(time.perf_counter() - t0)
    return {"best_s": min(runs), "median_s": statistics.median(runs), "runs_s": runs}


def environment(devices: list[jax.Device] | None = None) -> dict[str, object]:
    """What a result was measured on: device, package versions, UTC time."""
    return {"device": describe_devices(devices or jax.devices()), "versions": versions(),
            "time": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")}


def write_json(path: str | None, name: str, rows: list[dict], **extra) -> dict:
    """A benchmark's result: its name, the rows, where it ran; written to `path` as JSON when given."""
    result = {"benchmark": name, **environment(), **extra, "rows": rows}
    if path:
        Path(path).parent.mkdir(parents=True, exist_ok=True)
        Path(path).write_text(json.dumps(result, indent=2))
    return result


def random_points(n: int, config: SweepConfig, seed: int = 0) -> FlatGrid:
    """n random configurations of the paper's ranges (λ, delay 0–70 steps, periods 1–50 steps, duty)."""
    rng = np.random.default_rng(seed)
    period = rng.choice([1, 4, 10, 20, 50], n).astype(np.int32)
    duty = rng.choice([0.25, 0.5, 1.0], n)
    on = np.clip(np.maximum(1, np.floor(duty * period + 0.5)), 1, period).astype(np.int32)
    full = lambda v: np.full(n, v, np.float32)
    return FlatGrid(lam=rng.uniform(0, 1, n).astype(np.float32), delay_steps=rng.integers(0, 71, n).astype(np.int32),
                    period_steps=period, on_steps=on, drop_height_m=np.full(n, config.drop_height_m[0]),
                    k_total=full(config.k_total[0]))


def bench_engine(batch: int, config: SweepConfig, backend: str, devices: list[jax.Device], repeats: int = 2,
                 chunk: int = 0) -> dict:
    """Compile the engine's chunk program (MJX) or build MuJoCo C, then run `batch` random configurations chunk by
    chunk as a sweep does (MJX: `chunk` rows each, 0 = the automatic size, at most `batch`; two in flight)."""
    robot = get_robot(config.robot)
    size = min(batch, chunk or auto_chunk_limit(devices[0], config.n_steps, robot))
    config = config.replace(chunk=size, settle_band_m=config.settle_band_m or 0.005)  # no reference rows
    plan = make_plan(config, robot, devices, random_points(batch, config), dedupe=False)
    with jax.default_device(devices[0]):
        t0 = time.perf_counter()
        be = make_backend(config, robot, plan, backend, devices)
        compile_s = time.perf_counter() - t0
        n = plan.chunks.n_chunks
        rows = [np.minimum(np.arange(i * size, (i + 1) * size), batch - 1) if be.pads else np.arange(*plan.chunks.rows(i))
                for i in range(n)]
        chunks = [(run_params(config, pts), pts) for pts in map(plan.row_points, rows)]

        def run():
            previous = None
            for p in chunks:  # the next chunk is queued before the previous one is waited for
                out = be.run(*p)
                jax.block_until_ready(previous)
                previous = out
            jax.block_until_ready(previous)

        timing = measure(run, repeats=repeats)
    name = "mjx" if backend == "mjx" else f"native x{be.run.nthread}"
    return {"backend": name, "robot": robot.name, "batch": batch, "chunk": size, "n_chunks": n,
            "n_steps": config.n_steps, "compile_s": compile_s, "run_s": timing["best_s"],
            "config_steps_per_s": batch * config.n_steps / timing["best_s"], "runs_s": timing["runs_s"]}


def bench_serial(name: str, drop: Callable, config: SweepConfig, n_configs: int) -> dict:
    """`drop(**run)` (one landing, plain-Python controller, one core) over `n_configs` landings: λ from 0 to 1,
    a 20-step delay, a 4-step period, a 2-step window."""

    def run():
        for i in range(n_configs):
            drop(lam=i / max(n_configs - 1, 1), k_total=config.k_total[0], q_ref=math.radians(config.knee_rest_deg),
                 delay=20, period=4, on=2, torque_limit=config.torque_limit_nm, drop_height_m=config.drop_height_m[0],
                 n_steps=config.n_steps)

    t = measure(run)
    return {"backend": name, "robot": config.robot, "batch": 1, "n_steps": config.n_steps, "compile_s": 0.0,
            "run_s": t["best_s"] / n_configs, "config_steps_per_s": n_configs * config.n_steps / t["best_s"]}


def check_bench(batches: list[int], duration_s: float = 2.0, repeats: int = 2, native_configs: int = 8,
                native_batches: list[int] = (), pybullet_configs: int = 4, chunk: int = 0,
                robot: str = "leg") -> SweepConfig:
    """The benchmark's inputs, checked before anything compiles; the config every row runs."""
    if chunk < 0:
        raise ConfigError(f"chunk: {chunk!r} is out of range; allowed: 0 (automatic) or a number of rows >= 1")
    for name, values, lo, hi in (("batch", batches, 1, 10**8), ("native_batch", native_batches, 1, 10**7),
                                 ("repeats", [repeats], 1, 100), ("native", [native_configs], 0, 10**4),
                                 ("pybullet", [pybullet_configs], 0, 10**4)):
        for v in values:
            if not (isinstance(v, int) and lo <= v <= hi):
                raise ConfigError(f"{name}: {v!r} is out of range; allowed: {lo} .. {hi:.0e}")
    return robot_config({"duration_s": duration_s, "final_window_s": min(0.2, duration_s / 2)}, robot)


def run_bench(batches: list[int], duration_s: float = 2.0, device: str | None = None, repeats: int = 2,
              native_configs: int = 8, native_batches: list[int] = (), pybullet_configs: int = 4,
              chunk: int = 0, robot: str = "leg") -> dict:
    """All rows in one run: the serial baselines, then the engine (MuJoCo C batches, then MJX batches)."""
    config = check_bench(batches, duration_s, repeats, native_configs, native_batches, pybullet_configs, chunk, robot)
    devs = pick_devices(device)
    rob = get_robot(robot)
    rows = []
    if native_configs:
        m = rob.load(timestep_s=config.timestep_s)
        rows.append(bench_serial("mujoco-c+python", lambda **r: plain_rollout(rob, m, **r), config, native_configs))
    if pybullet_configs and pybullet_available() and robot == "leg":
        leg = PyBulletLeg(config.timestep_s)
        try:
            rows.append(bench_serial("pybullet+python", leg.drop, config, pybullet_configs))
        finally:
            leg.close()
    cpu = pick_devices("cpu")
    rows += [bench_engine(b, config, "native", cpu, repeats=1) for b in native_batches]
    rows += [bench_engine(b, config, "mjx", devs, repeats, chunk) for b in batches]
    return {**environment(devs), "jax": jax.__version__, "duration_s": duration_s, "rows": rows}


def format_table(result: dict) -> str:
    lines = [f"device {result['device']}, jax {result['jax']}, {result['duration_s']:g} s per configuration",
             f"{'backend':18s} {'batch':>8s} {'chunk':>14s} {'compile s':>10s} {'run s':>10s} {'cfg-steps/s':>12s}"]
    for r in result["rows"]:
        chunks = f"{r['n_chunks']} x {r['chunk']}" if "chunk" in r else "-"
        lines.append(f"{r['backend']:18s} {r['batch']:8d} {chunks:>14s} {r['compile_s']:10.2f} {r['run_s']:10.3f} "
                     f"{r['config_steps_per_s']:12.3g}")
    return "\n".join(lines)
