"""Every registered robot, and a test robot defined here (a two-legged hopper: one module's worth of code plus
tests/models/biped.xml, nothing else), through the same path: build, release, a short rollout, a tiny sweep
written to a file and read back."""

import dataclasses
import json
from pathlib import Path

import h5py
import mujoco
import numpy as np
import pytest

from mjxsweep.robots import ROBOTS, Layout, Robot, robot_config
from mjxsweep.robots.base import find, knee_chain
from mjxsweep.storage.results import read_results
from mjxsweep.engine import run_sweep, sweep_to_file

NEEDS = "the biped needs a slide joint 'rail', hinges 'L_hip', 'L_knee', 'R_hip', 'R_knee', geoms 'L_foot', 'R_foot'"


@dataclasses.dataclass(frozen=True)
class Biped(Robot):
    name = "biped"
    xml = str(Path(__file__).parent / "models" / "biped.xml")
    defaults = {"drop_height_m": (0.35,), "knee_rest_deg": 25.0}

    def layout(self, mj_model: mujoco.MjModel) -> Layout:
        J, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM
        rail = find(mj_model, J, "rail", NEEDS)
        legs = ("L", "R")
        return Layout(height_qpos=int(mj_model.jnt_qposadr[rail]), height_dof=int(mj_model.jnt_dofadr[rail]),
                      **knee_chain(mj_model, [find(mj_model, J, f"{s}_hip", NEEDS) for s in legs],
                                   [find(mj_model, J, f"{s}_knee", NEEDS) for s in legs],
                                   [find(mj_model, G, f"{s}_foot", NEEDS) for s in legs]))


ALL = [*ROBOTS.values(), Biped()]
KNEES = {"leg": 1, "quadruped": 4, "biped": 2}
TINY = {"lam": [0.0, 1.0], "delay_ms": [0.0, 20.0], "freq_hz": [100.0, 1000.0], "duty": [1.0], "duration_s": 0.6,
        "final_window_s": 0.1}


@pytest.mark.parametrize("robot", ALL, ids=lambda r: r.name)
def test_build_and_release(robot):
    config = robot_config(TINY, robot)
    m = robot.load(timestep_s=config.timestep_s)
    lay = robot.layout(m)
    assert lay.n_knees == KNEES[robot.name] and len(lay.hip_qpos) == lay.n_knees
    d = mujoco.MjData(m)
    q = np.radians(config.knee_rest_deg)
    d.qpos[:] = robot.release_qpos(m, lay, config.drop_height_m[0], q)
    mujoco.mj_forward(m, d)
    assert d.qpos[lay.height_qpos] == config.drop_height_m[0]
    np.testing.assert_allclose(d.qpos[list(lay.hip_qpos)], -0.5 * d.qpos[list(lay.knee_qpos)])
    feet = [g for g in lay.contact_geoms if "foot" in g]
    z = [d.geom_xpos[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)][2] for g in feet]
    assert min(z) > lay.foot_radius_m  # the feet start above the floor
    assert config.drop_height_m[0] > lay.standing_height(q)


@pytest.mark.parametrize("robot", ALL, ids=lambda r: r.name)
def test_tiny_sweep_is_written_and_read_back(robot, tmp_path):
    config = robot_config(TINY, robot)
    out = tmp_path / f"{robot.name}.h5"
    res = sweep_to_file(config, out, robot=robot, backend="native", progress=False)
    data = read_results(out)
    assert data["attrs"]["robot"] == robot.name and data["config"]["robot"] == robot.name
    assert data["metrics"]["viable"].shape == (2, 2, 2, 1) == config.grid_shape
    assert set(data["axes"]) == {"lam", "delay_s", "freq_hz", "duty"}
    extras = {t.metric for t in robot.tracked} | {r.metric for r in robot.failure_rules}
    assert extras <= set(data["metrics"])
    status = data["metrics"]["status"]
    assert set(np.unique(status)) <= set(map(int, json.loads(h5py.File(out)["status"].attrs["codes"])))
    np.testing.assert_array_equal(data["metrics"]["viable"], status == 0)
    # λ = 1 ignores the controller; the λ = 1 reference of the relative band exists unless the band is absolute
    final = data["metrics"]["final_height_m"]
    np.testing.assert_array_equal(final[1], np.broadcast_to(final[1, 0, 0], final[1].shape))
    assert ("reference" in data) == (config.settle_band_m == 0)
    assert res["timings"]["n_simulated"] == 5 + (config.settle_band_m == 0)  # 4 at λ = 0, 1 at λ = 1


@pytest.mark.slow
def test_the_test_robot_on_mjx_matches_mujoco_c():
    robot = Biped()
    config = robot_config(TINY, robot)
    mjx = run_sweep(config, robot=robot, backend="mjx", progress=False, dedupe=False, keep_outputs=True)
    native = run_sweep(config, robot=robot, backend="native", progress=False, dedupe=False, keep_outputs=True)
    assert np.abs(mjx.outputs.heights - native.outputs.heights).max() < 1e-4  # m: float32 capped vs converged
    np.testing.assert_array_equal(mjx.metrics["status"], native.metrics["status"])


def test_a_swept_drop_height_is_a_grid_dimension_with_a_reference_each(tmp_path):
    config = robot_config({**TINY, "lam": [0.5, 1.0], "drop_height_m": [0.35, 0.45]}, Biped())
    assert config.dims[0] == "drop_height_m" and config.grid_shape == (2, 2, 2, 2, 1)
    out = tmp_path / "b.h5"
    sweep_to_file(config, out, robot=Biped(), backend="native", progress=False)
    data = read_results(out)
    assert data["axes"]["drop_height_m"].tolist() == [0.35, 0.45]
    ref = data["reference"]["all"]
    assert ref["metrics"]["drop_height_m"].tolist() == [0.35, 0.45] and ref["heights"].shape[0] == 2
    low = data["metrics"]["min_height_m"]
    assert np.all(low[1] < low[0])  # dropped from higher, lands deeper
    final = data["metrics"]["final_height_m"]  # λ = 1 ignores the controller: one run per drop height (dedupe)
    np.testing.assert_array_equal(final[:, 1], np.broadcast_to(final[:, 1, :1, :1], final[:, 1].shape))
