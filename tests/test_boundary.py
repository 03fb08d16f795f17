"""`mjxsweep boundary`: the bisection against a known synthetic boundary (islands, several transitions, the pre-scan's
blind spot), against a grid of the engine's own verdicts, along the delay, and a search killed from outside that
resumes to the same file."""

import json
import os
import signal
import subprocess
import sys
import time

import h5py
import numpy as np
import pytest

from mjxsweep.studies.boundary import boundary_of, dry_run, make_search, prescan_grid, read_boundary, rounds, run_boundary
from mjxsweep.core.config import ConfigError
from mjxsweep.robots import robot_config
from mjxsweep.engine import run_sweep


def synthetic(search, truth):
    """Run the search against `truth(column, value) -> bool`, counting the batches and the configurations."""
    calls = []

    def viable_of(label, cols, values):
        calls.append((label, cols.size))
        return np.array([truth(c, v) for c, v in zip(cols, values)], bool)

    *_, state = rounds(search, viable_of)
    return boundary_of(search, state), calls


def test_bisection_brackets_every_transition_the_prescan_sees():
    cfg = robot_config({"delay_ms": [0.0, 10.0, 20.0, 30.0], "freq_hz": [1000.0], "duty": [1.0]}, "leg")
    search = make_search(cfg, tol=1e-3, prescan=11, split=2)
    edges = {0: [0.3137], 1: [], 2: [0.2222, 0.5555, 0.7777], 3: [0.4411, 0.4711]}  # an island 0.03 wide in col 3
    lands_at_0 = {0: False, 1: True, 2: False, 3: False}

    def truth(c, v):
        return lands_at_0[c] ^ (sum(v >= e for e in edges[c]) % 2 == 1)

    found, calls = synthetic(search, truth)
    assert found["n_transitions"].tolist() == [1, 0, 3, 0]  # the island lies between two pre-scan values: unseen
    assert found["star"][0] == pytest.approx(0.314, abs=1e-12)  # the grid at step 0.001 would say so too
    assert found["star"][1] == 0.0  # every λ lands
    assert found["star"][2] == pytest.approx(0.778, abs=1e-12)  # above the highest transition
    assert np.isnan(found["star"][3])  # λ = 1 fails
    lo, hi = found["lo"][2, :3], found["hi"][2, :3]
    assert ((lo <= np.array(edges[2])) & (np.array(edges[2]) <= hi)).all() and (hi - lo <= 1e-3 + 1e-12).all()
    assert found["up"][2, :3].tolist() == [1, 0, 1] and found["up"][0, 0] == 1
    assert [label for label, _ in calls] == ["prescan"] + [f"round-{r}" for r in range(1, 8)]  # 100 -> 1 step
    assert search.n_rounds == 7 and search.grid_equivalent == 4 * 1001
    assert (search.lattice() == np.round(search.lattice(), 3)).all()  # lattice values without float noise
    assert calls[0][1] == 44 and all(n == 4 for _, n in calls[1:])  # one batch per round, every bracket in it


@pytest.mark.parametrize("split,n_rounds,per_bracket", [(2, 7, 7), (3, 5, 9), (5, 3, 11), (10, 2, 18), (100, 1, 99)])
def test_a_larger_split_gives_the_same_answer_in_fewer_rounds(split, n_rounds, per_bracket):
    """Where a bracket holds one transition the answer is the lattice's, whatever the split; a split that sees an
    island inside a bracket reports all three of its transitions (bisection keeps one)."""
    cfg = robot_config({"delay_ms": [0.0, 10.0, 20.0], "freq_hz": [1000.0], "duty": [1.0]}, "leg")
    search = make_search(cfg, tol=1e-3, prescan=11, split=split)
    edges = {0: [0.3137], 1: [0.0005, 0.9995], 2: [0.413, 0.437, 0.466]}  # col 2: all three inside (0.4, 0.5)

    def truth(c, v):
        return sum(v >= e for e in edges[c]) % 2 == 1

    found, calls = synthetic(search, truth)
    assert search.n_rounds == n_rounds and len(calls) == 1 + n_rounds
    assert search.sims_per_bracket == per_bracket  # what --dry-run counts per transition (100 lattice steps)
    assert found["star"][0] == pytest.approx(0.314, abs=1e-12)
    assert found["lo"][1, :2].tolist() == [0.0, 0.999] and found["hi"][1, :2].tolist() == [0.001, 1.0]
    assert found["n_transitions"][:2].tolist() == [1, 2]
    n_island = 1 if split in (2, 3) else 3  # split 2 and 3 put no value between 0.413 and 0.437 in round 1
    assert found["n_transitions"][2] == n_island
    lo, hi = found["lo"][2, :n_island], found["hi"][2, :n_island]
    assert (hi - lo <= 1e-3 + 1e-12).all() and (np.diff(lo) > 0).all()  # one step wide, in the order of the axis
    hits = [((lo <= e) & (e <= hi)).any() for e in edges[2]]
    assert sum(hits) == n_island
    assert found["up"][2, :n_island].tolist() == ([1, 0, 1] if n_island == 3 else [1])


def test_delay_search_is_in_whole_physics_steps():
    cfg = robot_config({"lam": [0.0, 0.5], "delay_ms": [0.0, 70.0], "freq_hz": [1000.0], "duty": [1.0]}, "leg")
    search = make_search(cfg, along="delay", tol=0.1, prescan=8)  # below one step: one step
    assert search.unit == 1.0 and search.lattice().size == 71
    assert make_search(cfg, along="delay", tol=2.6).unit == 2.0  # never coarser than asked
    assert make_search(cfg, along="delay", tol=2.6).effective_tol == 2.0
    limit = {0: 23, 1: 47}  # lands for delay steps <= limit
    found, _ = synthetic(search, lambda c, v: v <= limit[c])
    assert found["star"].tolist() == [23.0, 47.0]  # exact, in steps (1 ms)
    assert (found["hi"][:, 0] - found["lo"][:, 0]).tolist() == [1.0, 1.0]


