"""A robot from another installed package: a tiny package registers a robot through the `mjxsweep.robots` entry
point, is installed into a throwaway venv, and there the CLI and the API find it (and a broken entry beside it is
skipped with a warning, not fatal)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import venv

import h5py
import pytest

PYPROJECT = """
[build-system]
requires = ["setuptools>=68"]
build-backend = "setuptools.build_meta"

[project]
name = "tinybot"
version = "0.0.1"

[project.entry-points."mjxsweep.robots"]
tinybot = "tinybot:TinyBot"
broken = "tinybot:NoSuchRobot"
"""

MODULE = '''
"""A robot of another package: the leg's model under another name, heavier criteria."""
import dataclasses

from mjxsweep.core.config import Threshold
from mjxsweep.robots.leg import Leg


@dataclasses.dataclass(frozen=True)
class TinyBot(Leg):
    name = "tinybot"
    defaults = {"duration_s": 0.4, "final_window_s": 0.1, "max_settling_s": 0.3}
    thresholds = {"max_peak_grf_n": Threshold(100.0, 0.0, 1e4, "0 .. 1e4 N")}
'''


@pytest.fixture(scope="module")
def plugin_python(tmp_path_factory):
    """The python of a throwaway venv (sharing this environment's packages) with the tiny robot package installed."""
    root = tmp_path_factory.mktemp("plugin")
    pkg = root / "tinybot"
    pkg.mkdir()
    (pkg / "pyproject.toml").write_text(PYPROJECT)
    (pkg / "tinybot.py").write_text(textwrap.dedent(MODULE))
    env_dir = root / "venv"
    venv.create(env_dir, system_site_packages=True, with_pip=False)
    python = env_dir / "bin" / "python"
    # this environment's pip installs into the venv (--target would skip the entry points' metadata)
    subprocess.run([sys.executable, "-m", "pip", "--python", str(python), "install", "-q", "--no-deps",
                    str(pkg)], check=True, capture_output=True, timeout=300)
    return python, root


@pytest.mark.slow
def test_a_robot_of_another_package_is_found_by_the_api_and_the_cli(plugin_python):
    python, root = plugin_python
    env = {**os.environ, "JAX_PLATFORMS": "cpu"}
    api = subprocess.run([str(python), "-W", "always", "-c", textwrap.dedent("""
        import mjxsweep
        print(sorted(mjxsweep.ROBOTS))
        cfg = mjxsweep.robot_config({"lam": [1.0], "delay_ms": [0], "freq_hz": [1000], "duty": [1]}, "tinybot")
        print(cfg.duration_s, cfg.thresholds)
        res = mjxsweep.run(cfg, progress=False)
        print(res.provenance.robot, res["status"].shape)
        """)], capture_output=True, text=True, env=env, timeout=300)
    assert api.returncode == 0, api.stderr
    lines = api.stdout.splitlines()
    assert lines[0] == "['leg', 'quadruped', 'tinybot']"
    assert lines[1] == "0.4 {'max_peak_grf_n': 100.0}"  # the robot's defaults and its own threshold
    assert lines[2] == "tinybot (1, 1, 1, 1)"
    assert "robot plug-in 'broken'" in api.stderr  # skipped with a warning, the others still load

    out = root / "tiny.h5"
    cli = subprocess.run([str(python), "-m", "mjxsweep", "sweep", "--model", "tinybot", "--lam", "0.5,1",
                          "--delay-ms", "0", "--freq-hz", "1000", "--duty", "1", "--out", str(out), "--no-plots",
                          "--quiet"], capture_output=True, text=True, env=env, cwd=root, timeout=300)
    assert cli.returncode == 0, cli.stderr
    with h5py.File(out) as fh:
        assert fh.attrs["robot"] == "tinybot" and fh["viable"].shape == (2, 1, 1, 1)
