"""Sim-to-real (`mjxsweep compare`) on synthetic 'measured' drops: the simulation of a PERTURBED leg (other knee
damping, a recorder that starts late, sensor noise), never the simulation that compare runs."""

import csv
import json
import math
import re
import warnings

import numpy as np
import pytest

from mjxsweep.studies import compare as cmp
from mjxsweep.cli.commands import main
from mjxsweep.studies.compare import (GOOD_PCT, best_offset, compare_measured, drop_file_name, e_sim2real, judge_measured,
                              load_drops, plot_map, run_compare, synthetic_drops, write_drop_set, write_measured)
from mjxsweep.core.config import PRESETS, ConfigError, make_config
from mjxsweep.core.grid import flat_grid
from mjxsweep.robots import robot_config

SETTINGS = {"duration_s": 1.2}  # short drops keep the tests quick; the verdict needs max_settling + final window
RECORD_S = 1.1
TRUE_OFFSET_S = 0.006  # the recorder starts 6 ms after the release
VIABLE = [dict(lam=0.67, freq_hz=100.0, delay_ms=20.0, duty=1.0), dict(lam=1.0, freq_hz=1000.0, delay_ms=0.0, duty=1.0),
          dict(lam=0.37, freq_hz=1000.0, delay_ms=10.0, duty=1.0)]
FAILING = dict(lam=0.0, freq_hz=100.0, delay_ms=50.0, duty=1.0)  # oscillates: fails in both
DROPS = [*VIABLE, FAILING]


@pytest.fixture(scope="module")
def drops(tmp_path_factory):
    """A folder of measured CSVs: the perturbed drops (knee damping 0.08 instead of 0.05 Nms/rad, 6 ms late, 0.5 mm
    noise; with a manifest.toml), the λ = 1 drop labelled λ = 0 at 100 Hz and 50 ms (a grossly wrong model: at λ = 1
    the motor is off, so only λ is wrong) and `exact_*.csv`, an unperturbed copy of every drop."""
    kw = dict(config=robot_config(SETTINGS), record_s=RECORD_S, backend="native")
    perturbed = synthetic_drops(DROPS, knee_damping_nms=0.08, offset_s=TRUE_OFFSET_S, noise_m=5e-4, seed=3, **kw)
    exact = synthetic_drops(DROPS, knee_damping_nms=None, offset_s=0.0, noise_m=0.0, **kw)
    root = tmp_path_factory.mktemp("drops")
    write_drop_set(root / "perturbed", perturbed, settings=SETTINGS)
    passive = perturbed[1]
    write_measured(root / "perturbed" / "wrong_lam0.csv", passive["time_s"], passive["hip_height_m"],
                   {**SETTINGS, **FAILING})
    for m in exact:
        values = {k: v for k, v in m.items() if k not in ("time_s", "hip_height_m")}
        write_measured(root / "perturbed" / f"exact_{drop_file_name(values)}", m["time_s"], m["hip_height_m"],
                       {**SETTINGS, **values})
    return root


@pytest.fixture(scope="module")
def batch(drops, tmp_path_factory):
    """The whole folder as one batch through the CLI: table on stdout, JSON, CSV and the map."""
    out = tmp_path_factory.mktemp("out")
    argv = ["compare", str(drops / "perturbed"), "--backend", "native", "--plot", str(out / "map.png"),
            "--json", str(out / "c.json"), "--csv", str(out / "c.csv")]
    return main(argv), out


def _row(rows, lam, freq_hz, delay_ms, name=None):
    return next(r for r in rows if (r["lam"], r["freq_hz"], r["delay_ms"]) == (lam, freq_hz, delay_ms)
                and (name is None or name in r["drop"]))


