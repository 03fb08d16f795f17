"""fast_step: the unrolled Cholesky, the masked solver loop and the static gathers against the library code."""

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from mjxsweep.bench import _random_params
from mjxsweep.config import make_config
from mjxsweep.fast_step import (MAX_STATIC_INDICES, MAX_UNROLLED, cho_solve_upper, cholesky_upper, fast_step,
                                 static_take_rows)
from mjxsweep.sweep import prepare, simulate_chunk


@pytest.mark.parametrize("n", [1, 2, 3, 8, MAX_UNROLLED])
def test_unrolled_cholesky_factors_and_solves(n):
    rng = np.random.default_rng(n)
    a = rng.normal(size=(n, n))
    a = a @ a.T + n * np.eye(n)
    u = np.asarray(cholesky_upper(jnp.asarray(a, jnp.float32)), np.float64)
    assert np.all(np.tril(u, -1) == 0)
    np.testing.assert_allclose(u, np.linalg.cholesky(a).T, rtol=2e-5, atol=2e-5)
    for b in (rng.normal(size=n), rng.normal(size=(n, 3))):
        x = np.asarray(cho_solve_upper(jnp.asarray(u, jnp.float32), jnp.asarray(b, jnp.float32)))
        np.testing.assert_allclose(x, np.linalg.solve(a, b), rtol=1e-4, atol=1e-5)


def test_not_positive_definite_gives_nan_like_the_library():
    assert np.isnan(np.asarray(cholesky_upper(jnp.array([[1.0, 2.0], [2.0, 1.0]])))).any()


def test_substitution_is_scoped_and_falls_back_for_large_matrices():
    linalg = jax.scipy.linalg
    before = (linalg.cho_factor, linalg.cho_solve, jax.lax.while_loop)
    n = MAX_UNROLLED + 1
    a = jnp.eye(n) * 4.0
    with fast_step(solver_iterations=2):
        assert linalg.cho_factor is not before[0]
        c, lower = linalg.cho_factor(a)  # too big: the library call, upper factor as scipy returns it
        np.testing.assert_allclose(np.asarray(linalg.cho_solve((c, lower), jnp.ones(n))), 0.25 * np.ones(n), rtol=1e-6)
        # a while loop that is not MJX's solver loop keeps its library semantics (runs to its own condition)
        assert int(jax.lax.while_loop(lambda i: i < 5, lambda i: i + 1, 0)) == 5
    assert (linalg.cho_factor, linalg.cho_solve, jax.lax.while_loop) == before


def test_fast_step_matches_the_library_step():
    """Masked solver loop: bit-identical. Unrolled Cholesky: the same physics up to float32 rounding."""
    config = make_config({"duration_s": 0.6, "final_window_s": 0.1})
    sim = prepare(config, history_len=128)
    params = _random_params(config, 12, seed=3)
    run = lambda **kw: np.asarray(simulate_chunk(sim.model, sim.data0, params,
                                                 dataclasses.replace(sim.spec, **kw)).heights)
    library = run(unrolled_cholesky=False, masked_solver_loop=False)
    shipped = run(masked_solver_loop=False)
    np.testing.assert_array_equal(run(masked_solver_loop=True, unroll_line_search=True), shipped)
    assert np.abs(shipped - library).max() < 2e-5  # m; the MJX vs MuJoCo C tolerance is 5e-5 (test_physics)


@pytest.mark.parametrize("idx", [[2, 0, 1], [0, 1, 2], [3, 3, 1, 2], [-1, 0]])
def test_static_take_rows_matches_numpy(idx):
    x = np.arange(4 * 3, dtype=np.float32).reshape(4, 3)
    out = static_take_rows(jnp.asarray(x), np.array(idx))
    np.testing.assert_array_equal(np.asarray(out), x[np.array(idx)])


def test_static_take_rows_declines_what_it_cannot_write_as_slices():
    x = jnp.zeros((4, 2))
    assert static_take_rows(x, np.array([0, 4])) is None  # out of range: the library's gather semantics
    assert static_take_rows(x, np.zeros(MAX_STATIC_INDICES + 1, int)) is None
    assert static_take_rows(x, np.array([[0, 1]])) is None


def test_static_gathers_give_the_same_values_and_fewer_gathers():
    from mujoco.mjx._src import scan as mjx_scan

    x = np.arange(5 * 3 * 3, dtype=np.float32).reshape(5, 3, 3)
    upper = ([0, 1, 2, 0, 0, 1], [0, 1, 2, 1, 2, 2])

    def pick(a):  # the two forms MJX uses: Tracer indexing with index lists, and scan._take
        return a[:, 0][upper], mjx_scan._take(a, np.array([4, 0, 2]))

    library = jax.jit(pick).lower(x)
    with fast_step(static_gathers=True):
        static = jax.jit(jax.vmap(pick)).lower(x[None])
        for got, want in zip(jax.jit(pick)(x), pick(x)):  # in eager mode too
            np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
        assert static.as_text().count("gather") == 0
    assert library.as_text().count("gather") > 0
    assert mjx_scan._take.__module__ == "mujoco.mjx._src.scan"  # restored on exit


def test_static_gathers_keep_the_physics():
    config = make_config({"duration_s": 0.6, "final_window_s": 0.1})
    sim = prepare(config, history_len=128)
    params = _random_params(config, 12, seed=5)
    run = lambda sg: np.asarray(simulate_chunk(sim.model, sim.data0, params,
                                               dataclasses.replace(sim.spec, static_gathers=sg)).heights)
    assert np.abs(run(True) - run(False)).max() < 1e-6  # m: the same values, float32 fusion-order rounding only
