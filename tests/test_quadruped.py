"""The quadruped: model, MJX against MuJoCo C, a passive landing, the case file's validation, the sweep, rendering.

One MJX compile serves the physics tests (`run_cases` end to end on three configurations, 1.5 s); the sweep
test compiles a second, smaller program. About 40–60 s on 2 CPU cores.
"""

import dataclasses
import json
import tomllib
from pathlib import Path

import mujoco
import numpy as np
import pytest

from mjxsweep.config import ConfigError
from mjxsweep.quadruped_cases import default_cases_path, load_cases, parse_cases
from mjxsweep.quadruped_model import load_quadruped, native_case, native_verdict, quad_layout, standing_knee_deg

# MJX (float32) vs MuJoCo C (float64), same model and solver settings, base height:
TOL_SHORT_M = 5e-5  # over the first 0.3 s (fall and first impact; measured ≤ 0.0005 mm)
TOL_LONG_M = 1e-3  # over 1.5 s (measured ≤ 0.48 mm: the delayed hybrid point's rebound amplifies float32 round-off)
TOL_PITCH_DEG = 0.5  # over 1.5 s (measured ≤ 0.13°)
STANDING_KNEE_DEG = 30.20  # the calibration target: the λ = 1 single leg's standing knee flexion

# (case-like rows) λ = 1 passive; the same stiffness as an undelayed 1 kHz motor; a delayed, duty-cycled hybrid
POINTS = [dict(case=101, k_total=1.6717, lam=1.0, freq_hz=1000.0, delay_ms=0.0, drop_height_m=0.4, duty=1.0),
          dict(case=102, k_total=1.6717, lam=0.0, freq_hz=1000.0, delay_ms=0.0, drop_height_m=0.4, duty=1.0),
          dict(case=103, k_total=2.5076, lam=0.5, freq_hz=250.0, delay_ms=12.0, drop_height_m=0.55, duty=0.5)]


def _toml(tables: dict) -> str:
    """A small TOML writer for the case-file layout: [settings], [criteria] and [[case]] tables of scalars/lists."""
    val = lambda v: ("true" if v else "false") if isinstance(v, bool) else (
        "[" + ", ".join(map(repr, v)) + "]" if isinstance(v, (list, tuple)) else repr(v))
    out = []
    for name in ("settings", "criteria"):
        out += [f"[{name}]"] + [f"{k} = {val(v)}" for k, v in tables[name].items()] + [""]
    for case in tables["case"]:
        out += ["[[case]]"] + [f"{k} = {val(v)}" for k, v in case.items()] + [""]
    return "\n".join(out)


@pytest.fixture(scope="module")
def cases_path(tmp_path_factory):
    base = load_cases()
    settings = dataclasses.asdict(dataclasses.replace(base.settings, duration_s=1.5, snapshot_s=(0.0, 1.5)))
    settings.pop("model")
    criteria = dataclasses.asdict(dataclasses.replace(base.criteria, max_settling_s=1.0, final_window_s=0.3))
    path = tmp_path_factory.mktemp("cases") / "cases.toml"
    path.write_text(_toml({"settings": settings, "criteria": criteria, "case": POINTS}))
    return path


@pytest.fixture(scope="module")
def case_file(cases_path):
    return load_cases(cases_path)


@pytest.fixture(scope="module")
def run(cases_path):
    """run_cases end to end (one MJX batch, HDF5, figures, snapshot images) on the three test points, 1.5 s."""
    from mjxsweep.quadruped import run_cases

    return run_cases(cases_path, out_path=cases_path.parent / "out" / "quadruped_cases.h5", images=True)


@pytest.fixture(scope="module")
def mjx_run(run):
    """The results as stored in the file (so the tests also read back the storage)."""
    from mjxsweep.quadruped import QUAD_METRICS, read_cases_file

    f = read_cases_file(run["path"])
    d = f["data"]
    return {"metrics": {k: d[k] for k in QUAD_METRICS}, "base_height_m": d["base_height_m"], "pitch_deg": d["pitch_deg"],
            "snapshot_qpos": d["snapshot_qpos"], "file": f}


@pytest.fixture(scope="module")
def c_runs(case_file):
    m = load_quadruped()
    lay = quad_layout(m)
    return [native_case(m, c, case_file.settings, lay) for c in case_file.cases]


