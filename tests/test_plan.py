"""The plan by itself (host-only NumPy, no simulation): chunk sizes, the device memory it counts per row, and the
host memory planning itself takes."""

import tracemalloc

import jax
import pytest

from mjxsweep.core.config import ConfigError, make_config
from mjxsweep.engine import estimate, select
from mjxsweep.engine.plan import (PLAN_BYTES_PER_CONFIG, available_memory, bytes_per_config, check_plan_memory,
                                  chunk_plan, make_plan, plan_history_len)
from mjxsweep.robots import get_robot

LEG = get_robot("leg")


@pytest.mark.parametrize("total,chunk,limit,multiple", [(4725, 0, 4096, 1), (10, 0, 4096, 1), (4725, 1000, 4096, 1),
                                                       (1_075_650, 0, 65536, 1), (999, 0, 256, 4)])
def test_chunks_cover_every_row_once_in_equal_sizes(total, chunk, limit, multiple):
    plan = chunk_plan(total, chunk, limit, multiple)
    rows = [plan.rows(i) for i in range(plan.n_chunks)]
    assert rows[0][0] == 0 and rows[-1][1] == total and all(a[1] == b[0] for a, b in zip(rows, rows[1:]))
    assert plan.chunk_size % multiple == 0 and plan.chunk_size <= max(chunk or limit, multiple)
    assert plan.n_chunks * plan.chunk_size - total < plan.chunk_size  # only the last chunk is padded


def test_the_memory_per_row_counts_the_controllers_ring_buffers():
    itemsize = 8 if jax.config.jax_enable_x64 else 4
    assert bytes_per_config(2000, LEG, 4096) - bytes_per_config(2000, LEG, 0) == 2 * itemsize * 4096
    short = make_config({"delay_ms": [0.0], "freq_hz": [1000.0]})
    long = make_config({"delay_ms": [0.0, 900.0], "freq_hz": [1.0], "duration_s": 2.0})
    machine = select("cpu")
    a, b = estimate(short, machine), estimate(long, machine)
    plan = make_plan(long, LEG, list(machine.devices))
    assert plan_history_len(plan.grid, plan.refs) >= 900 + 1000  # the longest delay plus the longest hold
    assert b.bytes_per_config - a.bytes_per_config == bytes_per_config(2000, LEG, plan_history_len(
        plan.grid, plan.refs)) - bytes_per_config(2000, LEG, 128)


def test_planning_takes_no_more_host_memory_than_the_estimate_says():
    config = make_config({"lam": [i / 99 for i in range(100)], "delay_ms": [float(i) for i in range(50)],
                          "freq_hz": [20.0, 50.0, 100.0, 250.0, 1000.0], "duty": [i / 10 for i in range(1, 11)],
                          "k_total": [1.5, 1.7]})
    machine = select("cpu")
    tracemalloc.start()
    try:
        est = estimate(config, machine)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert est.host_bytes == config.n_configs * PLAN_BYTES_PER_CONFIG
    assert peak <= est.host_bytes, (peak, est.host_bytes)


def test_a_plan_larger_than_the_hosts_memory_is_refused_before_it_is_built():
    if available_memory() is None:
        pytest.skip("no /proc/meminfo: the host's available memory is unknown here")
    config = make_config({"lam": [i / 9999 for i in range(10000)], "delay_ms": [float(i) for i in range(1000)],
                          "duty": [i / 100 for i in range(1, 101)], "max_configs": 10**12})  # 5e9: 2 TB to plan
    with pytest.raises(ConfigError, match="^max_configs: planning 5000000000 configurations takes"):
        estimate(config, select("cpu"))  # refused before flat_grid would allocate it
    with pytest.raises(ConfigError, match=r"^max_configs: planning 1000000000000 configurations takes"):
        check_plan_memory(10**12)  # 400 TB: more than any host has
    check_plan_memory(4725)
