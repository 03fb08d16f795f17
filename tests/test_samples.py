"""Samples as an axis, the model spreads, and the reductions to probabilities (core/samples.py): the Wilson interval
and the quantiles against plain formulas, λ*_p against a brute-force scan, a drop's draws its own in any grid,
chunk, shard and backend, the file's per-cell datasets, and λ*_p by the boundary search against the grid."""

import dataclasses
import math

import numpy as np
import pytest

from mjxsweep.core.config import ConfigError, make_config
from mjxsweep.core.grid import flat_grid, run_starts, shard_range
from mjxsweep.core.samples import lam_star_p, reduce_samples, wilson
from mjxsweep.engine import run, run_to_file
from mjxsweep.engine.backends import keys_of, model_scales

BASE = {"lam": [0.0, 0.6], "delay_ms": [10, 30], "freq_hz": [100], "duty": [1.0], "duration_s": 0.8,
        "final_window_s": 0.1}
NOISY = {"delay_jitter_ms": 5.0, "sensor_noise_deg": 0.5, "command_loss": 0.05, "seed": 3}
SPREAD = {"mass_spread": 0.1, "k_total_spread": 0.1, "knee_rest_spread": 0.1, "damping_spread": 0.2}
KEYS = ("viable", "status", "settling_time_s", "final_height_m", "peak_grf_n")


def metrics(cfg, backend="native", **kw):
    res = run(cfg, backend=backend, progress=False, **kw)
    return {k: np.asarray(res[k]) for k in KEYS}, res


# ------------------------------------------------------------------------------------------------ the reductions


def test_wilson_matches_the_score_interval_formula_and_its_known_values():
    z = 1.959963984540054
    for k, n in ((0, 10), (10, 10), (5, 10), (3, 64), (64, 64), (1, 1)):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        lo, hi = wilson(np.float64(k), n, xp=np)
        assert lo == pytest.approx(max(0.0, centre - half), abs=1e-12) and hi == pytest.approx(min(1.0, centre + half),
                                                                                                abs=1e-12)
    lo, hi = wilson(np.float64(0), 10, xp=np)
    assert lo == 0 and hi == pytest.approx(0.2775, abs=1e-4)  # the textbook values
    lo, hi = wilson(np.float64(5), 10, xp=np)
    assert (lo, hi) == pytest.approx((0.2366, 0.7634), abs=1e-4)


def test_reduce_samples_matches_plain_numpy_on_random_drops():
    rng = np.random.default_rng(0)
    n, cells = 37, 50
    viable = rng.random((n, cells)) < rng.random(cells)
    settling = rng.uniform(0.1, 0.7, (n, cells)).astype(np.float32)
    settling[rng.random((n, cells)) < 0.2] = np.inf
    settling[rng.random((n, cells)) < 0.05] = np.nan  # diverged: never settled
    out = {k: np.asarray(v) for k, v in reduce_samples(viable, settling).items()}
    k = viable.sum(axis=0)
    np.testing.assert_array_equal(out["n_viable"], k)
    np.testing.assert_allclose(out["p_viable"], k / n, rtol=1e-6)
    lo, hi = wilson(k.astype(float), n, xp=np)
    np.testing.assert_allclose(out["p_viable_lo"], lo, atol=1e-6)
    np.testing.assert_allclose(out["p_viable_hi"], hi, atol=1e-6)
    for c in range(cells):
        s = np.where(np.isnan(settling[:, c]), np.inf, settling[:, c])
        done = s[np.isfinite(s)]
        assert out["settling_mean_s"][c] == pytest.approx(done.mean() if done.size else np.nan, rel=1e-5,
                                                          nan_ok=True)
        for q, name in ((0.05, "settling_q05_s"), (0.5, "settling_q50_s"), (0.95, "settling_q95_s")):
            assert out[name][c] == np.quantile(s, q, method="inverted_cdf")  # the ⌈qN⌉-th smallest


