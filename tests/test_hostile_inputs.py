"""Every subcommand against input a user can type: exit 2, one line naming the field, no traceback, no file
left behind, an earlier good output untouched (in-process through the CLI's `main`)."""

import os

import pytest

from mjxsweep.cli.commands import main

TINY = ["--lam", "1", "--delay-ms", "0", "--freq-hz", "1000", "--duty", "1", "--duration", "0.3"]
CASES = [  # (subcommand and flags, a fragment the one line must contain)
    (["sweep", "--lam", "0:1:0"], "step > 0"),
    (["sweep", "--lam", "0,1.5"], "0 <= lam <= 1"),
    (["sweep", "--duty", "25"], "0.25 not 25"),
    (["sweep", "--lam", "0:1:0.001", "--delay-ms", "0:70:0.01", "--freq-hz", "1:1000:1"], "max_configs"),
    (["sweep", "--max-configs", "0"], "max_configs"),
    (["sweep", "--model", "quadruped", "--drop-height-m", "0.1"], "feet must start above the floor"),
    (["sweep", "--k-total", "0"], "0 < k_total"),
    (["sweep", "--freq-hz", "1e-7", "--dry-run"], "freq_hz: 1e-07 is out of range; allowed: 0.5 <= freq_hz"),
    (["sweep", "--freq-hz", "0.0001", "--duration", "600", "--dry-run"], "freq_hz: 0.0001 is out of range"),
    (["sweep", "--shard", "3/2"], "shard"),
    (["sweep", "--shard", "x"], "i/N"),
    (["sweep", "--n-devices", "5"], "n_devices"),
    (["sweep", "--out", "{tmp}", *TINY], "is a directory"),
    (["sweep", "--config", "{tmp}/missing.toml"], "does not exist"),
    (["sweep", "--out", "{tmp}/good.h5", *TINY], "already exists"),
    (["sweep", "--out", "{tmp}/good.h5", "--resume", *TINY[2:], "--lam", "0,1"], "a finished file of another config"),
    (["identify", "--out", "{tmp}/i.h5", "--map", "active_kd_nms,active_kd_nms"], "two different unknowns"),
    (["identify", "--out", "{tmp}/i.h5", "--map", "active_kd_nms,colour"], "two different unknowns"),
    (["boundary", "--tol", "0", "--dry-run"], "tol: 0.0 is out of range"),
    (["boundary", "--tol", "nan", "--dry-run"], "tol: nan is out of range"),
    (["boundary", "--prescan", "1", "--dry-run"], "prescan: 1 is out of range"),
    (["boundary", "--lam", "0.5", "--dry-run"], "single value"),
    (["boundary", "--along", "delay", "--delay-ms", "10", "--dry-run"], "single value"),
    (["boundary", "--lam", "0,1.5", "--dry-run"], "0 <= lam <= 1"),
    (["boundary", "--out", "{tmp}/good.h5", *TINY[2:], "--lam", "0,1"], "already exists"),
    (["plot", "{tmp}/good.h5", "--over", "{tmp}/good.h5"], "only a boundary file"),
    (["quadruped", "--cases", "{tmp}/missing.toml"], "does not exist"),
    (["quadruped", "--out", "{tmp}/good.h5"], "already exists"),
    (["analyze", "--out-dir", "{tmp}"], "already exists"),
    (["bench", "--json", "{tmp}/good.h5"], "already exists"),
    (["plot", "{tmp}/missing.h5"], "does not exist"),
    (["plot", "{tmp}/good.h5.txt"], "not an HDF5 file"),
    (["merge", "{tmp}/good.h5", "--out", "{tmp}/m.h5"], "not an mjxsweep shard file"),
    (["analyze", "--json", "--damping", "-1"], "damping"),
    (["analyze", "--json", "--at-freq-hz", "0"], "freq_hz"),
    (["analyze", "--out-dir", "{tmp}/a", "--dt", "1e-12"], "dt"),
    (["analyze", "--out-dir", "{tmp}/a", "--lam", "0:1:1e-6", "--delay-ms", "0:70:0.001"], "cells"),
    (["bench", "--batch", "0"], "batch"),
    (["bench", "--repeats", "0"], "repeats"),
    (["bench", "--duration", "-1"], "duration"),
    (["compare", "{tmp}/missing.csv"], "does not exist"),
    (["compare", "{tmp}/nan.csv"], "not a finite"),
    (["compare", "{tmp}/good.h5.txt"], "column time_s, hip_height_m missing"),
    (["compare", "{tmp}"], "nan.csv"),
    (["compare", "{tmp}", "--lam", "0.5"], "applies to one measured CSV"),
    (["compare", "{tmp}/nan.csv", "--align", "--offset", "0.01"], "not both"),
    (["compare", "{tmp}/missing.toml"], "does not exist"),
    (["compare", "{tmp}/nan.csv", "--json", "{tmp}"], "is a directory"),
    (["compare", "{tmp}/nan.csv", "--csv", "{tmp}/nan.csv"], "is one of the measured inputs"),
    (["compare", "{tmp}/nan.csv", "--json", "{tmp}/good.h5"], "already exists"),
    (["bench", "--chunk", "-1"], "chunk"),
    (["calibrate", "--target", "2"], "0 < target < 1"),
    (["calibrate", "--target", "0.6"], "no rest angle"),
]


