"""The rollout of every robot against its independent reference: MJX against MuJoCo C (`mujoco.mj_step` with the
plain-Python event-queue controller, mjxsweep.engine.oracle) on the same model, one named tolerance per robot."""

import math

import mujoco
import numpy as np
import pytest

from conftest import QUAD_POINTS
from mjxsweep.studies.cases import read_cases_file
from mjxsweep.core.config import make_config
from mjxsweep.core.grid import on_steps, period_steps
from mjxsweep.engine.oracle import plain_rollout
from mjxsweep.robots import get_robot
from mjxsweep.robots.quadruped import pitch_roll
from mjxsweep.engine import simulate_points

LEG, QUAD = get_robot("leg"), get_robot("quadruped")

# ------------------------------------------------------------------------------------------------------ the leg

# (λ, delay ms, frequency Hz, duty) — stable landings of different kinds, and one that fails slowly
POINTS = [(1.0, 0, 1000, 1.0), (0.5, 20, 50, 0.5), (0.0, 10, 1000, 1.0), (0.3, 30, 100, 0.25), (0.0, 50, 1000, 1.0),
          (0.2, 0, 250, 0.25)]  # the last: a slow sag where a capped CG solver drifted by 9 mm
# Checked against the converged solve only: MuJoCo C's own line search, capped at the model's 2 steps, is 0.25 mm off
# here (scripts/solver_accuracy.py), so "the same settings" are not the same computation; MJX's is done in 2.
CONVERGED_ONLY = [(0.1, 35, 100, 0.5)]
ALL_POINTS = POINTS + CONVERGED_ONLY  # the rollout's rows: POINTS first, so POINTS[i] is row i
TOL_LEG_M = 5e-5  # hip height, MJX float32 vs MuJoCo C float64 (measured ≤ 0.005 mm same settings, ≤ 0.031 mm
# against the converged solve)


@pytest.fixture(scope="module")
def config():
    return make_config({"duration_s": 1.2})


@pytest.fixture(scope="module")
def mjx_heights(config):
    lam, delay, freq, duty = map(np.array, zip(*ALL_POINTS))
    return simulate_points(config, lam, delay, freq, duty, backend="mjx")


def steps(config, delay_ms, freq, duty):
    per = int(period_steps(np.array([freq]), config.timestep_s)[0])
    on = int(on_steps(np.array([per]), np.array([duty]), config.min_on_ms * 1e-3, config.timestep_s)[0])
    return dict(delay=int(round(delay_ms * 1e-3 / config.timestep_s)), period=per, on=on)


def c_heights(config, lam, delay_ms, freq, duty, iterations=None):
    m = LEG.load()
    if iterations is not None:  # MuJoCo's defaults: a converged solve, the accuracy reference
        m.opt.iterations, m.opt.ls_iterations = iterations, 50
    out = plain_rollout(LEG, m, lam=lam, k_total=config.k_total[0], q_ref=math.radians(config.knee_rest_deg),
                        torque_limit=config.torque_limit_nm, drop_height_m=config.drop_height_m[0],
                        n_steps=config.n_steps, **steps(config, delay_ms, freq, duty))
    return out["heights"]


@pytest.mark.parametrize("i", range(len(POINTS)))
def test_leg_mjx_matches_mujoco_c_same_settings(config, mjx_heights, i):
    err = np.max(np.abs(mjx_heights[i] - c_heights(config, *POINTS[i])))
    assert err < TOL_LEG_M, f"{POINTS[i]}: max |Δh| = {err * 1e3:.3f} mm"


@pytest.mark.parametrize("i", range(len(ALL_POINTS)))
def test_leg_capped_solver_matches_converged_mujoco_c(config, mjx_heights, i):
    err = np.max(np.abs(mjx_heights[i] - c_heights(config, *ALL_POINTS[i], iterations=100)))
    assert err < TOL_LEG_M, f"{ALL_POINTS[i]}: max |Δh| vs converged solver = {err * 1e3:.3f} mm"


