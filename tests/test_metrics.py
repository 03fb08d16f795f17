"""The on-device metrics on synthetic signals: settling time, the accumulators, the Tracked reductions and the
status precedence, against plain NumPy (they know nothing of MuJoCo)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.core.metrics import (PRECEDENCE, Criteria, Status, accumulate, accumulators_init, reduce_init, reduce_step,
                              settling_time, status_of, summarize)

DT = 1e-3


def numpy_settling(h, center, band, dt):
    outside = np.flatnonzero(np.abs(h - center) > band)
    if outside.size == 0:
        return dt
    return np.inf if outside[-1] == h.size - 1 else (outside[-1] + 2) * dt


@pytest.mark.parametrize("seed", range(5))
def test_settling_time_matches_numpy_on_a_damped_oscillation(seed):
    rng = np.random.default_rng(seed)
    t = np.arange(1, 2001) * DT
    zeta, omega = rng.uniform(0.05, 0.4), rng.uniform(10, 60)
    h = 0.32 + 0.1 * np.exp(-zeta * omega * t) * np.cos(omega * t) + rng.normal(0, 1e-5, t.size)
    band = rng.uniform(1e-3, 5e-3)
    got = float(settling_time(jnp.asarray(h, jnp.float32), jnp.float32(0.32), jnp.float32(band), DT))
    assert got == pytest.approx(numpy_settling(h.astype(np.float32), np.float32(0.32), np.float32(band), DT), abs=1e-6)


def test_settling_edge_cases():
    flat = jnp.full(100, 0.3)
    assert float(settling_time(flat, 0.3, 0.01, DT)) == pytest.approx(DT)  # never outside: settled at the 1st sample
    last_out = flat.at[-1].set(0.5)
    assert float(settling_time(last_out, 0.3, 0.01, DT)) == np.inf  # outside at the end: never settled
    one_out = flat.at[9].set(0.5)  # sample j is at t = (j+1) dt: back inside from sample 10, t = 11 dt
    assert float(settling_time(one_out, 0.3, 0.01, DT)) == pytest.approx(11 * DT)


def test_accumulators_against_numpy_per_knee():
    rng = np.random.default_rng(0)
    n, k = 300, 4
    height = rng.uniform(0.2, 0.4, n).astype(np.float32)
    grf = rng.uniform(0, 50, n).astype(np.float32)
    tau = rng.normal(0, 1, (n, k)).astype(np.float32)
    vel = rng.normal(0, 3, (n, k)).astype(np.float32)
    active = rng.uniform(size=(n, k)) < 0.5
    sat = active & (rng.uniform(size=(n, k)) < 0.2)
    ok = np.ones(n, bool)
    ok[200:] = False  # diverged at step 201 (1-based), stays diverged

    def fold(acc, x):
        h, g, t, v, a, s, o = x
        return accumulate(acc, height=h, grf=g, torque=t, knee_vel=v, active=a, saturated=s, ok=o, extra={},
                          dt=DT), None

    acc, _ = jax.lax.scan(fold, accumulators_init(jnp.float32(0.425), k, {}),
                          tuple(map(jnp.asarray, (height, grf, tau, vel, active, sat, ok))))
    assert int(acc.step) == n and int(acc.diverged_step) == 201
    assert float(acc.min_height) == pytest.approx(min(0.425, height.min()))
    assert float(acc.peak_grf) == pytest.approx(grf.max())
    np.testing.assert_allclose(acc.peak_torque, np.abs(tau).max(axis=0), rtol=1e-6)
    np.testing.assert_allclose(acc.sum_torque_sq, (tau ** 2).sum(axis=0), rtol=1e-5)
    np.testing.assert_allclose(acc.energy, (np.abs(tau * vel) * DT).sum(axis=0), rtol=1e-5)
    np.testing.assert_array_equal(acc.n_active, active.sum(axis=0))
    np.testing.assert_array_equal(acc.n_saturated, sat.sum(axis=0))
    crit = Criteria(band_m=jnp.float32(0.01), max_settling_s=jnp.float32(0.7), min_final_height_m=jnp.float32(0.3),
                    thresholds={})
    m, failed = summarize(jnp.asarray(height), acc, crit, dt=DT, final_steps=50, leg_length=0.32, foot_radius=0.012)
    assert np.isnan(float(m["final_height_m"])) and float(m["diverged_at_s"]) == pytest.approx(0.201)
    assert bool(failed[Status.DIVERGED])
    assert float(m["rms_motor_torque_nm"]) == pytest.approx(np.sqrt((tau ** 2).sum(axis=0).mean() / n), rel=1e-5)
    assert float(m["motor_energy_j"]) == pytest.approx((np.abs(tau * vel) * DT).sum(), rel=1e-5)
    assert float(m["saturation_fraction"]) == pytest.approx(sat.sum() / active.sum())


@pytest.mark.parametrize("reduce,window", [("max", "run"), ("min", "run"), ("max_abs", "run"), ("max", "final"),
                                          ("min", "final"), ("max_abs", "final")])
def test_tracked_reductions(reduce, window):
    x = np.random.default_rng(1).normal(size=50).astype(np.float32)
    first = np.float32(0.1)
    acc = reduce_init(reduce, window, jnp.float32(first))
    for v in x:
        acc = reduce_step(reduce, acc, jnp.float32(v))
    values = np.r_[first, x] if window == "run" else x
    want = {"max": values.max(), "min": values.min(), "max_abs": np.abs(values).max()}[reduce]
    assert float(acc) == pytest.approx(want)


def test_status_precedence():
    t, f = jnp.bool_(True), jnp.bool_(False)
    assert int(status_of({s: f for s in PRECEDENCE})) == Status.OK
    for i, s in enumerate(PRECEDENCE):  # each failure beats every later one in PRECEDENCE
        failed = {x: (t if j >= i else f) for j, x in enumerate(PRECEDENCE)}
        assert int(status_of(failed)) == s
    assert int(status_of({Status.NOT_SETTLED: t, Status.FELL: t})) == Status.FELL  # the leg's rules alone