@pytest.mark.parametrize("kw,match", [({"tol": 0.0}, "tol: 0.0 is out of range"), ({"tol": 0.7}, "tol: 0.7"),
                                      ({"prescan": 1}, "prescan: 1"), ({"prescan": 2.5}, "prescan: 2.5"),
                                      ({"split": 1}, "split: 1 is out of range"), ({"split": True}, "split: True"),
                                      ({"along": "duty"}, "along: 'duty' is not one of")])
def test_bad_search_is_one_clear_error(kw, match):
    with pytest.raises(ConfigError, match=match):
        make_search(robot_config({}, "leg"), **kw)


SMALL = {"delay_ms": [0.0, 30.0, 45.0], "freq_hz": [50.0, 1000.0], "duty": [1.0], "duration_s": 1.0}


def test_boundary_agrees_with_a_grid_of_the_same_engine(tmp_path):
    """λ* lies in the bracketing step of a λ grid at step 0.05 (the same engine's verdicts), and at most the grid's
    step above its own λ*."""
    cfg = robot_config(SMALL | {"lam": [0.0, 1.0]}, "leg")
    search = make_search(cfg, tol=0.01, prescan=5)
    res = run_boundary(search, tmp_path / "b.h5", backend="native", progress=False)
    grid_cfg = robot_config(SMALL | {"lam": list(np.round(np.arange(0, 1.0001, 0.05), 2))}, "leg")
    viable = run_sweep(grid_cfg, backend="native", progress=False).metrics["viable"].astype(bool)
    viable = viable.reshape(grid_cfg.grid_shape)  # (lam, delay, freq, duty)
    lam = np.array(grid_cfg.lam)
    above = np.flip(np.logical_and.accumulate(np.flip(viable, 0), 0), 0)
    grid_star = np.where(above.any(0), lam[np.argmax(above, 0)], np.nan)
    star = res["star"]
    assert np.isnan(star).tolist() == np.isnan(grid_star).tolist()
    ok = np.isfinite(star)
    assert (star[ok] <= grid_star[ok] + 1e-6).all() and (star[ok] > grid_star[ok] - 0.05 - 1e-6).all(), (star,
                                                                                                         grid_star)
    assert res["stats"]["n_simulations"] < viable.size  # fewer simulations than the coarse grid itself
    data = read_boundary(res["path"])
    np.testing.assert_array_equal(data["star"], star)
    assert list(data["axes"]) == ["delay_s", "freq_hz", "duty"] and data["attrs"]["n_simulations"] > 0
    with h5py.File(res["path"]) as fh:
        assert fh["lam_star"].dims[0][0].name == "/delay_s" and fh.attrs["tol"] == 0.01
    per_batch = {k: json.loads(data["attrs"][k]) for k in ("batches", "batch_simulations", "batch_run_s")}
    assert {len(v) for v in per_batch.values()} == {res["stats"]["n_rounds"] + 1}  # the pre-scan, then each round
    assert sum(per_batch["batch_simulations"]) == res["stats"]["n_simulations"]
    assert all(t > 0 for t in per_batch["batch_run_s"]) and sum(per_batch["batch_run_s"]) <= res["stats"]["run_s"] + 1e-3


@pytest.mark.slow
def test_a_killed_search_resumes_to_the_same_file(tmp_path):
    """SIGKILL from outside as soon as the pre-scan batch is on disk; --resume reuses it; the file equals an
    uninterrupted search's."""
    flags = ["--lam", "0,1", "--delay-ms", "0,40", "--freq-hz", "1000", "--duty", "1", "--duration", "1",
             "--prescan", "5", "--tol", "0.02", "--backend", "native", "--no-plots", "--quiet"]
    out = tmp_path / "killed.h5"
    cmd = [sys.executable, "-m", "mjxsweep", "boundary", *flags, "--out", str(out)]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    parts = tmp_path / "killed.h5.partial"
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline:
        if parts.is_dir() and any(p.name.startswith("prescan.") for p in parts.iterdir()):
            os.kill(proc.pid, signal.SIGKILL)
            break
        time.sleep(0.01)
    assert proc.wait(timeout=60) == -signal.SIGKILL, "the search finished before it could be killed"
    done = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert "batches reused" in done.stdout and not parts.exists()
    whole = tmp_path / "whole.h5"
    assert subprocess.run(cmd[:-1] + [str(whole)], capture_output=True, timeout=300).returncode == 0
    a, b = read_boundary(out), read_boundary(whole)
    for k in ("star", "n_transitions", "lo", "hi", "up"):
        np.testing.assert_array_equal(a[k], b[k])
    for k in ("batches", "batch_simulations"):
        assert json.loads(a["attrs"][k]) == json.loads(b["attrs"][k])


def test_dry_run_counts_the_prescan_it_would_simulate():
    """--dry-run prices the pre-scan that `rounds` simulates: values × columns configurations, and after dedupe the
    λ = 1 runs of all columns (no active controller) merged into one simulation."""
    search = make_search(robot_config(SMALL | {"lam": [0.0, 1.0]}, "leg"), tol=0.01, prescan=5)
    grid = prescan_grid(search)
    assert grid.size == 5 * 6 and np.array_equal(np.unique(grid.lam), [0.0, 0.25, 0.5, 0.75, 1.0])
    text = dry_run(search, device="cpu")
    assert "5 values x 6 columns = 30 configurations" in text, text
    assert "30 configurations, 26 simulations" in text, text  # 24 below λ = 1, one for the six λ = 1, one reference
