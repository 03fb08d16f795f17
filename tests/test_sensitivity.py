"""`mjxsweep sensitivity`: the alternatives it reruns, changed cells counted against the baseline, the claims."""

import numpy as np
import pytest

from mjxsweep.studies.calibration import calibrate_rest_angle, drop_reference
from mjxsweep.cli.commands import main
from mjxsweep.core.config import ConfigError
from mjxsweep.robots import robot_config
from mjxsweep.studies.sensitivity import Alternative, alternatives, format_table, run_sensitivity

TINY = {"lam": [0.0, 0.7, 1.0], "delay_ms": [0.0, 30.0], "freq_hz": [1000.0], "duty": [1.0], "duration_s": 1.0}


def test_alternatives_name_what_they_change():
    alts = alternatives(robot_config({}, "leg"), calibrate=False)
    assert alts[0].overrides == {}
    over = {k: v for a in alts for k, v in a.overrides.items()}
    assert over["settle_band"] in (0.05, 0.10) and over["torque_limit_nm"] >= 1e3 and over["spring_one_way"] == (1.0,)
    assert 0.7 + 0.1 < over["max_settling_s"] < 0.7 + 0.2  # the free fall from 0.425 m lasts about 0.14 s


def test_touchdown_reading_of_the_calibration():
    """10 % of the touchdown length needs a larger rest angle than 10 % of the straight leg (20.46°)."""
    res = calibrate_rest_angle(0.10, reading="touchdown")
    assert 22.0 < res["knee_rest_deg"] < 25.0
    assert res["peak_compression_touchdown"] == pytest.approx(0.10, abs=0.002)
    assert drop_reference(20.46)["peak_compression"] == pytest.approx(0.10, abs=0.002)
    with pytest.raises(ConfigError, match="reading: 'knee' is not one of"):
        calibrate_rest_angle(0.1, reading="knee")


def test_changed_cells_and_claims_against_the_baseline(tmp_path):
    cfg = robot_config(TINY, "leg")
    alts = [Alternative("baseline", {}), Alternative("everything too low", {"min_final_height_m": 0.6}),
            Alternative("band 10 %", {"settle_band": 0.10})]
    res = run_sensitivity(cfg, alts, backend="native", progress=False)
    base, low, _ = res["rows"]
    assert base["changed"] == 0 and base["viable_share"] > 0
    assert low["viable_share"] == 0 and low["now_failed"] == low["changed"] == int(base["viable"].sum())
    # TINY's delays stop short of 60 ms: the claim is not judged, and the table says so
    assert low["lam_lands_to_60ms"] is None and low["hybrid_lands_to_60ms"] is None
    assert base["active_fails_from_ms"] in (0.0, 30.0, None)
    table = format_table(res)
    assert table.count("\n") == 2 + len(alts) - 1 and "everything too low" in table
    assert table.splitlines()[2].endswith("| not on this grid | not on this grid |")
    assert np.array_equal(base["viable"].shape, cfg.grid_shape)


def test_cli_writes_the_table(tmp_path, capsys):
    out = tmp_path / "s.json"
    with pytest.raises(ConfigError, match="sensitivity: the single leg"):
        run_sensitivity(robot_config(TINY | {"drop_height_m": [0.4, 0.425]}, "leg"), [Alternative("b", {})])
    assert main(["sensitivity", "--model", "quadruped", "--lam", "1", "--json", str(out), "--quiet"]) == 2
    assert "single leg" in capsys.readouterr().err and not out.exists()
