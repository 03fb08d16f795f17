"""The PyBullet backend (the paper's engine) against MuJoCo C on the same models: built from the same MJCF, the same
controller and metrics, tiny grids. Skipped, with the reason, where the optional `bench` extra is not installed."""

import os
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("pybullet", reason="the PyBullet backend needs the optional bench extra: pip install -e '.[bench]'")

from mjxsweep.core.config import ConfigError, make_config
from mjxsweep.engine import SaveAt, run, select
from mjxsweep.robots import get_robot, robot_config

G = 9.81


def heights(cfg, backend, **save):
    res = run(cfg, backend=backend, progress=False, dedupe=False, save=SaveAt(outputs=True, **save))
    return res, np.asarray(res.outputs.heights, np.float64)


@pytest.mark.parametrize("robot", ["leg", "quadruped"])
def test_free_fall_is_the_same_in_both_engines_until_touchdown(robot):
    """Gravity, time step and release state: before any contact both engines follow h0 − g t²/2 (semi-implicit
    Euler: h_j = h0 − g dt² j(j+1)/2)."""
    over = dict(lam=[0.5], delay_ms=[0], freq_hz=[1000], duty=[1.0], duration_s=0.12, drop_height_m=[1.2], final_window_s=0.05)
    cfg = make_config(over) if robot == "leg" else robot_config(over, "quadruped")
    _, hb = heights(cfg, "pybullet")
    _, hn = heights(cfg, "native")
    j = np.arange(1, hb.shape[1] + 1)
    analytic = 1.2 - G * 1e-3 ** 2 * j * (j + 1) / 2
    np.testing.assert_allclose(hn[0], analytic, atol=1e-6)
    np.testing.assert_allclose(hb[0], analytic, atol=1e-6)


def test_the_hip_follows_the_knee_and_the_landing_is_mujocos_within_millimetres():
    """The gear constraint keeps hip = −knee/2; the λ = 1 leg stands within a few mm of MuJoCo C's height (rigid
    against soft contact) and both verdicts hold far from the thresholds."""
    cfg = make_config(dict(lam=[0.0, 1.0], delay_ms=[0, 60], freq_hz=[1000], duty=[1.0], duration_s=1.5))
    res, _ = heights(cfg, "pybullet", snapshot_steps=(200, 1500))
    q = np.asarray(res.outputs.snapshots)  # (rows, 2, nq): rail, hip, knee
    np.testing.assert_allclose(q[:, :, 1], -0.5 * q[:, :, 2], atol=2e-3)
    native, _ = heights(cfg, "native")
    v_b, v_n = np.asarray(res["viable"]).ravel(), np.asarray(native["viable"]).ravel()
    lam, delay = np.repeat([0.0, 1.0], 2), np.tile([0, 60], 2)
    assert v_b[lam == 1].all() and v_n[lam == 1].all()  # the passive leg lands in both
    assert not v_b[(lam == 0) & (delay == 60)].any() and not v_n[(lam == 0) & (delay == 60)].any()
    final_b, final_n = np.asarray(res["final_height_m"]).ravel(), np.asarray(native["final_height_m"]).ravel()
    assert np.abs(final_b[lam == 1] - final_n[lam == 1]).max() < 5e-3


def test_a_rows_landing_does_not_depend_on_its_world_mates_beyond_rounding():
    """Rows run in worlds of WORLD_SIZE robots each: one row alone and the same row among 40 others (two worlds).
    Bullet's solver rounds differently in a larger world (≈ 1e-14 m), and the delayed loop amplifies that after
    the impact (to ≈ 5e-5 m by 0.4 s, measured); the heights agree bit for bit in float32 through the first 0.2 s,
    and the verdicts and final heights agree."""
    from mjxsweep.engine.pybullet_backend import WORLD_SIZE

    lam = np.linspace(0.0, 1.0, 41)
    over = dict(delay_ms=[30], freq_hz=[100], duty=[0.5], duration_s=0.6)
    cfg = make_config(dict(lam=lam.tolist(), **over))
    assert lam.size > WORLD_SIZE
    res, many = heights(cfg, "pybullet")  # row 0: the λ = 1 reference of the relative band
    for i in (20, 35):
        alone_res, alone = heights(make_config(dict(lam=[lam[i]], **over)), "pybullet")
        np.testing.assert_array_equal(alone[-1, :200], many[i + 1, :200])
        assert np.asarray(alone_res["viable"]).item() == np.asarray(res["viable"]).ravel()[i]
        assert abs(np.asarray(alone_res["final_height_m"]).item() - np.asarray(res["final_height_m"]).ravel()[i]) < 1e-3


