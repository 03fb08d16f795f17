"""The command line and the results file: validation before compile, atomic output, resume after a kill."""

import json
import os
import re
import signal
import subprocess
import sys
import threading

import h5py
import numpy as np
import pytest

from mjxsweep.cli.commands import main

TINY = ["--lam", "0,0.5,1", "--delay-ms", "0,40", "--freq-hz", "100,1000", "--duty", "1", "--duration", "0.8"]


@pytest.fixture(scope="session", autouse=True)
def private_compile_cache(tmp_path_factory):
    # The CLI's persistent compilation cache, kept inside the test session (it also makes reruns fast).
    os.environ["MJXSWEEP_CACHE_DIR"] = str(tmp_path_factory.mktemp("jax_cache"))


def run_cli(*args, env=None, check=True):
    proc = subprocess.run([sys.executable, "-m", "mjxsweep", *args], capture_output=True, text=True,
                          env={**os.environ, **(env or {})}, timeout=600)
    if check and proc.returncode != 0:
        raise AssertionError(f"exit {proc.returncode}\n{proc.stdout}\n{proc.stderr}")
    return proc


def kill_after_first_chunk(*args):
    """Run the CLI and SIGKILL it from outside as soon as its progress bar shows a finished chunk (right after the
    chunk was written: the next write is a whole chunk's simulation away). Returns the exit status."""
    proc = subprocess.Popen([sys.executable, "-m", "mjxsweep", *args], stderr=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            env={**os.environ, "TQDM_MININTERVAL": "0"})
    seen = []

    def watch():
        text = ""
        while (c := proc.stderr.read(1)):
            text += c.decode(errors="replace")
            m = re.findall(r"\b(\d+)/(\d+) \[", text[-80:])
            if m and 0 < int(m[-1][0]) < int(m[-1][1]) and not seen:
                seen.append(m[-1])
                os.kill(proc.pid, signal.SIGKILL)

    t = threading.Thread(target=watch)
    t.start()
    code = proc.wait(timeout=600)
    t.join()
    assert seen, "the sweep finished before it could be killed"
    return code