@pytest.fixture(scope="module")
def workdir(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("hostile")
    assert main(["sweep", "--out", str(tmp / "good.h5"), *TINY, "--no-plots", "--quiet"]) == 0
    (tmp / "good.h5.txt").write_text("not a results file")
    (tmp / "analysis.h5").write_text("an earlier analysis")
    rows = "\n".join(f"{0.001 * i},{0.4 - 0.0001 * i}" for i in range(20))
    (tmp / "nan.csv").write_text("# lam = 1\n# freq_hz = 1000\n# delay_ms = 0\n# duty = 1\ntime_s,hip_height_m\n"
                                 + rows + "\n0.05,nan\n")
    return tmp


@pytest.mark.parametrize("argv,fragment", CASES, ids=lambda c: " ".join(c) if isinstance(c, list) else None)
def test_hostile_input_is_one_line_and_exit_2(argv, fragment, workdir, capsys):
    before = {p.name: p.stat().st_mtime_ns for p in workdir.iterdir()}
    argv = [a.replace("{tmp}", str(workdir)) for a in argv]
    if argv[0] == "sweep" and "--out" not in argv:
        argv += ["--dry-run"]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("mjxsweep: error: ") and err.count("\n") == 1, err
    assert fragment in err and "Traceback" not in err, err
    after = {p.name: p.stat().st_mtime_ns for p in workdir.iterdir()}
    assert after == before  # nothing new, the good output untouched


def test_help_shows_no_empty_defaults(capsys):
    with pytest.raises(SystemExit):
        main(["sweep", "--help"])
    text = capsys.readouterr().out
    assert "(default: None)" not in text and "(default: False)" not in text and "(default: auto)" in text


def test_a_bug_is_not_disguised_as_a_user_error(monkeypatch):
    import mjxsweep.cli.commands as cli

    monkeypatch.setattr(cli, "dry_run_report", lambda *a, **k: 1 / 0)
    with pytest.raises(ZeroDivisionError):
        main(["sweep", "--dry-run", *TINY])
    assert os.environ.get("JAX_PLATFORMS") == "cpu"


def test_a_bad_library_setting_in_the_environment_is_one_line(tmp_path):
    """tqdm reads TQDM_* when it is imported, so this runs the CLI as a user does, in a new process."""
    import subprocess
    import sys

    env = {**os.environ, "TQDM_MININTERVAL": "x"}
    proc = subprocess.run([sys.executable, "-m", "mjxsweep", "sweep", *TINY, "--out", str(tmp_path / "x.h5")],
                          capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert proc.stderr.startswith("mjxsweep: error: environment: TQDM_MININTERVAL='x'") and not list(tmp_path.iterdir())
