"""The stochastic loop (core/loop_noise.py): with every effect off it is the deterministic law bit for bit; with
jitter, noise, quantisation and loss it matches the plain-Python event queue (oracle.NoisyQueueController) step by
step on random cases; a sample's draws depend on its cell's key and index only."""

import functools

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.core.controller import ControlParams, controller_init, controller_step
from mjxsweep.core.loop_noise import LoopNoise, cell_key, draws, noisy_init, noisy_step, quiet
from mjxsweep.engine.oracle import NoisyQueueController


def params(rng, delay, period, on):
    return ControlParams(k_active=jnp.float32(rng.uniform(0.5, 3)), d_active=jnp.float32(rng.uniform(0, 0.1)),
                         q_ref=jnp.float32(0.36), delay_steps=jnp.int32(delay), period_steps=jnp.int32(period),
                         on_steps=jnp.int32(on), torque_limit=jnp.float32(rng.uniform(0.05, 0.5)))


def noise_of(seed, cell, jitter, normal, j_max, sigma, resolution, loss):
    return LoopNoise(key=cell_key(seed, cell), jitter_steps=jnp.float32(jitter), jitter_normal=jnp.bool_(normal),
                     jitter_max=jnp.int32(j_max), noise_rad=jnp.float32(sigma), resolution_rad=jnp.float32(resolution),
                     loss=jnp.float32(loss))


CANDIDATES, HISTORY = 14, 32  # enough for every random case below (2 J // P + 2 <= 14; D + J + P + 2 <= 32): one
# compiled program for all of them


@functools.partial(jax.jit, static_argnames=("candidates", "n"))
def _engine(p, noise, q, qd, candidates, n):
    def step(state, x):
        state, out = noisy_step(p, noise, state, *x)
        return state, (out.torque, out.active)
    return jax.lax.scan(step, noisy_init(n, q[0], candidates), (q, qd))[1]


def engine(p, noise, q, qd, candidates=CANDIDATES, n=HISTORY):
    tau, active = _engine(p, noise, q, qd, candidates=candidates, n=n)
    return np.asarray(tau), np.asarray(active)


def signals(rng, steps):
    q = (0.36 + 0.3 * np.sin(np.arange(steps) * rng.uniform(0.01, 0.3)) + rng.normal(0, 0.01, steps)).astype(np.float32)
    return jnp.asarray(q), jnp.asarray(rng.normal(0, 2, steps).astype(np.float32))


@pytest.mark.parametrize("seed", range(6))
def test_every_effect_off_is_the_deterministic_law_bit_for_bit(seed):
    rng = np.random.default_rng(seed)
    period = int(rng.integers(1, 9))
    p = params(rng, int(rng.integers(0, 15)), period, int(rng.integers(1, period + 1)))
    q, qd = signals(rng, 300)
    n = 40
    tau, active = engine(p, quiet(), q, qd, 2, n)  # the fewest candidates: no jitter

    def step(state, x):
        state, out = controller_step(p, state, *x)
        return state, (out.torque, out.active)
    _, (ref_tau, ref_active) = jax.lax.scan(step, controller_init(n, q[0]), (q, qd))
    np.testing.assert_array_equal(active, np.asarray(ref_active))
    np.testing.assert_array_equal(tau, np.asarray(ref_tau))


@pytest.mark.parametrize("seed", range(24))
def test_jitter_noise_quantisation_and_loss_match_the_event_queue(seed):
    """Random delay, period, window, jitter (uniform or normal, truncated), noise, encoder resolution and loss."""
    rng = np.random.default_rng(100 + seed)
    period = int(rng.integers(1, 8))
    delay, on, j_max = int(rng.integers(0, 12)), int(rng.integers(1, period + 1)), int(rng.integers(0, 7))
    normal = bool(rng.integers(0, 2))
    noise = noise_of(seed, int(rng.integers(0, 10**6)), rng.uniform(0.5, 4) if normal else j_max, normal, j_max,
                     rng.choice([0.0, 0.01]), rng.choice([0.0, 0.005]), rng.choice([0.0, 0.05, 0.3]))
    p = params(rng, delay, period, on)
    steps = 400
    q, qd = signals(rng, steps)
    assert 2 * j_max // period + 2 <= CANDIDATES and delay + j_max + period + 2 <= HISTORY
    tau, active = engine(p, noise, q, qd)
    draw = lambda k: tuple(np.asarray(x) for x in draws(noise, jnp.int32(k)))
    ref = NoisyQueueController(float(p.k_active), float(p.q_ref), delay, period, on, float(p.torque_limit), draw,
                               d_active=float(p.d_active), resolution=float(noise.resolution_rad))
    expected = np.array([ref.step(i, q[i], qd[i]) for i in range(steps)], np.float32)
    np.testing.assert_array_equal((expected != 0), active & (tau != 0))
    np.testing.assert_allclose(tau, expected, rtol=1e-6, atol=1e-7)


def test_a_samples_draws_depend_on_its_cell_and_index_only():
    """The same cell's key gives the same draws alone, inside a vmapped batch of other cells, and at any step; other
    cells and other samples draw differently."""
    noise = noise_of(7, 12, 3.0, False, 3, 0.01, 0.0, 0.2)
    alone = [np.asarray(x) for x in draws(noise, jnp.int32(5))]
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *[noise_of(7, c, 3.0, False, 3, 0.01, 0.0, 0.2)
                                                                for c in (3, 12, 40)])
    inside = [np.asarray(x)[1] for x in jax.vmap(lambda nz: draws(nz, jnp.int32(5)))(batch)]
    for a, b in zip(alone, inside):
        np.testing.assert_array_equal(a, b)
    other_cell = draws(noise_of(7, 13, 3.0, False, 3, 0.01, 0.0, 0.2), jnp.int32(5))
    other_sample = draws(noise, jnp.int32(6))
    assert float(other_cell[1]) != float(alone[1]) and float(other_sample[1]) != float(alone[1])
    jit = [np.asarray(x) for x in jax.jit(draws)(noise, jnp.int32(5))]
    for a, b in zip(alone, jit):
        np.testing.assert_array_equal(a, b)


