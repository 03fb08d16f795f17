"""Physics evidence: MJX against MuJoCo C on the same model and controller, and sanity of the landing."""

import math

import mujoco
import numpy as np
import pytest

from mjxsweep.config import make_config
from mjxsweep.grid import on_steps, period_steps
from mjxsweep.model import load_model
from mjxsweep.native import native_rollout
from mjxsweep.sweep import simulate_points

# (λ, delay ms, frequency Hz, duty) — stable landings of different kinds, and one that fails slowly
POINTS = [(1.0, 0, 1000, 1.0), (0.5, 20, 50, 0.5), (0.0, 10, 1000, 1.0), (0.3, 30, 100, 0.25), (0.0, 50, 1000, 1.0),
          (0.2, 0, 250, 0.25)]  # the last: a slow sag where a capped CG solver drifted by 9 mm
# Checked against the converged solve only: MuJoCo C's own line search, capped at the model's 2 steps, is 0.25 mm off
# here (benchmarks/solver_accuracy.py), so "the same settings" are not the same computation; MJX's is done in 2.
CONVERGED_ONLY = [(0.1, 35, 100, 0.5)]
ALL_POINTS = POINTS + CONVERGED_ONLY  # the rollout's rows: POINTS first, so POINTS[i] is row i
TOL_SAME_M = 5e-5  # hip height, MJX float32 vs MuJoCo C float64, same solver settings (measured ≤ 0.005 mm)
TOL_CONVERGED_M = 5e-5  # capped solver (Newton 2/2) vs MuJoCo C converged (measured ≤ 0.031 mm)


@pytest.fixture(scope="module")
def config():
    return make_config({"duration_s": 1.2})


@pytest.fixture(scope="module")
def mjx_heights(config):
    lam, delay, freq, duty = map(np.array, zip(*ALL_POINTS))
    return simulate_points(config, lam, delay, freq, duty)


def c_heights(config, lam, delay_ms, freq, duty, iterations=None):
    m = load_model()
    if iterations is not None:  # MuJoCo's defaults: a converged solve, the accuracy reference
        m.opt.iterations, m.opt.ls_iterations = iterations, 50
    per = int(period_steps(np.array([freq]), config.timestep_s)[0])
    on = int(on_steps(np.array([per]), np.array([duty]), 1e-3, config.timestep_s)[0])
    out = native_rollout(m, lam=lam, k_total=config.k_total, q_ref=math.radians(config.knee_rest_deg),
                         delay=int(round(delay_ms)), period=per, on=on, torque_limit=config.torque_limit_nm,
                         drop_height_m=config.drop_height_m, n_steps=config.n_steps)
    return out["heights"]


@pytest.mark.parametrize("i", range(len(POINTS)))
def test_mjx_matches_mujoco_c_same_settings(config, mjx_heights, i):
    ref = c_heights(config, *POINTS[i])
    err = np.max(np.abs(mjx_heights[i] - ref))
    assert err < TOL_SAME_M, f"{POINTS[i]}: max |Δh| = {err * 1e3:.3f} mm"


@pytest.mark.parametrize("i", range(len(ALL_POINTS)))
def test_capped_solver_matches_converged_mujoco_c(config, mjx_heights, i):
    point = ALL_POINTS[i]
    ref = c_heights(config, *point, iterations=100)
    err = np.max(np.abs(mjx_heights[i] - ref))
    assert err < TOL_CONVERGED_M, f"{point}: max |Δh| vs converged solver = {err * 1e3:.3f} mm"


def test_model_mass_and_geometry():
    m = load_model()
    assert m.body_mass.sum() == pytest.approx(0.6, abs=1e-6)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
    assert m.body_mass[body] > 0.5 * m.body_mass.sum()  # most of the mass at the hip
    assert m.opt.timestep == 0.001


def test_lambda_one_ignores_controller_timing(config):
    h = simulate_points(config, [1.0] * 4, [0, 30, 70, 45], [1000, 20, 50, 250], [1.0, 0.25, 0.5, 1.0])
    np.testing.assert_array_equal(h[1:], np.broadcast_to(h[0], h[1:].shape))


def test_lambda_zero_without_delay_matches_lambda_one(config):
    h = simulate_points(config, [1.0, 0.0], [0, 0], [1000, 1000], [1.0, 1.0])
    # same total stiffness: the one-step sampling of the motor is the only difference
    assert np.max(np.abs(h[0] - h[1])) < 2e-3