def test_perturbed_drops_small_error_wrong_model_large(batch, capsys):
    rc, out = batch
    assert rc == 0
    doc = json.loads((out / "c.json").read_text())
    rows = [r for r in doc["rows"] if "exact_" not in r["drop"]]
    assert len(rows) == 5 and doc["threshold_pct"] == GOOD_PCT and "RMSE" in doc["definition"]
    for d in VIABLE:
        r = _row(rows, d["lam"], d["freq_hz"], d["delay_ms"])
        assert 0.1 < r["e_sim2real_pct"] < 3.0, r  # noise alone is 0.16 %; far below the 6 % threshold
        assert r["sim_viable"] and r["real_viable"] and r["cell"] == "good"
        assert r["e_sim2real_sq"] == pytest.approx((r["e_sim2real_pct"] / 100) ** 2)
        assert r["offset_s"] == 0.0 and not r["aligned"]
    failing = _row(rows, 0.0, 100.0, 50.0, "dc1")
    assert failing["cell"] == "failed_both"
    wrong = _row(rows, 0.0, 100.0, 50.0, "wrong_lam0")
    assert wrong["e_sim2real_pct"] > GOOD_PCT and not wrong["sim_viable"] and wrong["real_viable"]
    s = doc["summary"]  # with the four exact copies (3 good, 1 failed in both)
    assert (s["drops"], s["good"], s["failed_both"], s["disagree"], s["agree"]) == (9, 6, 2, 1, 8)
    with (out / "c.csv").open() as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 9 and float(table[0]["e_sim2real_pct"]) == pytest.approx(doc["rows"][0]["e_sim2real_pct"])
    assert (out / "map.png").stat().st_size > 10_000


def test_unperturbed_copy_scores_zero(batch):
    rows = [r for r in json.loads((batch[1] / "c.json").read_text())["rows"] if "exact_" in r["drop"]]
    assert len(rows) == len(DROPS)
    for r in rows:
        assert r["e_sim2real_pct"] < 0.01, r  # the same model: only the CSV's 0.1 µm rounding
        assert r["cell"] == ("failed_both" if r["lam"] == FAILING["lam"] else "good")


def test_align_recovers_the_recorder_offset(drops, batch, tmp_path):
    rows = [r for r in json.loads((batch[1] / "c.json").read_text())["rows"] if "exact_" not in r["drop"]]
    path = drops / "perturbed" / "lam0.67_100hz_20ms_dc1.csv"
    res = compare_measured(path, align=True, backend="native", plot_path=tmp_path / "t.png")
    assert res["aligned"] and res["offset_s"] == pytest.approx(TRUE_OFFSET_S, abs=3e-3)
    assert 0.1 < res["e_sim2real_pct"] < _row(rows, 0.67, 100.0, 20.0)["e_sim2real_pct"]
    assert (tmp_path / "t.png").is_file()


def test_definition_on_known_signals():
    t = np.linspace(0, 1, 201)
    h = 0.4 - 0.05 * np.sin(3 * t)
    err = e_sim2real(t, h + 0.0032, t, h, leg_length=0.32)  # a constant 3.2 mm = 1 % of 0.32 m
    assert err["e_sim2real_pct"] == pytest.approx(1.0) and err["e_sim2real_sq"] == pytest.approx(1e-4)
    assert err["rmse_m"] == pytest.approx(0.0032) and err["samples"] == 201
    t_sim = np.arange(0, 1.5, 1e-3)
    h_sim = 0.4 - 0.05 * np.sin(3 * t_sim)
    t_meas = np.arange(0, 1.2, 5e-3)
    assert best_offset(t_meas, np.interp(t_meas + 0.013, t_sim, h_sim), t_sim, h_sim, 0.32) == pytest.approx(0.013)


def test_measured_verdict_rules():
    cfg = make_config({})
    t = np.arange(0, 2.0, 5e-3)
    settled = 0.32 + 0.1 * np.exp(-t / 0.05) * np.cos(20 * t)
    assert judge_measured(t, settled, 2e-3, cfg)["viable"]
    ringing = 0.32 + 0.01 * np.cos(20 * t)
    assert judge_measured(t, ringing, 2e-3, cfg)["status"] == "not_settled"
    assert judge_measured(t, settled - 0.1, 2e-3, cfg)["status"] == "fell"