@pytest.mark.parametrize("flags,field,fragment", [
    (["--lam", "0,1.5"], "lam", "0 <= lam <= 1"),
    (["--delay-ms=-5,0"], "delay_ms", "0 <= delay_ms"),
    (["--delay-ms", "nan"], "delay_ms", "finite"),
    (["--freq-hz", "0"], "freq_hz", "0 < freq_hz"),
    (["--freq-hz", "2000"], "freq_hz", "physics rate"),
    (["--duty", "25"], "duty", "0.25 not 25"),
    (["--duty", "0"], "duty", "0 < duty"),
    (["--lam", ""], "lam", "empty"),
    (["--lam", "a:b"], "lam", "cannot parse"),
    (["--duration=-1"], "duration_s", "0.1 .. 600"),
    (["--delay-ms", "0,2500"], "delay_ms", "1000"),
])
def test_bad_flags_give_one_line_and_exit_2(flags, field, fragment, capsys, tmp_path):
    assert main(["sweep", *flags, "--out", str(tmp_path / "x.h5")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and field in err and fragment in err, err
    assert "Traceback" not in err


def test_toml_config_unknown_key_suggests(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("lamda = [0.0, 1.0]\n")
    assert main(["sweep", "--config", str(cfg), "--out", str(tmp_path / "x.h5")]) == 2
    assert "did you mean 'lam'" in capsys.readouterr().err


def test_toml_bad_value_and_malformed_file(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("duty = [0.5, 1.5]\n")
    assert main(["sweep", "--config", str(cfg)]) == 2
    assert "duty" in capsys.readouterr().err
    cfg.write_text("duty = [0.5, \n")
    assert main(["sweep", "--config", str(cfg)]) == 2
    assert "not valid TOML" in capsys.readouterr().err


def test_missing_model_file(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text('model = "nowhere.xml"\n')
    assert main(["sweep", "--config", str(cfg)]) == 2
    assert "model" in capsys.readouterr().err


def test_unwritable_output_is_refused_before_compile(tmp_path, capsys):
    (tmp_path / "file").write_text("x")
    assert main(["sweep", "--out", str(tmp_path / "file" / "out.h5")]) == 2
    assert "out:" in capsys.readouterr().err


def test_existing_foreign_file_is_not_overwritten(tmp_path, capsys):
    out = tmp_path / "leg.h5"
    out.write_text("not mine")
    assert main(["sweep", *TINY, "--out", str(out)]) == 2
    assert "not an HDF5 file" in capsys.readouterr().err and out.read_text() == "not mine"


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("cli") / "leg.h5"
    proc = run_cli("sweep", *TINY, "--out", str(out), "--chunk", "4")
    return out, proc


def test_sweep_command_writes_file_figures_and_summary(cli_run):
    out, proc = cli_run
    assert out.is_file() and not out.with_name(out.name + ".partial").exists()
    assert not out.with_name(out.name + ".tmp").exists()
    for suffix in ("_map.png", "_panels.png", "_trajectories.png"):
        assert out.with_name(out.stem + suffix).is_file()
    assert "12 configurations" in proc.stdout and "viable share" in proc.stdout and "compile" in proc.stdout


def test_file_layout_and_xarray(cli_run):
    xr = pytest.importorskip("xarray")
    out, _ = cli_run
    with xr.open_dataset(out, engine="h5netcdf") as ds:
        assert ds["viable"].dims == ("lam", "delay_s", "freq_hz", "duty")
        assert ds["viable"].dtype == bool
        np.testing.assert_allclose(ds["delay_s"].values, [0.0, 0.04])
        assert ds["settling_time_s"].attrs["units"] == "s"
        assert json.loads(ds["status"].attrs["codes"])["3"] == "diverged"
        cfg = json.loads(ds.attrs["config"])
        assert cfg["lam"] == [0.0, 0.5, 1.0]
        assert "jax" in json.loads(ds.attrs["versions"]) and "compile_s" in json.loads(ds.attrs["timings"])
    with h5py.File(out) as fh:
        assert fh["viable"].dims[1][0].name == "/delay_s"
        assert fh["reference"].attrs["final_height_m"] > 0.3


def test_plot_command_redraws(cli_run, tmp_path, capsys):
    out, _ = cli_run
    assert main(["plot", str(out), "--out-dir", str(tmp_path)]) == 0
    assert len(list(tmp_path.glob("*.png"))) == 3, capsys.readouterr().out


def assert_same_file(a_path, b_path):
    with h5py.File(a_path) as a, h5py.File(b_path) as b:
        assert a.attrs["config_digest"] == b.attrs["config_digest"]
        for name, ds in a.items():
            if isinstance(ds, h5py.Dataset):
                np.testing.assert_array_equal(ds[...], b[name][...], err_msg=name)
        np.testing.assert_array_equal(a["trajectories/hip_height_m"][...], b["trajectories/hip_height_m"][...])


@pytest.mark.parametrize("robot", [pytest.param(r, marks=pytest.mark.slow) for r in ("leg", "quadruped")])  # default: kill tests in test_crash_safety.py
def test_resume_after_a_kill_gives_an_identical_file(robot, tmp_path):
    grid = TINY if robot == "leg" else ["--model", "quadruped", "--lam", "0,1", "--delay-ms", "0,20", "--freq-hz",
                                        "100,1000", "--duty", "1", "--duration", "0.6"]
    full, out = tmp_path / "full.h5", tmp_path / "x.h5"
    run_cli("sweep", *grid, "--out", str(full), "--chunk", "2", "--no-plots")
    assert kill_after_first_chunk("sweep", *grid, "--out", str(out), "--chunk", "2", "--no-plots") == -9
    assert not out.exists()
    partial = out.with_name(out.name + ".partial")
    assert (partial / "meta.json").is_file() and list(partial.glob("chunk-*.npz"))
    resumed = run_cli("sweep", *grid, "--out", str(out), "--chunk", "2", "--resume", "--no-plots")
    assert "configurations" in resumed.stdout
    assert_same_file(full, out)


def test_resume_refuses_other_config(tmp_path, capsys):
    from mjxsweep.cli.commands import _config_from_args, build_parser
    from mjxsweep.robots import get_robot
    from mjxsweep.storage.chunkstore import ChunkStore

    out = tmp_path / "leg.h5"
    config = _config_from_args(build_parser().parse_args(["sweep", *TINY]))  # the partial of `sweep TINY`
    ChunkStore(out, config, resume=False, force=False, backend="native", robot=get_robot("leg")).close()
    other = [*TINY[:-1], "0.9"]  # another duration: another grid's results
    assert main(["sweep", *other, "--out", str(out), "--resume"]) == 2
    assert "was made with another config" in capsys.readouterr().err


def test_rounded_frequency_warns_with_the_value_it_became():
    with pytest.warns(UserWarning, match=r"freq_hz: 300 Hz .* rounded to 3 steps = 333.333 Hz"):
        assert main(["sweep", "--freq-hz", "300", "--lam", "1", "--delay-ms", "0", "--duty", "1", "--dry-run"]) == 0
    proc = run_cli("sweep", "--freq-hz", "300", "--delay-ms", "0.5", "--lam", "1", "--duty", "1", "--dry-run")
    assert "warning: freq_hz: 300 Hz" in proc.stderr and "warning: delay_ms: 0.5 ms" in proc.stderr


def test_dry_run_prints_plan_and_estimate(capsys):
    assert main(["sweep", "--dry-run", "--preset", "dense"]) == 0
    out = capsys.readouterr().out
    assert "1075650 configurations" in out and "chunks" in out and "estimate" in out and "MiB" in out


@pytest.mark.parametrize("given,expected", [(None, "false"), ("true", "true")])
def test_cli_turns_gpu_preallocation_off_unless_set(given, expected, monkeypatch):
    # Preallocation took 0.9 s of every GPU rerun (BENCHMARKS.md); a user's own setting is kept.
    monkeypatch.delenv("XLA_PYTHON_CLIENT_PREALLOCATE", raising=False)
    if given is not None:
        monkeypatch.setenv("XLA_PYTHON_CLIENT_PREALLOCATE", given)
    assert main(["sweep", "--lam", "1", "--delay-ms", "0", "--freq-hz", "1000", "--duty", "1", "--dry-run"]) == 0
    assert os.environ["XLA_PYTHON_CLIENT_PREALLOCATE"] == expected