def test_leg_model_mass_and_geometry():
    m = LEG.load()
    assert m.body_mass.sum() == pytest.approx(0.6, abs=1e-6)
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "body")
    assert m.body_mass[body] > 0.5 * m.body_mass.sum()  # most of the mass at the hip
    assert m.opt.timestep == 0.001


def test_lambda_one_ignores_controller_timing(config):
    h = simulate_points(config, [1.0] * 4, [0, 30, 70, 45], [1000, 20, 50, 250], [1.0, 0.25, 0.5, 1.0], backend="mjx")
    np.testing.assert_array_equal(h[1:], np.broadcast_to(h[0], h[1:].shape))


def test_lambda_zero_without_delay_matches_lambda_one(config):
    h = simulate_points(config, [1.0, 0.0], [0, 0], [1000, 1000], [1.0, 1.0], backend="mjx")
    # same total stiffness: the one-step sampling of the motor is the only difference
    assert np.max(np.abs(h[0] - h[1])) < 2e-3


# ------------------------------------------------------------------------------------------------ the quadruped

# MJX (float32) vs MuJoCo C (float64), same model and solver settings, base height:
TOL_QUAD_SHORT_M = 5e-5  # over the first 0.3 s (fall and first impact; measured ≤ 0.0005 mm)
TOL_QUAD_LONG_M = 1e-3  # over 1.5 s (measured ≤ 0.48 mm: the delayed hybrid point's rebound amplifies round-off)
TOL_QUAD_PITCH_DEG = 0.5  # over 1.5 s (measured ≤ 0.13°)
STANDING_KNEE_DEG = 30.20  # the calibration target: the λ = 1 single leg's standing knee flexion


@pytest.fixture(scope="module")
def quad(quad_cases):
    """The cases run as stored in its file (so this also reads the storage back)."""
    return read_cases_file(quad_cases["path"])["data"]


@pytest.fixture(scope="module")
def quad_c(quad_case_file):
    cfg = quad_case_file.config
    m = QUAD.load()
    return [plain_rollout(QUAD, m, lam=c.lam, k_total=c.k_total, q_ref=math.radians(cfg.knee_rest_deg),
                          torque_limit=cfg.torque_limit_nm, drop_height_m=c.drop_height_m, n_steps=cfg.n_steps,
                          **steps(cfg, c.delay_ms, c.freq_hz, c.duty)) for c in quad_case_file.cases]


def numpy_verdict(out, cfg, layout):
    """The quadruped's verdict on a MuJoCo C run in plain NumPy (an independent check of the traced metrics)."""
    h, qpos = out["heights"], out["qpos"]
    n_final = int(round(cfg.final_window_s / cfg.timestep_s))
    final = float(np.mean(h[-n_final:]))
    outside = np.flatnonzero(np.abs(h - final) > cfg.settle_band_m)
    settle = cfg.timestep_s if outside.size == 0 else (math.inf if outside[-1] == h.size - 1 else (outside[-1] + 2) * cfg.timestep_s)
    pitch, roll = map(np.asarray, zip(*(pitch_roll(q[3:7]) for q in qpos)))
    knees = qpos[:, list(layout.knee_qpos)]
    w, x, y, z = qpos[:, 3:7].T
    r2 = np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], axis=1)
    clearance = qpos[:, 2] - np.abs(r2) @ np.array(layout.base_half_size_m)
    tilt = np.maximum(np.abs(pitch[-n_final:]), np.abs(roll[-n_final:])).max()
    checks = [("base_contact", clearance.min() <= cfg.base_contact_clearance_m), ("fell", final < cfg.min_final_height_m),
              ("tipped", tilt > cfg.max_final_tilt_deg),
              ("knee_at_limit", knees[-n_final:].max() >= layout.knee_range_rad[1] - math.radians(cfg.knee_limit_margin_deg)),
              ("not_settled", settle > cfg.max_settling_s)]
    return {"status": next((name for name, bad in checks if bad), "ok"), "final_height_m": final,
            "peak_knee_deg": math.degrees(knees.max()), "pitch_deg": pitch}