def test_the_quadruped_is_built_from_its_mjcf():
    """Masses (2.0 kg in all), joint count and the gear per leg of the PyBullet quadruped."""
    import pybullet as pb

    from mjxsweep.engine.pybullet_backend import add_gears, body_from_mjcf, new_world

    robot = get_robot("quadruped")
    m = robot.load()
    c = pb.connect(pb.DIRECT)
    try:
        new_world(pb, c, m)
        body, bmap = body_from_mjcf(pb, c, m, robot.layout(m))
        add_gears(pb, c, body, bmap)
        n = pb.getNumJoints(body, physicsClientId=c)
        mass = sum(pb.getDynamicsInfo(body, j, physicsClientId=c)[0] for j in range(-1, n))
        assert mass == pytest.approx(2.0, abs=1e-9)
        assert len(bmap.knee_joints) == len(bmap.hip_joints) == len(bmap.gears) == 4
        assert all(ratio == pytest.approx(0.5) for _, _, ratio in bmap.gears)
        assert bmap.free_qpos == 0 and len(bmap.joints) == 8
    finally:
        pb.disconnect(physicsClientId=c)


def test_model_options_reach_pybullet():
    """Knee damping, floor friction and restitution, and hip servos (the gear off) each change the landing."""
    base = dict(lam=[0.3], delay_ms=[20], freq_hz=[1000], duty=[1.0], duration_s=0.8, drop_height_m=[0.7])
    ref = heights(robot_config(base, "quadruped"), "pybullet")[1][0]
    for option, value in (("knee_damping_nms", 0.2), ("floor_restitution", 0.5), ("hip_servo_kp", 10.0),
                          ("floor_friction", 0.05)):
        h = heights(robot_config({**base, option: [value]}, "quadruped"), "pybullet")[1][0]
        assert np.abs(h - ref).max() > 1e-4, option


def test_pybullet_is_a_cpu_backend_named_with_its_version():
    m = select("cpu", "pybullet")
    assert m.backend == "pybullet" and m.simulator.startswith("PyBullet 3.") and m.simulator.endswith("(float64)")


def test_without_pybullet_the_backend_is_one_line_naming_the_extra(tmp_path):
    """A Python where `import pybullet` fails (the extra not installed): one ConfigError line, no traceback."""
    code = ("import sys; sys.modules['pybullet'] = None\n"
            "from mjxsweep.cli.entry import main\n"
            "sys.argv = ['mjxsweep', 'sweep', '--backend', 'pybullet', '--lam', '0', '--delay-ms', '0', '--freq-hz', "
            "'1000', '--duty', '1', '--duration', '0.5', '--out', sys.argv[1], '--quiet']\n"
            "sys.exit(main())")
    proc = subprocess.run([sys.executable, "-c", code, str(tmp_path / "x.h5")], capture_output=True, text=True, check=False,
                          env={**os.environ, "JAX_PLATFORMS": "cpu"}, timeout=120)
    assert proc.returncode == 2, proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1 and "bench extra" in lines[0] and "Traceback" not in proc.stderr
    assert not (tmp_path / "x.h5").exists()
    with pytest.raises(ConfigError, match="runs on the CPU"):
        from mjxsweep.engine.backends import resolve_backend

        class Gpu:
            platform = "gpu"
        resolve_backend("pybullet", Gpu())


def test_the_model_spreads_reach_pybullet_with_the_draws_of_mujoco_c():
    """Each drop's mass, K_total, q_d and damping spread changes PyBullet's landing; sample by sample the passive
    leg stands where MuJoCo C's does with the same draws (within the rigid-against-soft contact's few mm)."""
    base = dict(lam=[1.0], delay_ms=[0], freq_hz=[1000], duty=[1.0], duration_s=1.2)
    spreads = dict(mass_spread=0.3, k_total_spread=0.3, knee_rest_spread=0.3, damping_spread=0.3, samples=3, seed=5)
    ref = heights(make_config(base), "pybullet")[1][0]
    res, h = heights(make_config({**base, **spreads}), "pybullet")
    native, _ = heights(make_config({**base, **spreads}), "native")
    assert all(np.abs(row - ref).max() > 1e-3 for row in h[res.n_references:])  # the nominal references first
    final_b, final_n = np.asarray(res["final_height_m"]).ravel(), np.asarray(native["final_height_m"]).ravel()
    assert np.abs(final_b - final_n).max() < 5e-3
    assert np.ptp(final_n) > 2e-3  # the samples differ by more than the engines do