def test_jitter_stays_within_its_bound_and_has_the_asked_spread():
    ks = jnp.arange(4000, dtype=jnp.int32)
    uni = noise_of(1, 0, 5.0, False, 5, 0.0, 0.0, 0.0)
    j = np.asarray(jax.vmap(lambda k: draws(uni, k)[0])(ks))
    assert j.min() == -5 and j.max() == 5 and abs(j.mean()) < 0.25  # every integer of -5 .. 5
    assert len(np.unique(j)) == 11
    nor = noise_of(1, 0, 2.0, True, 4, 0.0, 0.0, 0.0)
    jn = np.asarray(jax.vmap(lambda k: draws(nor, k)[0])(ks))
    assert jn.min() >= -4 and jn.max() <= 4 and 1.7 < jn.std() < 2.2
    lossy = noise_of(1, 0, 0.0, False, 0, 0.0, 0.0, 0.05)
    lost = np.asarray(jax.vmap(lambda k: draws(lossy, k)[2])(ks))
    assert 0.035 < lost.mean() < 0.065


# ------------------------------------------------------------------------------------------- through the engine

from mjxsweep.core.config import make_config  # noqa: E402
from mjxsweep.engine import run  # noqa: E402
from mjxsweep.storage.results import config_digest  # noqa: E402

BASE = {"lam": [0.0, 0.4], "delay_ms": [10, 30], "freq_hz": [100, 1000], "duty": [0.5, 1.0], "duration_s": 0.8,
        "final_window_s": 0.1}
LOOP = {"delay_jitter_ms": 5.0, "sensor_noise_deg": 0.5, "encoder_resolution_deg": 0.05, "command_loss": 0.05,
        "seed": 11}


def metrics(cfg, backend="native", **kw):
    res = run(cfg, backend=backend, progress=False, **kw)
    return {k: np.asarray(res[k]) for k in ("viable", "status", "settling_time_s", "final_height_m", "peak_grf_n")}


def test_with_every_effect_off_the_config_and_the_results_are_todays():
    """Zero jitter, noise, resolution and loss (any seed): the config reads and hashes as one without the keys, and
    the sweep's results are the deterministic ones bit for bit."""
    plain = make_config(BASE)
    off = make_config({**BASE, "delay_jitter_ms": 0.0, "sensor_noise_deg": 0.0, "command_loss": 0.0, "seed": 5})
    assert not off.stochastic and off.to_dict() == plain.to_dict() and config_digest(off) == config_digest(plain)
    a, b = metrics(plain), metrics(off)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])


def test_a_cells_draws_are_its_own_in_any_grid_chunk_and_backend():
    """A noisy cell gives the same landing alone, in a 16-cell grid, in chunks of 3, and (within float32) on MJX."""
    cfg = make_config({**BASE, **LOOP})
    grid = metrics(cfg)
    assert make_config({**BASE, **LOOP}).stochastic
    chunked = metrics(make_config({**BASE, **LOOP, "chunk": 3}))
    for k in grid:
        np.testing.assert_array_equal(grid[k], chunked[k])
    cell = {"lam": [0.4], "delay_ms": [30], "freq_hz": [100], "duty": [0.5]}  # index (1, 1, 0, 0) of the grid
    alone = metrics(make_config({**BASE, **LOOP, **cell}))
    for k in grid:
        np.testing.assert_array_equal(alone[k].ravel(), grid[k][1, 1, 0, 0].ravel())
    other_seed = metrics(make_config({**BASE, **LOOP, "seed": 12}))
    assert not np.array_equal(other_seed["settling_time_s"], grid["settling_time_s"])  # the draws change with it
    mjx = metrics(cfg, backend="mjx")
    np.testing.assert_array_equal(mjx["viable"], grid["viable"])
    np.testing.assert_allclose(mjx["final_height_m"], grid["final_height_m"], atol=5e-4)


def test_bad_loop_values_are_one_line_naming_the_field():
    from mjxsweep.core.config import ConfigError

    for key, value, match in (("delay_jitter_ms", -1.0, "delay_jitter_ms: -1.0 is out of range"),
                              ("command_loss", 1.0, "command_loss: 1.0 is out of range"),
                              ("sensor_noise_deg", float("nan"), "sensor_noise_deg: nan is out of range"),
                              ("jitter_dist", "cauchy", "jitter_dist: 'cauchy' is not one of uniform, normal"),
                              ("seed", -3, "seed: -3 is out of range")):
        with pytest.raises(ConfigError, match=match):
            make_config({**BASE, key: value})


def test_a_shard_draws_what_the_whole_grid_draws(tmp_path):
    """Shard 2 of 3 of a noisy grid, to a file, holds the same landings as those cells of the whole grid."""
    from mjxsweep.core.grid import shard_range
    from mjxsweep.engine import run_to_file

    cfg = make_config({**BASE, **LOOP})
    whole = metrics(cfg)
    part = run_to_file(cfg, tmp_path / "s.h5", backend="native", shard=(1, 3), progress=False)
    lo, hi = shard_range(cfg.n_configs, (1, 3))
    for k in ("viable", "settling_time_s", "final_height_m"):
        np.testing.assert_array_equal(np.asarray(part.metrics[k]).ravel(), whole[k].ravel()[lo:hi])
