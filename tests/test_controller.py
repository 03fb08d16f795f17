"""The JAX controller against the plain-Python event-queue implementation of the timing rule."""

import itertools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.core.controller import ControlParams, controller_init, controller_step
from mjxsweep.core.grid import on_steps, period_steps
from mjxsweep.engine.oracle import QueueController


def jax_torques(q, k_active, q_ref, delay, period, on, limit, history_len, d_active=0.0, qd=None):
    qd = np.zeros_like(q) if qd is None else qd
    params = ControlParams(*(jnp.asarray(x) for x in (np.float32(k_active), np.float32(d_active), np.float32(q_ref),
                                                       np.int32(delay), np.int32(period), np.int32(on),
                                                       np.float32(limit))))

    def step(state, x):
        state, out = controller_step(params, state, *x)
        return state, (out.torque, out.active, out.saturated)

    _, (tau, active, sat) = jax.lax.scan(step, controller_init(history_len, q[0]),
                                         (jnp.asarray(q, jnp.float32), jnp.asarray(qd, jnp.float32)))
    return np.asarray(tau), np.asarray(active), np.asarray(sat)


def queue_torques(q, k_active, q_ref, delay, period, on, limit, d_active=0.0, qd=None):
    qd = np.zeros_like(q) if qd is None else qd
    c = QueueController(k_active, q_ref, delay, period, on, limit, d_active)
    return np.array([c.step(i, float(x), float(v)) for i, (x, v) in enumerate(zip(q, qd))])


def rule_active(n, delay, period, on):
    """The rule in time, written out: step i is on iff t_i ∈ [t_k + delay, t_k + delay + a) for some sample k."""
    out = np.zeros(n, bool)
    for k in range(0, n, period):
        out[k + delay: min(n, k + delay + on)] = True
    return out


CASES = list(itertools.product([0, 1, 3, 7, 25, 60], [1, 2, 5, 20, 50], [0.1, 0.25, 0.5, 1.0]))


@pytest.mark.parametrize("delay,period,duty", CASES)
def test_matches_event_queue(delay, period, duty):
    n = 400
    rng = np.random.default_rng(delay * 1000 + period)
    q = np.cumsum(rng.normal(0, 0.02, n)).astype(np.float32) + 0.3
    on = int(on_steps(np.array([period]), np.array([duty]), 1e-3, 1e-3)[0])
    assert 1 <= on <= period
    qd = rng.normal(0, 3.0, n).astype(np.float32)  # the PD law's velocity feedback: sampled and delayed alike
    tau, active, _ = jax_torques(q, 1.3, 0.36, delay, period, on, 100.0, 111, 0.07, qd)  # one shape: no recompiles
    ref = queue_torques(q, 1.3, 0.36, delay, period, on, 100.0, 0.07, qd)
    np.testing.assert_allclose(tau, ref, rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(active, rule_active(n, delay, period, on))


def test_zero_before_first_command_and_outside_windows():
    q = np.full(100, 1.0, np.float32)
    tau, active, _ = jax_torques(q, 2.0, 0.0, 13, 10, 3, 100.0, 24)
    assert np.all(tau[:13] == 0) and not active[:13].any()
    assert np.all(tau[13:16] == -2.0) and np.all(tau[16:23] == 0.0) and np.all(tau[23:26] == -2.0)


def test_torque_bound_and_saturation_flag():
    q = np.linspace(0, 3, 50).astype(np.float32)
    tau, active, sat = jax_torques(q, 1.0, 0.0, 0, 1, 1, 1.5, 3)
    assert np.max(np.abs(tau)) == pytest.approx(1.5)
    np.testing.assert_array_equal(sat, np.abs(q) > 1.5)


def test_delay_longer_than_period_uses_the_right_sample():
    # A ramp makes every sample distinct: the torque at step i must come from sample i - delay (P = 1).
    q = np.arange(200, dtype=np.float32) * 1e-3
    tau, _, _ = jax_torques(q, 1.0, 0.0, 70, 1, 1, 100.0, 72)
    np.testing.assert_allclose(tau[70:], -q[:130], rtol=1e-6)


def test_period_and_window_rounding():
    with pytest.warns(UserWarning, match="rounded to 3 steps"):
        assert period_steps(np.array([300.0]), 1e-3)[0] == 3
    # duty below the 1 ms minimum window still gives one step; 100 % duty gives the whole period
    assert on_steps(np.array([4]), np.array([0.1]), 1e-3, 1e-3)[0] == 1
    assert on_steps(np.array([50]), np.array([1.0]), 1e-3, 1e-3)[0] == 50
    assert on_steps(np.array([50]), np.array([0.25]), 1e-3, 1e-3)[0] == 13  # 12.5 steps rounds half up
