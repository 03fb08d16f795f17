"""The public API (docs/api.md): the config by concern, the machine, the estimate, SaveAt, the typed SweepResult,
a file run, and a stored batch. Tiny grids on MuJoCo C, so each test takes about a second."""

from __future__ import annotations

import numpy as np
import pytest

import mjxsweep
from mjxsweep import ConfigError, SaveAt
from mjxsweep.storage import BatchStore

TINY = {"lam": [0.0, 1.0], "delay_ms": [0.0, 30.0], "freq_hz": [100.0, 1000.0], "duty": [1.0], "duration_s": 0.8,
        "max_settling_s": 0.6, "final_window_s": 0.1}


@pytest.fixture(scope="module")
def cfg():
    return mjxsweep.make_config(TINY)


@pytest.fixture(scope="module")
def native():
    return mjxsweep.select(device="cpu", backend="native")


@pytest.fixture(scope="module")
def res(cfg, native):
    return mjxsweep.run(cfg, machine=native, progress=False)


def test_the_config_reads_by_concern_and_flat(cfg):
    assert cfg.grid.lam == cfg.lam == (0.0, 1.0)
    assert cfg.settings.duration_s == cfg.duration_s == 0.8
    assert cfg.verdict.max_settling_s == 0.6 and cfg.execution.chunk == cfg.chunk == 0
    decisive = cfg.to_dict(execution=False)
    assert "chunk" not in decisive and "max_configs" not in decisive and decisive["lam"] == [0.0, 1.0]
    assert mjxsweep.make_config(cfg.to_dict()) == cfg  # flat keys round-trip
    assert cfg.replace(chunk=64).chunk == 64 and cfg.replace(chunk=64).grid == cfg.grid


def test_a_robot_owns_its_thresholds():
    quad = mjxsweep.robot_config({"max_final_tilt_deg": 5.0}, "quadruped")
    assert quad.max_final_tilt_deg == 5.0 and quad.thresholds["knee_limit_margin_deg"] == 2.0
    with pytest.raises(ConfigError, match=r"max_final_tilt_deg: 500.0 is out of range; allowed: 0 \.\. 180"):
        mjxsweep.robot_config({"max_final_tilt_deg": 500.0}, "quadruped")
    leg = mjxsweep.make_config({"max_final_tilt_deg": 10.0})  # a key older leg files store: accepted, no effect
    assert leg.thresholds == {} and "max_final_tilt_deg" not in leg.to_dict()
    with pytest.raises(ConfigError, match="max_final_tilt: unknown key; did you mean 'max_final_tilt_deg'"):
        mjxsweep.robot_config({"max_final_tilt": 5.0}, "quadruped")


def test_select_and_saveat_refuse_bad_values_naming_the_field():
    with pytest.raises(ConfigError, match="backend: 'fast' is not one of mjx, native, pybullet, auto"):
        mjxsweep.select(backend="fast")
    with pytest.raises(ConfigError, match="n_devices: 9 is out of range"):
        mjxsweep.select(device="cpu", n_devices=9)
    with pytest.raises(ConfigError, match="stride"):
        SaveAt(stride=0)
    with pytest.raises(ConfigError, match="outputs=True"):
        SaveAt(record=("pitch_deg",))
    assert mjxsweep.select(device="cpu").backend == "native"  # auto on a CPU


def test_the_estimate_is_the_plan_the_run_follows(cfg, native, res):
    est = mjxsweep.estimate(cfg, native)
    assert est.n_configs == cfg.n_configs == 8
    assert est.n_references == 1 and est.n_runs < cfg.n_configs  # λ = 1 rows are one simulation
    assert est.n_simulations == res.timings["n_simulated"] and est.simulation_s > 0


def test_the_result_is_typed_and_labelled(cfg, res):
    assert res.dims == ("lam", "delay_s", "freq_hz", "duty") and res.shape == (2, 2, 2, 1)
    assert res["viable"].shape == res.shape and res["viable"].dtype == bool
    np.testing.assert_allclose(res.coords["delay_s"], [0.0, 0.03])
    assert res.units["delay_s"] == "s" and res.band_m.shape == (8,) and (res.band_m > 0).all()
    p = res.provenance
    assert p.robot == "leg" and p.backend == "native" and p.simulator == "MuJoCo C (float64)"
    assert p.versions["mujoco"] and len(p.config_digest) == 16 and res.reference["final_height_m"] > 0.3
    assert res["viable"][1].all()  # λ = 1 lands whatever the controller does
    ds = res.to_xarray()
    assert ds["settling_time_s"].dims == res.dims and ds["settling_time_s"].attrs["units"] == "s"
    assert ds["delay_s"].attrs["units"] == "s" and ds.attrs["backend"] == "native"


