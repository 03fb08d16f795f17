"""fast_step: the unrolled Cholesky and the masked solver loop against the library code, their effect on the
lowered program (and that the check fails without them), their scope, and the version gate."""

import dataclasses
import importlib
import re
import threading
import warnings

import jax
import jax.numpy as jnp
import mujoco
import numpy as np
import pytest

from mjxsweep.engine import fast_step as fs
from mjxsweep.engine._mjx import mjx
from mjxsweep.engine.bench import random_points
from mjxsweep.core.config import make_config
from mjxsweep.engine.fast_step import MAX_UNROLLED, FastOptions, cho_solve_upper, cholesky_upper, fast_step
from mjxsweep.robots import get_robot
from mjxsweep.engine.rollout import physics_step
from mjxsweep.engine.backends import prepare, run_params, simulate_chunk

CHOLESKY_CALL = re.compile(r"custom_call @?\w*(potrf|trsm|cholesky)", re.IGNORECASE)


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


@pytest.fixture(scope="module")
def leg():
    config = make_config({"duration_s": 0.6, "final_window_s": 0.1})
    sim = prepare(config, get_robot("leg"), history_len=128)
    d = mujoco.MjData(sim.mj_model)
    d.qpos[:] = sim.qpos0
    mujoco.mj_forward(sim.mj_model, d)
    return config, sim, mjx.put_model(sim.mj_model), mjx.put_data(sim.mj_model, d)


def lowered_step(leg, fast) -> str:
    _, sim, model, data = leg
    spec = dataclasses.replace(sim.spec, fast=fast)
    return jax.jit(lambda m, d: physics_step(m, d, spec)).lower(model, data).as_text()


def test_the_fast_step_has_no_while_loop_and_no_cholesky_call(leg):
    fast = lowered_step(leg, FastOptions())
    assert "stablehlo.while" not in fast and not CHOLESKY_CALL.search(fast)
    # the check can fail: without the substitutions MJX's program has both
    plain = lowered_step(leg, None)
    assert "stablehlo.while" in plain and CHOLESKY_CALL.search(plain)
    only_cholesky = lowered_step(leg, FastOptions(solver_iterations=99))  # too long to mask: MJX's while loop stays
    assert "stablehlo.while" in only_cholesky and not CHOLESKY_CALL.search(only_cholesky)


@pytest.mark.slow
def test_fast_step_matches_the_library_step(leg):
    """Masked solver loop: bit-identical. Unrolled Cholesky: the same physics up to float32 rounding."""
    config, sim, model, data = leg
    params = run_params(config, random_points(12, config, seed=3))
    run = lambda fast: np.asarray(simulate_chunk(model, data, params, dataclasses.replace(sim.spec, fast=fast)).heights)
    library = run(None)
    cholesky_only = run(FastOptions(solver_iterations=99))
    np.testing.assert_array_equal(run(FastOptions()), cholesky_only)
    assert np.abs(cholesky_only - library).max() < 2e-5  # m; the MJX vs MuJoCo C tolerance is 5e-5 (test_rollout)


def test_the_substitution_is_scoped():
    solver = importlib.import_module("mujoco.mjx._src.solver")
    library = (jax.lax.while_loop, jax.scipy.linalg.cho_factor)
    seen = {}

    def other_thread():  # runs while the main thread is inside fast_step
        seen["while"] = int(solver.jax.lax.while_loop(lambda i: i < 5, lambda i: i + 1, 0))
        seen["solver_jax_is_a_stand_in"] = solver.jax is not jax

    with fast_step(FastOptions(solver_iterations=2)) as active:
        assert active
        assert (jax.lax.while_loop, jax.scipy.linalg.cho_factor) == library  # user code sees the library
        t = threading.Thread(target=other_thread)
        t.start()
        t.join()
        # in this context MJX's loop is masked: 2 iterations, whatever the condition says
        assert int(solver.jax.lax.while_loop(lambda i: i < 5, lambda i: i + 1, 0)) == 2
        big = jnp.eye(MAX_UNROLLED + 1) * 4.0  # too big to unroll: the library factor
        c, lower = solver.jax.scipy.linalg.cho_factor(big)
        np.testing.assert_allclose(np.asarray(c), 2.0 * np.eye(MAX_UNROLLED + 1))
    assert seen == {"while": 5, "solver_jax_is_a_stand_in": True}  # another thread: library semantics
    assert solver.jax is jax  # removed when the last fast_step exits


def test_an_unvalidated_mjx_falls_back_to_plain_mjx_with_one_warning(leg, monkeypatch):
    fs.supported.cache_clear()
    monkeypatch.setattr(fs, "VALIDATED_MJX", ("0.0.0",))
    try:
        with pytest.warns(UserWarning, match="fast_step: mujoco-mjx .* not one of the validated versions"):
            text = lowered_step(leg, FastOptions())
        assert "stablehlo.while" in text and CHOLESKY_CALL.search(text)  # plain MJX
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            lowered_step(leg, FastOptions())  # once: the verdict is cached
    finally:
        fs.supported.cache_clear()
