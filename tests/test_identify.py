"""`mjxsweep identify`: the spec's validation, the batch it builds, and that it recovers a planted model: cases whose
"paper" verdicts are our own simulation of a hidden knee model (knee damping 0.05, active velocity feedback 0.05)
must be reproduced by that model and by no combination with another damping."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from mjxsweep.core.config import ConfigError
from mjxsweep.core.grid import points
from mjxsweep.studies.identify import (CRITERIA, case_pairs, combination_columns, format_report, load_spec, run_identification,
                               summary)
from mjxsweep.robots import robot_config
from mjxsweep.engine import run_sweep

# (case, λ, delay ms, Hz, drop m): short 1.5 s drops under the leg's rules, where damping and kd change verdicts
CASES = [(1, 1.0, 0, 1000, 0.7), (2, 1.0, 0, 1000, 1.0), (3, 0.0, 0, 1000, 1.0), (4, 0.0, 17, 1000, 1.0),
         (15, 0.5, 20, 100, 0.8), (16, 0.0, 30, 1000, 0.6)]
TRUTH = {"knee_damping_nms": 0.05, "active_kd_nms": 0.05}
DURATION_S = 1.5


def hidden_verdicts():
    """The planted model's verdicts, simulated directly with the engine (not through identify)."""
    cfg = robot_config({"duration_s": DURATION_S, **{k: [v] for k, v in TRUTH.items()}, **CRITERIA["leg"]},
                       "quadruped")
    _, lam, delay, freq, drop = map(np.array, zip(*CASES))
    grid = points(cfg, lam=lam, delay_ms=delay, freq_hz=freq, duty=1.0, drop_height_m=drop, k_total=1.6717)
    return run_sweep(cfg, backend="native", progress=False, dedupe=False, grid=grid).metrics["viable"].astype(bool)


def write_spec(tmp_path, verdicts, **over):
    cases = "\n".join(f"[[case]]\ncase = {c}\nk_total = 1.6717\nlam = {lam}\nfreq_hz = {f}\ndelay_ms = {d}\n"
                      f"drop_height_m = {h}\npaper_success = {str(bool(v)).lower()}\n"
                      for (c, lam, d, f, h), v in zip(CASES, verdicts))
    (tmp_path / "cases.toml").write_text(f"[settings]\nduration_s = {DURATION_S}\nknee_rest_deg = 24.13\nsnapshot_s = [0.0]\n{cases}")
    body = {"cases": '"cases.toml"', "duration_s": DURATION_S, "criteria": '["leg"]', "drop_3_6_m": "[1.0, 0.7]",
            "models": '["quadruped.xml"]', "max_leg_models": 2} | over
    text = "\n".join(f"{k} = {v}" for k, v in body.items())
    text += ("\n[leg_grid]\nlam = [0.0, 0.7, 1.0]\ndelay_ms = [0.0, 30.0, 60.0]\nfreq_hz = [1000.0]\nduty = [1.0]\n"
             "duration_s = 1.0\n[options]\nknee_damping_nms = [0.0, 0.05, 0.15]\nactive_kd_nms = [0.0, 0.05]\n")
    path = tmp_path / "ident.toml"
    path.write_text(text)
    return path


