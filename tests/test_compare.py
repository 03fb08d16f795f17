"""Sim-to-real comparison on synthetic 'measured' data made by perturbing a simulated trajectory."""

import numpy as np
import pytest

from mjxsweep.cli import main
from mjxsweep.compare import compare_measured, simulate_configuration
from mjxsweep.config import ConfigError, make_config


def write_measured(path, t, h, header):
    lines = [f"# {k} = {v}" for k, v in header.items()] + ["time_s,hip_height_m"]
    lines += [f"{a:.6f},{b:.6f}" for a, b in zip(t, h)]
    path.write_text("\n".join(lines) + "\n")


@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    cfg = make_config({})
    t_sim, h_sim, _ = simulate_configuration(cfg, 0.7, 100.0, 20.0, 1.0, duration_s=1.6)
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 1.5, 1 / 200.0)  # 200 Hz, not the physics rate
    true_offset = 0.013  # the recorder started 13 ms late: measured t = sim t - 0.013
    h = np.interp(t + true_offset, t_sim, h_sim) + rng.normal(0, 5e-4, t.size)
    path = tmp_path_factory.mktemp("m") / "drop.csv"
    write_measured(path, t, h, {"lam": 0.7, "freq_hz": 100, "delay_ms": 20, "duty": 1.0})
    return path, true_offset


def test_recovers_offset_and_small_error(synthetic, tmp_path):
    path, true_offset = synthetic
    res = compare_measured(path, plot_path=tmp_path / "c.png")
    assert res["offset_s"] == pytest.approx(true_offset, abs=1.5e-3)
    assert res["rmse_m"] < 1e-3 and res["e_sim2real"] < 1e-4
    assert (tmp_path / "c.png").is_file()


def test_other_configuration_fits_worse(synthetic):
    path, _ = synthetic
    good = compare_measured(path)["e_sim2real"]
    bad = compare_measured(path, {"lam": 0.0, "delay_ms": 40.0})["e_sim2real"]
    assert bad > 20 * good


def test_bad_csv_is_reported(tmp_path):
    p = tmp_path / "x.csv"
    p.write_text("# lam = 0.5\ntime,height\n0,0.4\n")
    with pytest.raises(ConfigError, match="columns"):
        compare_measured(p)
    write_measured(p, np.arange(20) * 0.01, np.full(20, 0.4), {"lam": 0.5})
    with pytest.raises(ConfigError, match="freq_hz"):
        compare_measured(p)


def test_cli_compare(synthetic, capsys, tmp_path):
    path, _ = synthetic
    assert main(["compare", str(path), "--plot", str(tmp_path / "p.png")]) == 0
    out = capsys.readouterr().out
    assert "e_sim2real" in out