def test_lam_star_p_is_the_brute_force_scan():
    rng = np.random.default_rng(1)
    lam = np.round(np.linspace(0, 1, 11), 10)
    p = rng.random((200, 11)) ** 0.3
    for prob in (0.5, 0.9, 0.95):
        got = lam_star_p(p, lam, prob, axis=1)
        for row, value in zip(p, got):
            want = next((lam[i] for i in range(11) if (row[i:] >= prob).all()), np.nan)
            assert value == want or (np.isnan(value) and np.isnan(want))


# ------------------------------------------------------------------------------------------------ the axis


def test_samples_are_the_outermost_dimension_and_bad_values_are_one_line():
    cfg = make_config({**BASE, **NOISY, "samples": 3})
    assert cfg.dims[0] == "sample" and cfg.grid_shape == (3, 2, 2, 1, 1) and cfg.n_configs == 12
    g = flat_grid(cfg)
    np.testing.assert_array_equal(g.sample_index(), np.repeat([0, 1, 2], 4))
    np.testing.assert_array_equal(g.cell_hash()[:4], g.cell_hash()[8:])  # a cell's samples share its hash
    assert run_starts(g).size == 12  # two samples are two drops: dedupe never merges them
    for overrides, match in (({"samples": 0}, "samples: 0 is out of range"),
                             ({"samples": 2.5}, "samples: expected an integer"),
                             ({"mass_spread": 0.5}, "mass_spread: 0.5 is out of range; allowed: 0 .. 0.3"),
                             ({"k_total_spread": -0.1}, "k_total_spread: -0.1 is out of range")):
        with pytest.raises(ConfigError, match=match):
            make_config({**BASE, **NOISY, **overrides})
    with pytest.raises(ConfigError, match="samples: 4 samples of a sweep without draws are 4 identical drops"):
        make_config({**BASE, "samples": 4})
    with pytest.raises(ConfigError, match="quantisation alone draws nothing"):
        make_config({**BASE, "encoder_resolution_deg": 0.1, "samples": 4})
    plain = make_config(BASE)
    assert make_config({**BASE, "samples": 1, "mass_spread": 0.0}).to_dict() == plain.to_dict()  # off: today's keys


def test_the_spreads_are_truncated_normal_and_leave_the_references_nominal():
    cfg = make_config({**BASE, **SPREAD, "samples": 500, "lam": [0.5], "delay_ms": [10]})
    g = flat_grid(cfg)
    drawn = lambda config, grid: model_scales(config, grid, keys_of(config, grid)[1])
    scales = drawn(cfg, g)
    for key, sigma in SPREAD.items():
        eps = (scales[key] - 1.0) / sigma
        assert np.abs(eps).max() <= 3.0 + 1e-5 and abs(eps.mean()) < 0.15 and 0.85 < eps.std() < 1.1
    corr = np.corrcoef(np.stack([scales[k] for k in SPREAD]))
    assert np.abs(corr - np.eye(4)).max() < 0.15  # drawn independently
    nominal = drawn(cfg, dataclasses.replace(g, sample=np.full(g.size, -1, np.int32)))
    assert all((v == 1.0).all() for v in nominal.values())
    off = drawn(make_config({**BASE, **NOISY}), g)
    assert all((v == 1.0).all() for v in off.values())


