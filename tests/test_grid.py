"""The grid by itself: axis values to whole physics steps, the motor window, shards, the ring-buffer bucket."""

import warnings

import numpy as np
import pytest

from mjxsweep.core.config import ConfigError, make_config
from mjxsweep.core.grid import delay_steps, flat_grid, history_bucket, on_steps, period_steps, run_starts, shard_range

DT = 1e-3


def test_whole_steps_and_one_warning_per_rounded_value_then_one_for_the_rest():
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert delay_steps(np.array([0.0, 0.005, 0.07]), DT).tolist() == [0, 5, 70]
        assert period_steps(np.array([1000.0, 250.0, 20.0]), DT).tolist() == [1, 4, 50]
    assert caught == []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert delay_steps(np.arange(20) * 1e-3 + 0.3e-3, DT).tolist() == list(range(20))
    messages = [str(w.message) for w in caught]
    assert len(messages) == 6 and messages[0].startswith("delay_ms: 0.3 ms is not a whole number")
    assert messages[-1] == "delay_ms: 15 more delays rounded to whole physics steps"


@pytest.mark.parametrize("period,duty,expected", [(1, 1.0, 1), (50, 1.0, 50), (50, 0.25, 13), (4, 0.25, 1),
                                                  (50, 0.01, 1), (10, 0.5, 5)])
def test_the_motor_window_is_max_of_1ms_and_duty_over_f_within_the_period(period, duty, expected):
    assert on_steps(np.array([period]), np.array([duty]), 1e-3, DT).tolist() == [expected]


@pytest.mark.parametrize("n,shards", [(4725, 4), (10, 10), (7, 3)])
def test_shards_partition_the_grid(n, shards):
    ranges = [shard_range(n, (i, shards)) for i in range(shards)]
    assert ranges[0][0] == 0 and ranges[-1][1] == n and all(a[1] == b[0] for a, b in zip(ranges, ranges[1:]))
    with pytest.raises(ConfigError, match="shard"):
        shard_range(n, (shards, shards))


def test_the_ring_buffer_is_a_power_of_two_covering_delay_and_hold():
    assert [history_bucket(n) for n in (1, 128, 129, 1000)] == [128, 128, 256, 1024]
    grid = flat_grid(make_config({"delay_ms": [0.0, 70.0], "freq_hz": [20.0, 1000.0]}))
    assert grid.history_len >= 70 + 50 + 1 and grid.history_len & (grid.history_len - 1) == 0


def test_run_starts_join_identical_neighbours_only():
    cfg = make_config({"lam": [0.0, 1.0], "delay_ms": [0.0, 20.0], "freq_hz": [1000.0], "duty": [0.5, 1.0]})
    starts = run_starts(flat_grid(cfg)).tolist()
    assert starts == [0, 2, 4]  # λ 0: the duties agree at 1 kHz (one-step window); λ = 1: the motor is off