def test_hardware_preset():
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no delay or period of the hardware grid needs rounding
        cfg = make_config(PRESETS["hardware"])
        grid = flat_grid(cfg)
    assert cfg.grid_shape == (4, 5, 3, 1) and cfg.lam == (0.0, 0.37, 0.67, 1.0)
    assert set(grid.period_steps.tolist()) == {1, 10, 100}  # 1000, 100 and 10 Hz
    assert set(grid.delay_steps.tolist()) == {0, 10, 20, 30, 50}
    assert main(["sweep", "--preset", "hardware", "--dry-run", "--backend", "native"]) == 0


def test_manifests_load_like_the_folder(drops, tmp_path):
    folder, _ = load_drops(drops / "perturbed")
    toml, cfg = load_drops(drops / "perturbed" / "manifest.toml")
    key = lambda ds: sorted(tuple(d.point[k] for k in ("lam", "freq_hz", "delay_ms", "duty")) for d in ds)
    assert key(toml) == key([d for d in folder if "exact_" in d.name]) == key([type("D", (), {"point": d})
                                                                              for d in DROPS])
    assert len(folder) == 2 * len(DROPS) + 1
    assert cfg.duration_s == pytest.approx(1.2)
    sub = tmp_path / "sub"
    write_drop_set(sub, [{**VIABLE[0], "time_s": np.arange(0, 1.0, 0.01), "hip_height_m": np.full(100, 0.32)}],
                   manifest=None)
    (tmp_path / "m.csv").write_text("# duration_s = 1.5\nfile,lam,freq_hz,delay_ms,duty,viable\n"
                                    "sub/lam0.67_100hz_20ms_dc1.csv,0.67,100,20,1,false\n")
    (drop,), cfg = load_drops(tmp_path / "m.csv")
    assert drop.viable is False and drop.point["lam"] == 0.67 and cfg.duration_s == pytest.approx(1.5)
    assert math.isnan(drop.point["knee_damping_nms"])  # the MJCF's


def _bad_inputs(tmp):
    lines = [f"{0.01 * i:.2f},{0.42 - 0.0005 * i:.4f}" for i in range(120)]
    rows, short = "\n".join(lines), "\n".join(lines[:60])  # 1.19 s and 0.59 s of samples
    head = "# lam = 0.5\n# freq_hz = 100\n# delay_ms = 20\n# duty = 1\n"
    body = "time_s,hip_height_m\n" + rows
    good = tmp / "good.csv"
    good.write_text(head + "time_s,hip_height_m\n" + rows + "\n")

    def write(name, text):
        (tmp / name).write_text(text)
        return tmp / name

    (tmp / "empty").mkdir()
    toml = lambda body: write("m.toml", body)
    drop = '[[drop]]\nfile = "good.csv"\nlam = 0.5\nfreq_hz = 100\ndelay_ms = 20\nduty = 1\n'
    return [
        (lambda: write("a.csv", head + "time_s,height\n" + rows), {}, "column hip_height_m missing"),
        (lambda: write("a.csv", head.replace("0.5", "nan") + body), {}, "lam: 'nan' is not a finite"),
        (lambda: write("a.csv", head + body + "\n1.3,inf\n"), {}, "not a finite"),
        (lambda: write("a.csv", head.replace("0.5", "1.5") + body), {}, "lam: 1.5 is out of range"),
        (lambda: write("a.csv", head.replace("= 100", "= 2000") + body), {}, "freq_hz: 2000"),
        (lambda: write("a.csv", "# viable = maybe\n" + head + body), {}, "viable: 'maybe'"),
        (lambda: write("a.csv", head + "time_s,hip_height_m\n" + short), {}, "judging the landing"),
        (lambda: good, {"lam": 2.0}, "lam: 2.0 is out of range"),
        (lambda: toml(drop.replace("lam =", "lamda =")), {}, "lamda: unknown key; did you mean 'lam'"),
        (lambda: toml("sweeps = 1\n" + drop), {}, "sweeps: unknown key"),
        (lambda: toml(drop.replace("duty = 1\n", "")), {}, "duty missing"),
        (lambda: toml(drop.replace("good.csv", "gone.csv")), {}, "does not exist"),
        (lambda: toml(drop.replace("lam = 0.5", "lam = 0.7")), {}, "lam: 0.5 in its header but 0.7"),
        (lambda: toml(drop.replace("lam = 0.5", "lam = nan")), {}, "lam: nan is not a finite"),
        (lambda: toml("[settings]\nduration_s = 0.01\n" + drop), {}, "duration_s"),
        (lambda: toml(""), {}, "lists no drops"),
        (lambda: toml(drop), {"lam": 0.5}, "applies to one measured CSV"),
        (lambda: write("m.csv", "file,lam,freq_hz,delay_ms\ngood.csv,0.5,100,20\n"), {}, "column duty missing"),
        (lambda: write("m.csv", "file,lam,freq_hz,delay_ms,duty\ngood.csv,0.5,100,inf,1\n"), {},
         "delay_ms: 'inf' is not a finite"),
        (lambda: write("m.csv", "file,lam,freq_hz,delay_ms,duty,lamda\ngood.csv,0.5,100,20,1,1\n"), {},
         "lamda: unknown key"),
        (lambda: tmp / "empty", {}, "holds no .csv files"),
        (lambda: tmp / "nothing.csv", {}, "does not exist"),
    ]