def test_model_loads_and_totals_two_kilograms():
    m = load_quadruped()
    lay = quad_layout(m)
    assert m.body_mass.sum() == pytest.approx(2.0, abs=1e-9)
    base = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "base")
    assert m.body_mass[base] == pytest.approx(2.0 - 4 * (0.1485 + 0.0307 + 0.0069), abs=1e-9)
    # the base inertia is Solo-8's scaled by the same factor as its mass
    np.testing.assert_allclose(m.body_inertia[base], np.array([0.00579, 0.01938, 0.02476]) * 1.2556 / 1.433, rtol=1e-3)
    assert m.opt.timestep == 0.001 and m.nv == 6 + 8
    assert lay.segment_length_m == pytest.approx(0.16) and lay.knee_range_rad == (0.0, 2.6)
    # MJX contact: explicit pairs only (four feet and the base against the floor)
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    assert m.npair == 5 and np.all(m.pair_dim == 3)
    assert m.neq == 4


def test_mjx_matches_mujoco_c(mjx_run, c_runs):
    for i, ref in enumerate(c_runs):
        dh = np.abs(mjx_run["base_height_m"][i] - ref["heights"])
        dp = np.max(np.abs(mjx_run["pitch_deg"][i] - ref["pitch_deg"]))
        assert dh[:300].max() < TOL_SHORT_M, f"{POINTS[i]}: max |Δh| = {dh[:300].max() * 1e3:.4f} mm over 0.3 s"
        assert dh.max() < TOL_LONG_M, f"{POINTS[i]}: max |Δh| = {dh.max() * 1e3:.3f} mm over 1.5 s"
        assert dp < TOL_PITCH_DEG, f"{POINTS[i]}: max |Δpitch| = {dp:.3f} deg over 1.5 s"
    # the qpos snapshot at the end equals the state MuJoCo C reaches (base position and knees)
    m = load_quadruped()
    lay = quad_layout(m)
    for i, ref in enumerate(c_runs):
        np.testing.assert_allclose(mjx_run["snapshot_qpos"][i, -1, list(lay.knee_qpos)], ref["knee_rad"][-1], atol=2e-3)


def test_mjx_verdicts_match_numpy_verdicts_on_c(case_file, mjx_run, c_runs):
    from mjxsweep.quadruped import QUAD_STATUS_TABLE

    lay = quad_layout(load_quadruped())
    for i, ref in enumerate(c_runs):
        v = native_verdict(ref, case_file.criteria, lay, case_file.settings.timestep_s)
        assert QUAD_STATUS_TABLE[int(mjx_run["metrics"]["status"][i])] == v["status"]
        assert mjx_run["metrics"]["final_height_m"][i] == pytest.approx(v["final_height_m"], abs=2e-4)
        assert mjx_run["metrics"]["peak_knee_deg"][i] == pytest.approx(v["peak_knee_deg"], abs=0.05)


def test_passive_robot_dropped_low_stands(mjx_run):
    m = {k: v[0] for k, v in mjx_run["metrics"].items()}
    assert m["viable"] and m["status"] == 0
    assert 0.31 < m["final_height_m"] < 0.33  # standing: 0.32 m cos(30.2°/2) + 0.012 m = 0.321 m
    assert m["final_tilt_deg"] < 1.0 and not m["base_floor_contact"] and not m["knee_at_limit"]
    assert m["final_knee_deg"] == pytest.approx(STANDING_KNEE_DEG, abs=1.0)
    assert m["peak_motor_torque_nm"] == 0.0  # λ = 1: the motor never acts


def test_undelayed_motor_is_the_passive_spring(mjx_run):
    # same total stiffness, no delay, 1 kHz, torque below the bound: the same physics step by step
    np.testing.assert_allclose(mjx_run["base_height_m"][1], mjx_run["base_height_m"][0], atol=1e-6)
    assert mjx_run["metrics"]["peak_motor_torque_nm"][1] > 0.1


def test_hybrid_point_uses_its_motor_windows(mjx_run):
    m = {k: v[2] for k, v in mjx_run["metrics"].items()}
    assert m["peak_motor_torque_nm"] > 0.1 and m["motor_energy_j"] > 0.0
    assert m["viable"]