def test_points_and_saved_outputs(cfg, native):
    grid = mjxsweep.points(cfg, lam=[0.5, 1.0], delay_ms=[20.0, 0.0], freq_hz=[1000.0, 1000.0], duty=1.0,
                           drop_height_m=0.425, k_total=cfg.k_total[0])
    res = mjxsweep.run(cfg, grid=grid, machine=native, save=SaveAt(trajectories=[0], outputs=True),
                       progress=False, dedupe=False)
    assert res.dims == ("point",) and res.shape == (2,) and res.n_references == 1
    np.testing.assert_allclose(res.point_values["delay_s"], [0.02, 0.0])
    assert res.outputs.heights.shape == (3, cfg.n_steps)  # the reference row first
    assert sorted(res.trajectories) == [0] and res.trajectories[0].size == cfg.n_steps // 10


def test_a_file_run_gives_the_same_metrics_as_a_run_in_memory(cfg, native, res, tmp_path):
    out = mjxsweep.run_to_file(cfg, tmp_path / "x.h5", machine=native, progress=False)
    assert out.path == str(tmp_path / "x.h5") and out.dims == res.dims
    for k, v in res.metrics.items():
        np.testing.assert_array_equal(out.metrics[k], v, err_msg=k)
    data = mjxsweep.read_results(out.path)
    np.testing.assert_array_equal(data["metrics"]["viable"].reshape(-1), res.metrics["viable"])


def test_a_stored_batch_is_found_again_not_recomputed(cfg, native, tmp_path):
    grid = mjxsweep.points(cfg, lam=[0.0, 1.0], delay_ms=[0.0, 0.0], freq_hz=[1000.0, 1000.0], duty=1.0,
                           drop_height_m=0.425, k_total=cfg.k_total[0])
    store, calls = BatchStore(tmp_path), []

    def reduce(r):
        calls.append(1)
        return {"viable": np.asarray(r.metrics["viable"])}

    first, reused = mjxsweep.engine.run_stored(store, "round-0", cfg, grid, reduce, machine=native)
    again, reused_again = mjxsweep.engine.run_stored(store, "round-0", cfg, grid, reduce, machine=native)
    assert (reused, reused_again, len(calls)) == (False, True, 1)
    np.testing.assert_array_equal(first["viable"], again["viable"])
    other, reused_other = mjxsweep.engine.run_stored(store, "round-0", cfg.replace(duration_s=0.7), grid, reduce,
                                                     machine=native)
    assert not reused_other and len(calls) == 2  # another config is another key


def test_a_resume_after_the_model_file_was_edited_is_refused(tmp_path, native):
    """The partial remembers the MJCF's content, not its path: an edited model is another model."""
    from mjxsweep.robots import model_path
    from mjxsweep.storage import StorageError

    xml = tmp_path / "leg.xml"
    xml.write_text(model_path("leg.xml").read_text())
    cfg = mjxsweep.make_config({**TINY, "model": str(xml), "chunk": 2})

    class Stop(Exception):
        pass

    with pytest.raises(Stop):  # stopped after its first stored chunk, as a signal would
        mjxsweep.run_to_file(cfg, tmp_path / "x.h5", machine=native, progress=False, stop_requested=Stop)
    xml.write_text(xml.read_text().replace('damping="0.05"', 'damping="0.06"', 1))
    with pytest.raises(StorageError, match=r"model \(the MJCF's content changed\)"):
        mjxsweep.run_to_file(cfg, tmp_path / "x.h5", machine=native, progress=False, resume=True)


def test_the_robots_thresholds_are_keys_of_a_measured_drop_too():
    from mjxsweep.studies import compare

    assert {"max_final_tilt_deg", "knee_limit_margin_deg", "base_contact_clearance_m"} <= set(compare.COMMON_KEYS)
    compare._check_key("max_final_tilt_deg", "")  # accepted, as before the robots owned them
    with pytest.raises(ConfigError, match="unknown key"):
        compare._check_key("max_final_tilt", "")