@pytest.fixture(scope="module")
def quad_mjx(quad_cases_mjx):
    return read_cases_file(quad_cases_mjx["path"])["data"]


@pytest.mark.slow
def test_quadruped_mjx_matches_mujoco_c(quad_mjx, quad_c, quad_case_file):
    quad = quad_mjx
    layout = QUAD.layout(QUAD.load())
    for i, ref in enumerate(quad_c):
        dh = np.abs(quad["base_height_m"][i] - ref["heights"])
        dp = np.max(np.abs(quad["pitch_deg"][i] - numpy_verdict(ref, quad_case_file.config, layout)["pitch_deg"]))
        assert dh[:300].max() < TOL_QUAD_SHORT_M, f"{QUAD_POINTS[i]}: max |Δh| = {dh[:300].max() * 1e3:.4f} mm, 0.3 s"
        assert dh.max() < TOL_QUAD_LONG_M, f"{QUAD_POINTS[i]}: max |Δh| = {dh.max() * 1e3:.3f} mm over 1.5 s"
        assert dp < TOL_QUAD_PITCH_DEG, f"{QUAD_POINTS[i]}: max |Δpitch| = {dp:.3f} deg over 1.5 s"
        # the qpos snapshot at the end equals the state MuJoCo C reaches (knees)
        np.testing.assert_allclose(quad["snapshot_qpos"][i, -1, list(layout.knee_qpos)],
                                   ref["qpos"][-1, list(layout.knee_qpos)], atol=2e-3)


def test_quadruped_metrics_match_a_numpy_verdict_on_c(quad, quad_c, quad_case_file):
    layout = QUAD.layout(QUAD.load())
    codes = {0: "ok", 1: "not_settled", 2: "fell", 3: "diverged", 4: "base_contact", 5: "tipped", 6: "knee_at_limit"}
    for i, ref in enumerate(quad_c):
        v = numpy_verdict(ref, quad_case_file.config, layout)
        assert codes[int(quad["status"][i])] == v["status"]
        assert quad["final_height_m"][i] == pytest.approx(v["final_height_m"], abs=2e-4)
        assert quad["peak_knee_deg"][i] == pytest.approx(v["peak_knee_deg"], abs=0.05)


def test_passive_quadruped_dropped_low_stands(quad):
    assert quad["viable"][0] and quad["status"][0] == 0
    assert 0.31 < quad["final_height_m"][0] < 0.33  # standing: 0.32 m cos(30.2°/2) + 0.012 m = 0.321 m
    assert quad["final_tilt_deg"][0] < 1.0 and not quad["base_floor_contact"][0] and not quad["knee_at_limit"][0]
    assert quad["final_knee_deg"][0] == pytest.approx(STANDING_KNEE_DEG, abs=1.0)
    assert quad["peak_motor_torque_nm"][0] == 0.0  # λ = 1: the motor never acts


def test_undelayed_motor_is_the_passive_spring(quad):
    # same total stiffness, no delay, 1 kHz, torque below the bound: the same physics step by step
    np.testing.assert_allclose(quad["base_height_m"][1], quad["base_height_m"][0], atol=1e-6)
    assert quad["peak_motor_torque_nm"][1] > 0.1


def test_hybrid_point_uses_its_motor_windows(quad):
    assert quad["peak_motor_torque_nm"][2] > 0.1 and quad["motor_energy_j"][2] > 0.0
    assert quad["viable"][2]