def test_cases_file_figures_and_images(run, mjx_run):
    import xarray as xr

    f = mjx_run["file"]
    assert f["data"]["case"].tolist() == [101, 102, 103]
    assert f["data"]["paper_success"].tolist() == [-1, -1, -1]  # not reported in this case file
    assert f["data"]["delay_s"].tolist() == pytest.approx([0.0, 0.0, 0.012])
    assert f["attrs"]["format"] == "mjxsweep.quadruped_cases/1" and "mujoco" in f["attrs"]["versions"]
    assert json.loads(f["attrs"]["timings"])["compile_s"] > 0 and f["config"]["criteria"]["final_window_s"] == 0.3
    with xr.open_dataset(run["path"], engine="h5netcdf") as ds:
        assert ds["final_height_m"].dims == ("case",) and ds["base_height_m"].dims == ("case", "time_s")
        assert ds["final_height_m"].attrs["units"] == "m"
    assert [Path(p).name for p in run["figures"]] == [f"quadruped_case{n}.png" for n in (101, 102, 103)]
    assert all(Path(p).stat().st_size > 10_000 for p in run["figures"])
    if run["images_note"]:  # no GL backend on this machine: skipped with a one-line reason
        assert run["images"] == [] and "\n" not in run["images_note"]
    else:
        assert [Path(p).name for p in run["images"][:2]] == ["quadruped_case101_t0.png", "quadruped_case101_t1.5.png"]
        assert all(Path(p).is_file() for p in run["images"]) and len(run["images"]) == 6
    assert [r["agrees_with_paper"] for r in run["rows"]] == [None, None, None]


def test_calibrated_rest_angle_gives_the_legs_standing_knee():
    cf = load_cases()
    knee = standing_knee_deg(cf.settings.knee_rest_deg, k_total=cf.cases[0].k_total, duration_s=3.0)
    assert knee == pytest.approx(STANDING_KNEE_DEG, abs=0.05)


# ------------------------------------------------------------------------------------------------ case file


def test_shipped_case_file_has_the_papers_seven_cases():
    cf = load_cases()
    assert [c.case for c in cf.cases] == [1, 2, 3, 4, 5, 6, 7]
    assert [c.paper_success for c in cf.cases] == [True, False, True, False, True, False, True]
    assert [(c.k_total, c.lam, c.freq_hz, c.delay_ms, c.drop_height_m) for c in cf.cases][4] == (2.5076, 0.67, 200, 27, 1.0)
    assert all(c.duty == 1.0 for c in cf.cases)
    assert cf.settings.duration_s == 10.0 and cf.settings.snapshot_s == (0.0, 4.0, 10.0)


def _raw():
    with default_cases_path().open("rb") as fh:
        return tomllib.load(fh)


def _with_case3(**changes):
    raw = _raw()
    raw["case"][2] = raw["case"][2] | changes
    return raw


@pytest.mark.parametrize("raw, expected", [
    (_with_case3(lam=1.5), "case 3: lam: 1.5 is out of range; allowed: 0 <= lam <= 1"),
    (_with_case3(delay_ms=-5), "case 3: delay_ms: -5.0 is out of range; allowed: 0 <= delay_ms"),
    (_with_case3(freq_hz=2000), "case 3: freq_hz: 2000.0 is out of range; allowed: 0 < freq_hz <= 1000 Hz"),
    (_with_case3(duty=25), "case 3: duty: 25.0 is out of range; allowed: 0 < duty <= 1"),
    (_with_case3(k_total=0), "case 3: k_total: 0.0 is out of range"),
    (_with_case3(drop_height_m=0.2), "case 3: drop_height_m: 0.2 is out of range; allowed: 0.325 .. 10 m"),
    (_with_case3(lamda=0.5), "case 3: lamda: unknown key; did you mean 'lam'?"),
    (_with_case3(paper_success="yes"), "case 3: paper_success: expected true or false, got 'yes'"),
    (_with_case3(lam="half"), "case 3: lam: expected a number, got 'half'"),
    (_with_case3(case=2), "case 2: case: the number appears more than once"),
])
def test_case_file_rejects_bad_cases(raw, expected):
    with pytest.raises(ConfigError) as err:
        parse_cases(raw)
    msg = str(err.value)
    assert msg.startswith(expected), msg
    assert "\n" not in msg


