"""The quadruped's case file (validation by the one config system), `run_cases` end to end through the engine
(HDF5, figures, snapshot images), the rest-angle calibration, and rendering without a GL backend."""

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from mjxsweep.studies import cases
from mjxsweep.studies.calibration import drop_reference
from mjxsweep.studies.cases import default_cases_path, load_cases, parse_cases, read_cases_file
from mjxsweep.core.config import ConfigError
from mjxsweep.studies.identify import load_spec
from mjxsweep.robots import get_robot, robot_config

STANDING_KNEE_DEG = 30.20  # the λ = 1 single leg's standing knee flexion, the quadruped's calibration target


@pytest.fixture(scope="module")
def run(quad_cases):
    return quad_cases


@pytest.fixture(scope="module")
def mjx_run(quad_cases):
    return {"file": read_cases_file(quad_cases["path"])}


def test_cases_file_figures_and_images(run, mjx_run):
    xr = pytest.importorskip("xarray")

    f = mjx_run["file"]
    assert f["data"]["case"].tolist() == [101, 102, 103]
    assert f["data"]["paper_success"].tolist() == [-1, -1, -1]  # not reported in this case file
    assert f["data"]["delay_s"].tolist() == pytest.approx([0.0, 0.0, 0.012])
    assert f["attrs"]["format"] == "mjxsweep.quadruped_cases/1" and "mujoco" in f["attrs"]["versions"]
    assert json.loads(f["attrs"]["timings"])["compile_s"] >= 0 and f["config"]["criteria"]["final_window_s"] == 0.3
    assert f["attrs"]["simulator"] == run["simulator"] == "MuJoCo C (float64)"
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


def test_every_case_has_its_margin_to_each_threshold_in_the_table_and_the_file(run):
    """margin_* per case and rule, in the rows, the table and the file: > 0 for each rule a viable case passes, and
    < 0 (or -inf) for the rule its failure status names."""
    from mjxsweep.studies.cases import format_case_table

    names = ("margin_settling_s", "margin_final_height_m", "margin_tilt_deg", "margin_knee_deg",
             "margin_base_clearance_m", "margin_peak_knee_deg", "margin_min_base_m")
    data = read_cases_file(run["path"])["data"]
    rule = {"not_settled": "margin_settling_s", "fell": "margin_final_height_m", "tipped": "margin_tilt_deg",
            "knee_at_limit": "margin_knee_deg", "base_contact": "margin_base_clearance_m"}
    assert "peak knee" not in format_case_table(run)  # the deflection rule is off by default
    for i, row in enumerate(run["rows"]):
        for k in names:
            assert row[k] == pytest.approx(float(data[k][i]), nan_ok=True)
        if row["viable"]:
            assert all(row[k] > 0 for k in names), row
        else:
            assert row[rule[row["status_name"]]] <= 0, row
    limit = run["case_file"].config.max_settling_s
    assert all(r["margin_settling_s"] == pytest.approx(limit - r["settling_time_s"]) for r in run["rows"]
               if np.isfinite(r["settling_time_s"]))
    table = format_case_table(run)
    assert "(margin)" in table and f"{run['rows'][0]['margin_final_height_m']:+.3f}" in table


def test_cases_on_mujoco_c_name_their_simulator(run):
    """`mjxsweep quadruped --backend native`: MuJoCo C (float64), the simulator named in the file."""
    assert run["simulator"] == read_cases_file(run["path"])["attrs"]["simulator"] == "MuJoCo C (float64)"


@pytest.mark.slow
def test_cases_on_mjx_agree_with_mujoco_c(run, quad_cases_mjx):
    """The same cases as one MJX batch (float32): the same verdicts, final heights within 1 mm."""
    native, mjx = run, quad_cases_mjx
    assert "MJX" in mjx["simulator"]
    assert [r["viable"] for r in native["rows"]] == [r["viable"] for r in mjx["rows"]]
    for a, b in zip(native["rows"], mjx["rows"]):
        assert a["final_height_m"] == pytest.approx(b["final_height_m"], abs=1e-3)


def test_a_hip_servo_case_file_on_float32_mjx_gets_a_precision_note():
    identified, shipped = load_cases("quadruped_cases_identified.toml"), load_cases()
    assert "--backend native" in cases.precision_note(identified, "MJX (float32)")
    for case_file, simulator in [(identified, "MuJoCo C (float64)"), (identified, "MJX (float64)"),
                                 (shipped, "MJX (float32)")]:
        assert cases.precision_note(case_file, simulator) == ""


def test_calibrated_rest_angle_gives_the_legs_standing_knee():
    cf = load_cases()
    quad = robot_config({"drop_height_m": [0.35], "duration_s": 3.0, "final_window_s": 0.4}, "quadruped")
    assert quad.knee_rest_deg == cf.config.knee_rest_deg
    assert drop_reference(quad.knee_rest_deg, quad)["standing_knee_deg"] == pytest.approx(STANDING_KNEE_DEG, abs=0.05)


# ------------------------------------------------------------------------------------------------ case file