def test_quadruped_model_totals_two_kilograms():
    m = QUAD.load()
    lay = QUAD.layout(m)
    assert m.body_mass.sum() == pytest.approx(2.0, abs=1e-9)
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
    assert m.body_mass[base] == pytest.approx(2.0 - 4 * (0.1485 + 0.0307 + 0.0069), abs=1e-9)
    # the base inertia is Solo-8's scaled by the same factor as its mass
    np.testing.assert_allclose(m.body_inertia[base], np.array([0.00579, 0.01938, 0.02476]) * 1.2556 / 1.433, rtol=1e-3)
    assert m.opt.timestep == 0.001 and m.nv == 6 + 8
    assert lay.segment_length_m == pytest.approx(0.16) and lay.knee_range_rad == (0.0, 2.6)
    # MJX contact: explicit pairs only (four feet and the base against the floor)
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.npair == 5 and np.all(m.pair_dim == 3) and m.neq == 4
    assert lay.contact_geoms == ("base", "FL_foot", "FR_foot", "HL_foot", "HR_foot")


# ------------------------------------------------------------------------------------------- the model options

# (λ, delay ms, Hz, options): every model option of config.MODEL_AXES at a non-default value, on the quadruped
OPTION_POINTS = [
    (0.0, 17, 1000, dict(active_kd_nms=0.05, spring_one_way=1.0)),
    (0.5, 0, 1000, dict(spring_one_way=1.0, knee_damping_nms=0.0, floor_friction=0.6, floor_restitution=0.5)),
    (0.0, 17, 1000, dict(hip_servo_kp=20.0)),
    (0.3, 10, 100, dict(active_gain=3.0, active_kd_nms=0.02, knee_damping_nms=0.1)),
]


BOUNCY = 1  # OPTION_POINTS[1] (restitution 0.5, friction 0.6) is chaotic at its first bounce: MuJoCo C's own CG and
# Newton solves part by 1.6 mm there, so it checks nothing about precision


@pytest.fixture(scope="module")
def option_config():
    from mjxsweep.robots import robot_config
    return robot_config({"duration_s": 0.6, "hip_servo_kp": [0.0, 20.0], "active_gain": [1.0, 3.0]}, "quadruped")


def option_columns(config):
    from mjxsweep.core.config import MODEL_AXES
    from mjxsweep.core.grid import OPTION_DEFAULTS
    lam, delay, freq, opts = zip(*OPTION_POINTS)
    cols = {k: np.array([o.get(k, OPTION_DEFAULTS[k]) for o in opts]) for k in MODEL_AXES}
    return dict(lam=np.array(lam), delay_ms=np.array(delay), freq_hz=np.array(freq), duty=1.0,
                drop_height_m=1.0, **cols)


def c_option_heights(config, lam, delay_ms, freq, opts, converged=False):
    """MuJoCo C with the options set by hand on the MjModel (not through the engine's option code)."""
    m = QUAD.load(timestep_s=config.timestep_s)
    if converged:  # the native backend's solver
        m.opt.solver, m.opt.iterations, m.opt.ls_iterations, m.opt.tolerance = mujoco.mjtSolver.mjSOL_NEWTON, 100, 50, 1e-8
    lay = QUAD.layout(m)
    if "knee_damping_nms" in opts:
        m.dof_damping[list(lay.knee_dof)] = opts["knee_damping_nms"]
    if "floor_friction" in opts:
        m.pair_friction[:, :2] = opts["floor_friction"]  # every pair of the quadruped touches the floor
    if "floor_restitution" in opts:
        e = opts["floor_restitution"]
        m.pair_solref[:, 1] = -math.log(e) / math.sqrt(math.pi ** 2 + math.log(e) ** 2)
    kp = opts.get("hip_servo_kp", 0.0)
    if kp:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EQUALITY
    out = plain_rollout(QUAD, m, lam=lam, k_total=config.k_total[0], q_ref=math.radians(config.knee_rest_deg),
                        torque_limit=config.torque_limit_nm, drop_height_m=1.0, n_steps=config.n_steps,
                        active_gain=opts.get("active_gain", 1.0), active_kd=opts.get("active_kd_nms", 0.0),
                        one_way=bool(opts.get("spring_one_way", 0.0)), hip_kp=kp, hip_kd=config.hip_servo_kd_nms,
                        hip_limit=config.torque_limit_nm, **steps(config, delay_ms, freq, 1.0))
    return out["heights"]


