"""Scaling paths: MuJoCo C backend vs MJX, shards + merge, the configuration axis sharded over devices."""

import os
import subprocess
import sys
import textwrap

import h5py
import numpy as np
import pytest

from mjxsweep.core.config import ConfigError, make_config
from mjxsweep.core.grid import shard_range
from mjxsweep.storage.results import StorageError, merge_shards
from mjxsweep.engine import run_sweep, sweep_to_file

TINY = {"lam": [0.0, 0.5, 1.0], "delay_ms": [0.0, 40.0], "freq_hz": [100.0, 1000.0], "duty": [1.0], "duration_s": 0.8}


@pytest.mark.slow  # MJX against MuJoCo C in the default tier: test_rollout.py (one MJX compile)
def test_native_backend_agrees_with_mjx(small_sweep, small_sweep_mjx):
    native = small_sweep
    np.testing.assert_array_equal(native.metrics["viable"], small_sweep_mjx.metrics["viable"])
    np.testing.assert_array_equal(native.metrics["status"], small_sweep_mjx.metrics["status"])
    dh = np.abs(native.metrics["final_height_m"] - small_sweep_mjx.metrics["final_height_m"])
    assert dh.max() < 1e-4, f"final height differs by {dh.max() * 1e3:.3f} mm"
    a, b = native.metrics["settling_time_s"], small_sweep_mjx.metrics["settling_time_s"]
    np.testing.assert_array_equal(np.isinf(a), np.isinf(b))
    finite = np.isfinite(a)
    ds = np.abs(a[finite] - b[finite])
    # the settling time jumps where a peak grazes the band edge: float32 vs float64 may land a few steps apart
    assert np.mean(ds <= 1.5e-3) >= 0.9 and ds.max() <= 0.01, ds
    np.testing.assert_allclose(native.metrics["peak_grf_n"], small_sweep_mjx.metrics["peak_grf_n"], rtol=0.02)
    np.testing.assert_allclose(native.metrics["motor_energy_j"], small_sweep_mjx.metrics["motor_energy_j"], rtol=0.01,
                               atol=1e-3)


def test_shard_ranges_cover_the_grid():
    ranges = [shard_range(4725, (i, 7)) for i in range(7)]
    assert ranges[0][0] == 0 and ranges[-1][1] == 4725
    assert all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
    with pytest.raises(ValueError, match="shard"):
        shard_range(10, (3, 3))


def test_shards_merge_into_the_full_file(tmp_path):
    cfg = make_config(TINY)
    full = sweep_to_file(cfg, tmp_path / "full.h5", backend="native", progress=False)["path"]
    parts = [sweep_to_file(cfg, tmp_path / f"s{i}.h5", backend="native", progress=False, shard=(i, 3))["path"]
             for i in range(3)]
    with pytest.raises(StorageError, match="missing"):
        merge_shards(parts[:2], tmp_path / "bad.h5")
    merged = merge_shards(parts, tmp_path / "merged.h5")
    with h5py.File(full) as a, h5py.File(merged) as b:
        for name in ("viable", "status", "settling_time_s", "final_height_m", "peak_grf_n"):
            np.testing.assert_array_equal(a[name][...], b[name][...])
        assert b.attrs["config_digest"] == a.attrs["config_digest"]
    other = sweep_to_file(make_config({**TINY, "duration_s": 0.9}), tmp_path / "o.h5", backend="native",
                          progress=False, shard=(0, 3))["path"]
    with pytest.raises(StorageError, match="another grid"):
        merge_shards([parts[1], other, parts[2]], tmp_path / "bad2.h5")


SHARDED = textwrap.dedent("""
    import numpy as np, jax
    from mjxsweep.core.config import make_config
    from mjxsweep.engine import run_sweep
    assert len(jax.devices()) == 2, jax.devices()
    cfg = make_config({tiny!r})
    one = run_sweep(cfg, backend="mjx", progress=False, n_devices=1)
    two = run_sweep(cfg, backend="mjx", progress=False, n_devices=2)
    assert two.device.endswith("x 2"), two.device
    for k in ("viable", "status"):
        np.testing.assert_array_equal(one.metrics[k], two.metrics[k], err_msg=k)
    # XLA vectorises a shard's rows differently from the whole batch's: float32 rounding only
    for k in ("final_height_m", "min_height_m", "peak_grf_n", "motor_energy_j", "settling_time_s"):
        np.testing.assert_allclose(one.metrics[k], two.metrics[k], rtol=1e-5, atol=1e-6, err_msg=k)
    print("sharded ok")
""")


@pytest.mark.slow
def test_sharded_over_two_fake_cpu_devices_is_identical():
    env = {**os.environ, "XLA_FLAGS": "--xla_force_host_platform_device_count=2", "JAX_PLATFORMS": "cpu"}
    proc = subprocess.run([sys.executable, "-c", SHARDED.format(tiny=TINY)], capture_output=True, text=True, env=env,
                          timeout=600)
    assert proc.returncode == 0 and "sharded ok" in proc.stdout, proc.stderr[-3000:]