@pytest.fixture(scope="module")
def planted(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ident")
    verdicts = hidden_verdicts()
    spec = load_spec(write_spec(tmp, verdicts))
    result = run_identification(spec, tmp / "ident.h5", backend="native", progress=False)
    return spec, result, verdicts


def test_shipped_spec_validates_and_sizes():
    spec = load_spec()
    assert spec.shape[-1] == 7 and spec.n_combinations == int(np.prod(spec.shape[:-1]))
    assert spec.criteria == ("quadruped", "leg") and len(spec.models) == 2


def test_batch_rows_replace_only_the_unstated_drop_heights(tmp_path):
    spec = load_spec(write_spec(tmp_path, [True] * len(CASES)))
    cols = combination_columns(spec)
    n_cases = len(CASES)
    assert cols["lam"].size == spec.n_combinations // (len(spec.models) * len(spec.criteria)) * n_cases
    drops = cols["drop_height_m"].reshape(-1, n_cases)
    np.testing.assert_array_equal(drops[:, [0, 1, 4, 5]], np.broadcast_to([0.7, 1.0, 0.8, 0.6], (drops.shape[0], 4)))
    assert set(drops[:, 2]) == set(drops[:, 3]) == {1.0, 0.7}  # cases 3 and 4 take drop_3_6_m
    # C order over MODEL_AXES (active_kd_nms before knee_damping_nms), then drop_3_6_m
    np.testing.assert_array_equal(cols["knee_damping_nms"].reshape(-1, n_cases)[:, 0],
                                  np.tile(np.repeat([0.0, 0.05, 0.15], 2), 2))
    np.testing.assert_array_equal(cols["active_kd_nms"].reshape(-1, n_cases)[:, 0], np.repeat([0.0, 0.05], 6))


def test_identification_recovers_the_planted_model(planted):
    spec, result, verdicts = planted
    assert len(set(verdicts.tolist())) == 2, "the planted verdicts must not be all alike"
    n = result["n_agree"][0, 0]  # (*MODEL_AXES, drop)
    names = list(spec.options)
    damp, kd = names.index("knee_damping_nms"), names.index("active_kd_nms")
    idx = [0] * len(names)
    idx[damp], idx[kd] = 1, 1
    assert n[tuple(idx) + (0,)] == len(CASES)  # the truth (drop 1.0) agrees everywhere
    full = np.argwhere(n == len(CASES))
    assert (full[:, damp] == 1).all(), f"another damping reproduces the planted verdicts: {full.tolist()}"
    s = summary(result)
    assert s["n_full"] == full.shape[0] and s["best"] == len(CASES)
    assert s["per_axis"]["knee_damping_nms"]["n_full"][1] == s["n_full"]


def test_case_pairs_count_joint_agreement(planted):
    spec, result, _ = planted
    rng = np.random.default_rng(0)
    agrees = rng.integers(0, 2, size=result["agrees"].shape).astype(np.int8)
    agrees[..., 1] = 1 - agrees[..., 0]  # cases 1 and 2 never agree together
    fake = {**result, "agrees": agrees, "n_agree": (agrees == 1).sum(-1)}
    p = case_pairs(fake)
    flat = agrees.reshape(-1, len(CASES))
    for i in range(len(CASES)):
        rows = [r for r in flat if r[i] == 1]
        assert p["best_given"][i] == max(int(r.sum()) for r in rows)
        for j in range(len(CASES)):
            assert p["pairs"][i][j] == sum(1 for r in rows if r[j] == 1)
    assert p["pairs"][0][1] == 0 and p["cases"] == [c for c, *_ in CASES]
    assert "best given it" in format_report(result)


def test_identification_file_and_leg_check(planted):
    spec, result, _ = planted
    with h5py.File(result["path"]) as fh:
        assert fh["n_agree"].shape == result["n_agree"].shape
        np.testing.assert_array_equal(fh["n_agree"][...], (fh["agrees_with_paper"][...] == 1).sum(axis=-1))
        assert [d.label for d in fh["n_agree"].dims][2] == "active_gain"
        assert json.loads(fh.attrs["criteria"]) == ["leg"]
        assert len(fh["leg"]) == len(result["leg"]) >= 1
    assert {e["admissible"] for e in result["leg"]} <= {True, False}
    assert result["admissible"].shape == result["n_agree"].shape
    assert "combinations" in result["report"] and result["figure"].endswith(".png")
    assert result["leg_figure"].endswith("_leg.png")


@pytest.mark.parametrize("body,match", [
    ({"criteria": '["paper"]'}, "criteria: 'paper' is not one of"),
    ({"models": '["nope.xml"]'}, "model: file"),
    ({"drop_3_6_m": "[0.1]"}, "drop_3_6_m: 0.1 is out of range"),
    ({"drop_3_6_m": "[0.01]"}, "drop_height_m: 0.01 is out of range"),
    ({"colour": "1"}, "identify: colour: unknown key"),
    ({"max_leg_models": "-1"}, "max_leg_models: -1 is out of range"),
    ({"criteria": "[]"}, "criteria: give a list of at least one"),
    ({"models": "[]"}, "models: give a list of at least one MJCF path"),
    ({"drop_3_6_m": "[]"}, "drop_3_6_m: give at least one value"),
])
def test_bad_spec_is_one_clear_error(tmp_path, body, match):
    with pytest.raises(ConfigError, match=match):
        load_spec(write_spec(tmp_path, [True] * len(CASES), **body))


def test_bad_option_value_names_the_option(tmp_path, capsys):
    path = write_spec(tmp_path, [True] * len(CASES))
    path.write_text(path.read_text().replace("knee_damping_nms = [0.0, 0.05, 0.15]", "knee_damping_nms = [-1.0]"))
    with pytest.raises(ConfigError, match="knee_damping_nms: -1.0 is out of range"):
        load_spec(path)
    from mjxsweep.cli.commands import main

    assert main(["identify", "--spec", str(path), "--out", str(tmp_path / "x.h5")]) == 2
    assert "knee_damping_nms: -1.0 is out of range" in capsys.readouterr().err
    assert not (tmp_path / "x.h5").exists()


def test_leg_claims_on_synthetic_maps():
    from mjxsweep.analysis.claims import leg_claims
    lam, delay, freq = np.array([0.0, 0.5, 0.7, 1.0]), np.array([0.0, 25.0, 30.0, 60.0, 70.0]), np.array([100.0, 1000.0])
    v = np.ones((4, 5, 2, 3), bool)
    v[0, 2:, 1, :] = False  # λ = 0 fails from 30 ms at 1 kHz
    assert leg_claims(v, lam, delay, freq) == {"active_fails_from_30ms": True, "hybrid_lands_to_60ms": True}
    w = v.copy()
    w[0, 3, 1, 2] = True  # one duty survives 60 ms
    assert not leg_claims(w, lam, delay, freq)["active_fails_from_30ms"]
    w = v.copy()
    w[2, 3, 0, 0] = False  # λ = 0.7 fails at 60 ms, 100 Hz
    assert not leg_claims(w, lam, delay, freq)["hybrid_lands_to_60ms"]
    w = v.copy()
    w[3, 4, 0, 0] = False  # beyond 60 ms does not count
    assert leg_claims(w, lam, delay, freq)["hybrid_lands_to_60ms"]


@pytest.mark.slow
def test_a_killed_identification_resumes_from_its_finished_blocks(tmp_path):
    """SIGKILL from outside as soon as the first block (model × criterion) is on disk; --resume reuses it, computes
    the other, and gives the verdicts of an uninterrupted run; a second process on the same output is refused."""
    spec_path = write_spec(tmp_path, [True, False, True, False, True, False],
                           criteria='["leg", "quadruped"]', drop_3_6_m="[1.0]")
    spec_path.write_text(spec_path.read_text().replace("knee_damping_nms = [0.0, 0.05, 0.15]",
                                                       "knee_damping_nms = [0.05]"))
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "mjxsweep", "identify", "--spec", str(spec_path), "--out", str(out), "--no-leg",
           "--backend", "native", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    parts = tmp_path / "killed.h5.partial"
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if parts.is_dir() and any(p.name.startswith("block-0-0.") for p in parts.iterdir()):
            os.kill(proc.pid, signal.SIGSTOP)  # held, with its lock, while a second process tries the same output
            break
        time.sleep(0.01)
    assert proc.poll() is None, "identify finished before it could be killed"
    second = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    os.kill(proc.pid, signal.SIGKILL)
    assert proc.wait(timeout=60) == -signal.SIGKILL
    assert second.returncode != 0 and "being written by another mjxsweep" in second.stderr, second.stderr
    assert not out.exists()
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    report = json.loads(done.stdout.strip().splitlines()[-1])
    assert report["timings"]["reused_blocks"] == 1
    assert not parts.exists() and out.exists()
    whole = run_identification(load_spec(spec_path), tmp_path / "whole.h5", backend="native", progress=False,
                               leg=False)
    with h5py.File(out) as fh:
        np.testing.assert_array_equal(fh["viable"][...], whole["viable"].astype(np.int8))
        np.testing.assert_array_equal(fh["n_agree"][...], whole["n_agree"])