@pytest.mark.parametrize("backend", [pytest.param("mjx", marks=pytest.mark.slow), "native"])
def test_model_options_match_hand_set_mujoco_c(option_config, backend):
    heights = simulate_points(option_config, backend=backend, **option_columns(option_config))
    short = int(0.3 / option_config.timestep_s)
    for i, (lam, delay, freq, opts) in enumerate(OPTION_POINTS):
        ref = c_option_heights(option_config, lam, delay, freq, opts, converged=backend == "native")
        err_short = np.max(np.abs(heights[i, :short] - ref[:short]))
        err = np.max(np.abs(heights[i] - ref))
        # native: the same float64 MuJoCo C steps (heights stored in float32); MJX: float32 against float64
        short_tol, long_tol = (1e-6, 1e-6) if backend == "native" else (TOL_QUAD_SHORT_M, TOL_QUAD_LONG_M)
        assert err_short < short_tol, f"{backend} {opts}: max |Δh| over 0.3 s = {err_short * 1e3:.4f} mm"
        if backend == "mjx" and i == BOUNCY:  # chaotic from its first bounce on (~0.46 s): float32 round-off, which
            continue  # differs by CPU instruction set, grows to 3.8-5.4 mm there (SSE4_2, AVX, AVX2); see BOUNCY
        assert err < long_tol, f"{backend} {opts}: max |Δh| over 0.6 s = {err * 1e3:.4f} mm"


def test_model_options_change_the_landing(option_config):
    """Each option does something: a point with it differs from the same point without it."""
    cols = option_columns(option_config)
    base = {k: v for k, v in cols.items() if k in ("lam", "delay_ms", "freq_hz", "duty", "drop_height_m")}
    heights = simulate_points(option_config, backend="native", **cols)
    plain = simulate_points(option_config, backend="native", **base)
    for i, (_, _, _, opts) in enumerate(OPTION_POINTS):
        assert np.max(np.abs(heights[i] - plain[i])) > 1e-4, f"{opts} changed nothing"


# ------------------------------------------------------------------------------------------------ float64 MJX

TOL_X64_M = 1e-6  # MJX float64 vs MuJoCo C float64 on the MJCF's own solver, 0.6 s (measured ≤ 0.00005 mm; float32
# MJX: 0.009-0.023 mm at the same points)


@pytest.mark.slow
def test_mjx_in_float64_is_mujoco_c_on_the_same_solver(option_config):
    """Under jax_enable_x64 MJX's physics runs in float64 (the controller and metric stages stay float32): the
    check that settled which simulator was right about the hip servos (docs/quadruped_identification.md). Runs
    itself in a subprocess with JAX_ENABLE_X64=1, where it compares the option points' heights with MuJoCo C on the
    MJCF's CG solver: within 1 µm, where float32 MJX is 9-23 µm off."""
    import jax
    if not jax.config.jax_enable_x64:
        import os
        import subprocess
        import sys
        env = os.environ | {"JAX_ENABLE_X64": "1", "JAX_PLATFORMS": "cpu"}
        run = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", "-m", "slow",
                              f"{__file__}::test_mjx_in_float64_is_mujoco_c_on_the_same_solver"],
                             env=env, capture_output=True, text=True, cwd=os.path.dirname(__file__), timeout=900)
        assert run.returncode == 0 and "1 passed" in run.stdout, run.stdout[-3000:] + run.stderr[-2000:]
        return
    heights = simulate_points(option_config, backend="mjx", **option_columns(option_config))
    assert heights.dtype == np.float32  # the outputs keep their type
    errs = [np.max(np.abs(heights[i] - c_option_heights(option_config, lam, delay, freq, opts)))
            for i, (lam, delay, freq, opts) in enumerate(OPTION_POINTS) if i != BOUNCY]
    assert max(errs) < TOL_X64_M, f"max |Δh| over 0.6 s per point (mm): {np.round(np.array(errs) * 1e3, 6)}"