def test_case_file_rejects_missing_fields_and_unknown_tables():
    raw = _raw()
    del raw["case"][3]["lam"]
    with pytest.raises(ConfigError, match=r"^case 4: lam: missing"):
        parse_cases(raw)
    raw = _raw()
    raw["critera"] = raw.pop("criteria")
    with pytest.raises(ConfigError, match=r"^case file: critera: unknown key; did you mean 'criteria'\?"):
        parse_cases(raw)
    raw = _raw()
    raw["criteria"]["max_tilt_deg"] = 5
    with pytest.raises(ConfigError, match=r"^criteria: max_tilt_deg: unknown key; did you mean 'max_final_tilt_deg'\?"):
        parse_cases(raw)
    raw = _raw()
    raw["settings"]["duration_s"] = -1
    with pytest.raises(ConfigError, match=r"^settings: duration_s: -1.0 is out of range"):
        parse_cases(raw)


def test_missing_case_file_is_a_config_error(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        load_cases(tmp_path / "nope.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[[case]\n")
    with pytest.raises(ConfigError, match="not valid TOML"):
        load_cases(bad)


# ------------------------------------------------------------------------------------------- sweep, rendering


def test_sweep_returns_grid_shaped_metrics(tmp_path):
    import h5py

    from mjxsweep.quadruped import QUAD_METRICS, sweep_quadruped, write_quadruped_sweep

    axes = {"drop_height_m": [0.4, 0.5], "lam": [1.0, 0.6], "delay_ms": [0.0, 20.0], "freq_hz": [500.0]}
    timings = {}
    res = sweep_quadruped(axes, duration_s=0.6, chunk=4, timings=timings)
    assert set(res) == set(QUAD_METRICS)
    assert res["viable"].shape == (2, 2, 2, 1, 1, 1)
    assert timings["n_chunks"] == 2 and timings["chunk_size"] == 4
    # λ = 1 ignores the controller: the delay axis changes nothing there
    np.testing.assert_array_equal(res["min_height_m"][:, 0, 0], res["min_height_m"][:, 0, 1])
    assert np.all(res["min_height_m"][1] < res["min_height_m"][0])  # higher drop, deeper landing
    # a second grid of the same size: new values, same program (λ, delay, ... are traced)
    again = {}
    other = sweep_quadruped(axes | {"lam": [0.9, 0.3], "delay_ms": [5.0, 10.0], "drop_height_m": [0.45, 0.6]},
                            duration_s=0.6, chunk=4, timings=again)
    assert timings["compiled"] and not again["compiled"]
    assert not np.array_equal(other["min_height_m"], res["min_height_m"])
    path = write_quadruped_sweep(tmp_path / "q.h5", axes, res, duration_s=0.6, attrs={"timings": timings})
    with h5py.File(path, "r") as fh:
        assert fh["viable"].shape == (2, 2, 2, 1, 1, 1)
        assert fh["delay_s"][...].tolist() == [0.0, 0.02] and fh["delay_s"].attrs["units"] == "s"
        assert fh["viable"].dims[2][0].name == "/delay_s"
    assert not (tmp_path / "q.h5.tmp").exists()


def test_sweep_axes_are_validated():
    from mjxsweep.quadruped import sweep_quadruped

    with pytest.raises(ConfigError, match=r"^axes: lamb: unknown key; did you mean 'lam'\?"):
        sweep_quadruped({"lamb": [0.5]}, duration_s=1.0)
    with pytest.raises(ConfigError, match=r"^axes: lam: 1.5 is out of range"):
        sweep_quadruped({"lam": [0.5, 1.5]}, duration_s=1.0)


def test_rendering_without_a_gl_backend_is_skipped_not_fatal(monkeypatch):
    from mjxsweep import quadruped

    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(quadruped, "GL_BACKENDS", ("no-such-backend",))
    m = load_quadruped()
    paths, note = quadruped.render_snapshots(m, m.qpos0[None, None, :], [["/nonexistent/x.png"]])
    assert paths == [] and note.startswith("images skipped: no offscreen GL backend works")
    assert "\n" not in note