def test_a_drops_draws_are_its_own_in_any_grid_chunk_shard_and_backend(tmp_path):
    """Sample s of a cell lands the same alone, in the grid, in chunks of 5 and in a shard (MuJoCo C, bit for bit),
    and on MJX with the same verdicts; another sample, or another seed, draws otherwise."""
    cfg = make_config({**BASE, **NOISY, **SPREAD, "samples": 4})
    grid, res = metrics(cfg)
    chunked, _ = metrics(make_config({**BASE, **NOISY, **SPREAD, "samples": 4, "chunk": 5}))
    for k in KEYS:
        np.testing.assert_array_equal(grid[k], chunked[k])
    cell = {"lam": [0.6], "delay_ms": [30]}  # index (1, 1) of the cell axes
    alone, _ = metrics(make_config({**BASE, **NOISY, **SPREAD, **cell, "samples": 4}))
    for k in KEYS:
        np.testing.assert_array_equal(alone[k].ravel(), grid[k][:, 1, 1, 0, 0].ravel())
    assert len(np.unique(grid["final_height_m"][:, 1, 1])) == 4  # each sample its own drop
    part = run_to_file(cfg, tmp_path / "s.h5", backend="native", shard=(1, 3), progress=False)
    lo, hi = shard_range(cfg.n_configs, (1, 3))  # it splits the samples of a cell
    for k in ("viable", "settling_time_s", "final_height_m"):
        np.testing.assert_array_equal(np.asarray(part.metrics[k]).ravel(), grid[k].ravel()[lo:hi])
    mjx, _ = metrics(cfg, backend="mjx")
    np.testing.assert_array_equal(mjx["viable"], grid["viable"])
    np.testing.assert_allclose(mjx["final_height_m"], grid["final_height_m"], atol=5e-4)
    other, _ = metrics(make_config({**BASE, **NOISY, **SPREAD, "samples": 4, "seed": 4}))
    assert not np.array_equal(other["final_height_m"], grid["final_height_m"])
    # the references are the nominal model: the same band as the deterministic sweep's
    assert res.reference["final_height_m"] == run(make_config(BASE), backend="native", progress=False
                                                  ).reference["final_height_m"]


@pytest.mark.parametrize("key", list(SPREAD))
def test_each_spread_changes_the_landing(key):
    cfg = make_config({**BASE, key: 0.2, "samples": 2, "lam": [0.6], "delay_ms": [10]})
    drops, _ = metrics(cfg)
    nominal, _ = metrics(make_config({**BASE, "lam": [0.6], "delay_ms": [10]}))
    moved = np.abs(drops["peak_grf_n"].ravel() - nominal["peak_grf_n"].ravel())
    assert (moved > 1e-3).all(), (key, moved)


def test_the_file_holds_each_cells_probabilities(tmp_path):
    cfg = make_config({**BASE, **NOISY, "samples": 6})
    res = run_to_file(cfg, tmp_path / "p.h5", backend="native", progress=False)
    from mjxsweep.storage.results import read_results

    data = read_results(res.path)
    m = data["metrics"]
    assert m["viable"].shape == (6, 2, 2, 1, 1) and m["p_viable"].shape == (2, 2, 1, 1)
    np.testing.assert_allclose(m["p_viable"], m["viable"].mean(axis=0), rtol=1e-6)
    assert (m["p_viable_lo"] <= m["p_viable"]).all() and (m["p_viable"] <= m["p_viable_hi"]).all()
    for k, v in res.probabilities().items():
        np.testing.assert_array_equal(v, m[k])
    config = data["config"]
    assert config["samples"] == 6 and config["seed"] == 3 and config["delay_jitter_ms"] == 5.0  # the distributions
    with pytest.raises(ConfigError, match="probabilities: this result has no sample dimension"):
        run(make_config(BASE), backend="native", progress=False).probabilities()


def test_the_boundary_search_with_samples_finds_the_grids_lam_star_p(tmp_path):
    """λ*_p by the search (tol 0.1) equals λ*_p of the grid at the lattice's λ values, from the same drops."""
    from mjxsweep.studies.boundary import make_search, search_boundary

    over = {**BASE, **NOISY, "delay_jitter_ms": 8.0, "delay_ms": [20, 35], "samples": 12}
    lam = [round(0.1 * i, 10) for i in range(11)]
    search = make_search(make_config({**over, "lam": lam}), tol=0.1, prescan=3, p=0.75)
    with pytest.warns(UserWarning, match="samples: 12 drops per value cannot show"):
        make_search(make_config({**over, "lam": lam}), tol=0.1, prescan=3, p=0.95)
    found = search_boundary(search, backend="native", progress=False)
    res = run(make_config({**over, "lam": lam}), backend="native", progress=False)
    p = res.probabilities()
    for name, prob in (("p_viable", 0.75),):
        star = lam_star_p(p[name], np.array(lam), prob, axis=0)
        np.testing.assert_array_equal(found["star"].ravel(), star.ravel())
    lo, hi = wilson(p["n_viable"].astype(float), 12, xp=np)
    assert np.isfinite(found["star_hi"]).any() and (found["star_lo"] <= found["star"]).all()
    np.testing.assert_array_equal(found["star_lo"].ravel(), lam_star_p(hi, np.array(lam), 0.75, axis=0).ravel())
    np.testing.assert_array_equal(found["star_hi"].ravel(), lam_star_p(lo, np.array(lam), 0.75, axis=0).ravel())
    assert found["stats"]["n_simulations"] < res.timings["n_simulated"]