def test_shipped_case_file_has_the_papers_seven_cases():
    cf = load_cases()
    assert [c.case for c in cf.cases] == [1, 2, 3, 4, 5, 6, 7]
    assert [c.paper_success for c in cf.cases] == [True, False, True, False, True, False, True]
    assert [(c.k_total, c.lam, c.freq_hz, c.delay_ms, c.drop_height_m) for c in cf.cases][4] == (2.5076, 0.67, 200, 27, 1.0)
    assert all(c.duty == 1.0 for c in cf.cases)
    assert cf.config.duration_s == 10.0 and cf.snapshot_s == (0.0, 4.0, 10.0) and cf.config.robot == "quadruped"


def test_identified_case_file_differs_only_in_the_identified_options():
    """quadruped_cases_identified.toml: the same cases and criteria as the shipped file; only the options the
    identification chose differ, each a value of the shipped identification grid (docs/quadruped_identification.md)."""
    shipped = load_cases()
    ident = load_cases("quadruped_cases_identified.toml")  # a shipped name
    assert ident.cases == shipped.cases and ident.snapshot_s == shipped.snapshot_s
    a, b = shipped.config.to_dict(), ident.config.to_dict()
    changed = {k for k in a if a[k] != b[k]}
    assert changed == {"model", "active_kd_nms", "spring_one_way", "hip_servo_kp", "floor_restitution"}, changed
    grid = load_spec()
    for k in changed - {"model"}:
        assert b[k][0] in grid.options[k], k
    assert Path(b["model"]).name in {Path(m).name for m in grid.models}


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
    (_with_case3(delay_ms=20000), "case 3: delay_ms: 20000.0 is out of range"),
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


def test_rendering_without_a_gl_backend_is_skipped_not_fatal(monkeypatch):
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    monkeypatch.setattr(cases, "GL_BACKENDS", ("no-such-backend",))
    m = get_robot("quadruped").load()
    paths, note = cases.render_snapshots(m, m.qpos0[None, None, :], [["/nonexistent/x.png"]])
    assert paths == [] and note.startswith("images skipped: no offscreen GL backend works")
    assert "\n" not in note


@pytest.mark.slow
def test_two_quadruped_runs_on_one_output_the_second_is_refused(tmp_path):
    """One writer per output: the second real process is refused while the first holds OUT.lock, and the first
    finishes its file."""
    import os
    import signal
    import subprocess
    import sys
    import time

    text = default_cases_path().read_text().replace("duration_s = 10.0", "duration_s = 0.6").replace(
        "snapshot_s = [0.0, 4.0, 10.0]", "snapshot_s = [0.0, 0.6]")
    case_toml = tmp_path / "cases.toml"
    case_toml.write_text(text)
    out = tmp_path / "q.h5"
    cmd = [sys.executable, "-m", "mjxsweep", "quadruped", "--cases", str(case_toml), "--out", str(out),
           "--no-images", "--backend", "native"]
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    first = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    lock = tmp_path / "q.h5.lock"
    deadline = time.monotonic() + 120
    while not lock.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert first.poll() is None, "the first run finished before the second could start"
    os.kill(first.pid, signal.SIGSTOP)  # held, with its lock, while the second tries the same output
    try:
        second = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=300)
    finally:
        os.kill(first.pid, signal.SIGCONT)
    assert first.wait(timeout=300) == 0, first.stderr.read()
    assert second.returncode == 2 and "being written by another mjxsweep" in second.stderr, second.stderr
    assert read_cases_file(out)["attrs"]["n_cases"] == 7


def test_the_agreement_count_stands_beside_the_all_land_and_all_fail_baselines():
    from mjxsweep.studies.cases import agreement_line

    paper = [True, False, True, False, True, False, True]  # the paper's seven verdicts: 4 land, 3 fail
    ours = [True, True, True, True, True, True, False]
    rows = [{"paper_success": p, "agrees_with_paper": p == o} for p, o in zip(paper, ours)]
    assert agreement_line(rows) == ("agreement   3 of 7 reported cases agree with the paper (baselines: every case "
                                    "lands 4 of 7, every case fails 3 of 7)")
    assert "no case" in agreement_line([{"paper_success": None, "agrees_with_paper": None}])


def test_the_deflection_rule_turns_a_deep_landing_into_a_failure(quad_case_file, tmp_path):
    """max_peak_knee_deg / min_base_height_m (off by default): a case file that sets them fails, with status
    'deflected', every case that flexes a knee or lowers the base beyond them, and its table shows their margins."""
    from mjxsweep.studies.cases import format_case_table, parse_cases, run_cases

    raw = quad_case_file.to_dict()
    base = run_cases(quad_case_file, tmp_path / "a.h5", images=False, backend="native")
    peak = min(r["peak_knee_deg"] for r in base["rows"])
    strict = parse_cases({"settings": {k: v for k, v in raw["settings"].items() if k != "model"},
                          "criteria": raw["criteria"] | {"max_peak_knee_deg": peak - 1.0},
                          "case": [{k: v for k, v in c.items() if v is not None} for c in raw["cases"]]})
    res = run_cases(strict, tmp_path / "b.h5", images=False, backend="native")
    for before, after in zip(base["rows"], res["rows"]):
        assert not after["viable"] and after["margin_peak_knee_deg"] < 0
        assert after["status_name"] == "deflected" or not before["viable"]
    assert "peak knee ° (margin)" in format_case_table(res)