def test_bad_input_is_one_error_naming_the_field_before_any_simulation(tmp_path, monkeypatch):
    def no_simulation(*a, **k):
        raise AssertionError("simulated before validating")

    monkeypatch.setattr(cmp, "run", no_simulation)
    for make, overrides, fragment in _bad_inputs(tmp_path):
        with pytest.raises(ConfigError, match=re.escape(fragment)):
            run_compare(make(), overrides, plot_path=None)
    with pytest.raises(ConfigError, match="not both"):
        run_compare(tmp_path / "good.csv", align=True, offset_s=0.01)
    # a shared setting given differently by two drops of a folder
    two = tmp_path / "two"
    base = (tmp_path / "good.csv").read_text()
    two.mkdir()
    (two / "a.csv").write_text("# duration_s = 1.5\n" + base)
    (two / "b.csv").write_text("# duration_s = 2.5\n" + base)
    with pytest.raises(ConfigError, match="duration_s: 1.5 for .* but 2.5 for"):
        run_compare(two)


def test_map_marks_classes_repeats_and_gaps(tmp_path):
    row = lambda lam, delay, e, sim, real: {"lam": lam, "delay_ms": delay, "freq_hz": 100.0, "duty": 1.0,
                                            "e_sim2real_pct": e, "sim_viable": sim, "real_viable": real,
                                            "cell": cmp.cell_of(sim, real, e)}
    rows = [row(0.0, 0.0, 1.0, True, True), row(0.0, 0.0, 2.0, True, True), row(0.0, 20.0, 9.0, False, False),
            row(1.0, 0.0, 7.5, True, True), row(1.0, 20.0, 3.0, True, False)] + [
        {**row(1.0, 0.0, 0.5, True, True), "freq_hz": 10.0}]
    assert [r["cell"] for r in rows[:5]] == ["good", "good", "failed_both", "viable_high_error", "disagree"]
    assert plot_map(rows, tmp_path / "m.png").stat().st_size > 5_000


@pytest.mark.parametrize("head,fragment", [("# lam = 1\n# lam = 0.5\n", "lam is given twice in the header"),
                                           ("# lam = 1\n", "a column is named twice")])
def test_a_key_or_column_given_twice_is_refused(tmp_path, head, fragment):
    from mjxsweep.studies.compare import read_measured

    columns = "time_s,hip_height_m" if "twice in the header" in fragment else "time_s,time_s,hip_height_m"
    rows = "\n".join(",".join([f"{0.001 * i:.3f}"] * columns.count(",") + ["0.4"]) for i in range(20))
    path = tmp_path / "m.csv"
    path.write_text(head + "# freq_hz = 1000\n# delay_ms = 0\n# duty = 1\n" + columns + "\n" + rows + "\n")
    with pytest.raises(ConfigError, match=fragment):
        read_measured(path)
