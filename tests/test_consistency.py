"""The case 6 -> case 7 path (studies/consistency.py): its counts on planted verdicts, and a tiny run end to end."""

import numpy as np
import pytest

from mjxsweep.core.config import ConfigError
from mjxsweep.studies.consistency import (
    PathSpec,
    candidate_cases,
    check_path,
    deflection_rule,
    format_path,
    path_consistency,
    summarize_path,
)
from mjxsweep.studies.identify import load_spec


@pytest.fixture(scope="module")
def ident(tmp_path_factory):
    path = tmp_path_factory.mktemp("ident") / "family.toml"
    path.write_text('cases = "quadruped_cases.toml"\nduration_s = 1.0\ncriteria = ["leg"]\ndrop_3_6_m = [0.7, 1.0]\n'
                    '[options]\nknee_damping_nms = [0.05, 0.3]\n')
    return load_spec(path)


def test_counts_on_planted_verdicts(ident):
    """Two models (knee damping), two heights (1.0 = case 6's, 1.2 = case 7's), three points. Model 0 lands case 7
    and fails case 6 at 1.0 m (a counterexample, and not monotone at 1.0 m); model 1 lands everything."""
    spec = PathSpec(ident, n_points=3, heights_m=(1.0, 1.2))
    v = np.ones(spec.shape, bool)
    m0 = (0,) * 13  # the five batch axes, the seven options (knee damping index 0), duty
    assert len(m0) == len(spec.shape) - 2
    v[m0][0, 0] = False  # case 6's parameters (s = 0) at 1.0 m fail, the rest of that path lands
    r = summarize_path(spec, v)
    assert r["n_models"] == 2 and r["n_land_b"] == 2
    assert r["n_b_without_a_any"] == 1 and r["n_b_without_a_stated"] == 1 and r["counterexamples"] == [m0]
    assert r["n_paths"] == 4 and r["n_monotone"] == 3  # at 1.0 m model 0 fails, then lands: not monotone
    v[m0][1] = [True, False, True]  # at 1.2 m: lands, fails, lands -> not monotone either
    assert summarize_path(spec, v)["n_monotone"] == 2
    v[m0][1, -1] = False  # case 7 as stated fails: monotone at 1.2 m, and no counterexample left
    r = summarize_path(spec, v)
    assert r["n_monotone"] == 3 and r["n_b_without_a_any"] == 0 and r["n_b_without_a_free_duty"] == 0


def test_a_tiny_path_end_to_end(ident):
    """Both ends of the path at one height, on MuJoCo C: every count is computed from real drops, and the deflection
    rule turns landings into failures."""
    spec = check_path(PathSpec(ident, n_points=2, heights_m=(1.2,), references=("base", "feet")))
    r = path_consistency(spec, backend="native", progress=False)
    assert r["viable"].shape == spec.shape == (1, 1, 1, 1, 2, 1, 1, 1, 2, 1, 1, 1, 1, 1, 2)
    assert r["n_drops"] == 8 and np.isfinite(r["peak_knee_deg"]).all()
    strict = deflection_rule(r, max_peak_knee_deg=0.0)
    assert not strict.any()  # every knee flexes beyond 0 deg
    assert "case 7" in format_path(spec, r) and "result" in format_path(spec, r)
    c = candidate_cases(spec, [(0, 0, 0, 0, 0, *([0] * 7), 0)], backend="native", progress=False)
    assert c["viable"].shape == (1, 7, 1) and c["n_reported"] == 7


def test_bad_path_values_are_one_line_before_anything_runs(ident):
    with pytest.raises(ConfigError, match="case: 9 is not a case"):
        check_path(PathSpec(ident, to_case=9))
    with pytest.raises(ConfigError, match="must include case 7's drop height 1.2"):
        check_path(PathSpec(ident, heights_m=(1.0,)))
    with pytest.raises(ConfigError, match="duty: 0.0 is out of range"):
        check_path(PathSpec(ident, heights_m=(1.2,), duties=(0.0,)))
    with pytest.raises(ConfigError, match="reference: 'knees' is not one of base, feet"):
        check_path(PathSpec(ident, heights_m=(1.2,), references=("knees",)))