def test_shards_merge_into_the_whole_grids_probabilities_and_plot_draws_them(tmp_path):
    from mjxsweep.plots.maps import plot_file
    from mjxsweep.storage.results import merge_shards, read_results

    cfg = make_config({**BASE, **NOISY, "samples": 3})
    whole = run_to_file(cfg, tmp_path / "whole.h5", backend="native", progress=False)
    parts = [run_to_file(cfg, tmp_path / f"s{i}.h5", backend="native", shard=(i, 2), progress=False).path
             for i in range(2)]
    merged = read_results(merge_shards(parts, tmp_path / "merged.h5"))
    want = read_results(whole.path)
    for k in ("p_viable", "p_viable_lo", "p_viable_hi", "n_viable", "settling_q50_s", "viable"):
        np.testing.assert_array_equal(merged["metrics"][k], want["metrics"][k])
    figures = plot_file(tmp_path / "merged.h5")
    assert any(p.name == "merged_p_viable.png" and p.stat().st_size > 0 for p in figures)


def test_the_boundary_file_holds_the_interval(tmp_path):
    from mjxsweep.studies.boundary import make_search, read_boundary, run_boundary

    cfg = make_config({**BASE, **NOISY, "samples": 12, "lam": [0.0, 1.0], "delay_ms": [30]})
    search = make_search(cfg, tol=0.25, prescan=3, p=0.75)
    found = run_boundary(search, tmp_path / "b.h5", backend="native", progress=False)
    back = read_boundary(found["path"])
    for k in ("star", "star_lo", "star_hi"):
        np.testing.assert_array_equal(back[k], found[k])
    assert back["attrs"]["samples"] == 12 and back["attrs"]["p"] == 0.75


def test_dedupe_never_changes_a_drop_with_spreads_not_even_at_lam_1():
    """The λ = 1 cells of a sample share one drop (motor off: no timing in the cell's hash), so the dedupe, which
    merges them, gives what every cell simulated alone gives."""
    cfg = make_config({**BASE, **SPREAD, "lam": [0.6, 1.0], "samples": 3})
    merged, res = metrics(cfg)
    alone, res_alone = metrics(cfg, dedupe=False)
    for k in KEYS:
        np.testing.assert_array_equal(merged[k], alone[k])
    assert res.timings["n_simulated"] < res_alone.timings["n_simulated"]
    np.testing.assert_array_equal(merged["final_height_m"][:, 1, 0], merged["final_height_m"][:, 1, 1])


def test_spreads_that_could_draw_an_unstable_knee_and_points_without_samples_are_refused():
    from mjxsweep.core.grid import points
    from mjxsweep.engine import validate

    with pytest.raises(ConfigError, match="k_total_spread: 0.3 is out of range here; the stiffest drawn knee"):
        validate(make_config({**BASE, "k_total": [600.0], "k_total_spread": 0.3, "samples": 2}))
    validate(make_config({**BASE, "k_total": [600.0], "k_total_spread": 0.1, "samples": 2}))
    cfg = make_config({**BASE, **NOISY, "samples": 2})
    pts = points(cfg, lam=[0.5], delay_ms=[10], freq_hz=[100], duty=[1.0], drop_height_m=0.425, k_total=1.67)
    with pytest.raises(ConfigError, match="samples: a list of points runs one drop per point, not 2"):
        run(cfg, grid=pts, backend="native", progress=False)