def test_pybullet_baseline_is_the_same_landing():
    """The PyBullet baseline (optional bench extra) lands the λ = 1 leg where MuJoCo C does, give or take contact."""
    pytest.importorskip("pybullet")
    import math

    from mjxsweep.engine.oracle import plain_rollout
    from mjxsweep.engine.pybullet_leg import PyBulletLeg
    from mjxsweep.robots import get_robot

    cfg = make_config({"duration_s": 1.0})
    kw = dict(lam=1.0, k_total=cfg.k_total[0], q_ref=math.radians(cfg.knee_rest_deg), delay=0, period=1, on=1,
              torque_limit=cfg.torque_limit_nm, drop_height_m=cfg.drop_height_m[0], n_steps=cfg.n_steps)
    leg = PyBulletLeg()
    pb = leg.drop(**kw)
    leg.close()
    robot = get_robot("leg")
    mj = plain_rollout(robot, robot.load(), **kw)["heights"]
    assert abs(pb[-1] - mj[-1]) < 5e-3 and pb.min() > 0.28


@pytest.mark.slow
def test_bench_runs_a_batch_in_chunks():
    import jax

    from mjxsweep.engine.bench import bench_engine, run_bench

    row = bench_engine(10, make_config({"duration_s": 0.1, "final_window_s": 0.05}), "mjx", jax.devices("cpu"),
                       repeats=1, chunk=4)
    assert (row["batch"], row["chunk"], row["n_chunks"], row["n_steps"]) == (10, 4, 3, 100)
    assert row["run_s"] > 0 and row["config_steps_per_s"] == pytest.approx(10 * 100 / row["run_s"])
    with pytest.raises(ConfigError, match="chunk: -1 is out of range"):
        run_bench([8], chunk=-1)


def test_gpu_chunk_is_capped_by_the_fastest_size_and_by_free_memory():
    from types import SimpleNamespace

    from mjxsweep.robots import get_robot
    from mjxsweep.engine.plan import auto_chunk_limit, bytes_per_config

    leg, quad = get_robot("leg"), get_robot("quadruped")
    gpu = lambda limit, used=0: SimpleNamespace(platform="gpu",
                                                memory_stats=lambda: {"bytes_limit": limit, "bytes_in_use": used})
    assert auto_chunk_limit(gpu(64 * 2**30), 2000, leg) == leg.gpu_chunk == 65_536  # a large card: the optimum
    assert auto_chunk_limit(gpu(64 * 2**30), 2000, quad) == quad.gpu_chunk
    small = auto_chunk_limit(gpu(2**30, used=2**28), 2000, leg)  # 768 MiB free: half of it over the bytes per config
    assert small == int(0.5 * (2**30 - 2**28) // bytes_per_config(2000, leg)) < leg.gpu_chunk
    assert auto_chunk_limit(SimpleNamespace(platform="gpu", memory_stats=lambda: None), 2000, leg) == 16_384


@pytest.mark.slow
def test_backends_agree_at_the_extremes_of_the_validated_ranges():
    """The stiffest knee the step integrates stably, delays of 0 and 70 ms, 1 Hz and 1 kHz, λ 0 and 1, drops from
    just above the floor and from 2 m, an unbounded motor: the two backends give the same statuses, and a passive
    (λ = 1) leg never diverges numerically. (With an unbounded motor, a stiff knee delayed by 70 ms is a truly
    unstable loop: it may diverge, on both backends alike.) A stiffer knee is refused before anything runs."""
    import math

    from mjxsweep.robots import get_robot

    leg = get_robot("leg")
    m = leg.load()
    stiffest = leg.layout(m).max_stiffness(m, math.radians(20.46))
    cfg = make_config({"lam": [0.0, 1.0], "delay_ms": [0.0, 70.0], "freq_hz": [1 / 0.6, 1000.0], "duty": [1.0],
                       "k_total": [stiffest * 0.999, 1.6717], "drop_height_m": [0.34, 2.0], "duration_s": 0.6,
                       "final_window_s": 0.1, "torque_limit_nm": 1e4})
    mjx = run_sweep(cfg, backend="mjx", progress=False)
    native = run_sweep(cfg, backend="native", progress=False)
    np.testing.assert_array_equal(mjx.metrics["status"], native.metrics["status"])
    passive = np.asarray(cfg.lam)[np.unravel_index(np.arange(cfg.n_configs), cfg.grid_shape)[2]] == 1.0
    assert not (mjx.metrics["status"][passive] == 3).any()
    with pytest.raises(ConfigError, match=r"k_total: .* is out of range; allowed: 0 < k_total <= 833 Nm/rad"):
        run_sweep(make_config({**cfg.to_dict(), "k_total": [stiffest * 1.01]}), backend="native", progress=False)
