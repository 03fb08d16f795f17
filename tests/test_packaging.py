"""The package as pip sees it: the sdist and the wheel built from the tracked files hold every file of the package
(every subpackage, the MJCF models and case files), so `pip install .` and a wheel both run."""

from __future__ import annotations

import subprocess
import sys
import tarfile
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _tracked() -> list[str]:
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], capture_output=True, text=True, cwd=ROOT)
    if out.returncode:
        pytest.skip("not a git checkout")
    return [f for f in out.stdout.split() if (ROOT / f).is_file()]


def test_the_sdist_and_the_wheel_hold_every_package_file(tmp_path):
    files = _tracked()
    src = tmp_path / "src"
    for f in files:  # a clean copy: no build/ or egg-info left over from an earlier build
        (src / f).parent.mkdir(parents=True, exist_ok=True)
        (src / f).write_bytes((ROOT / f).read_bytes())
    run = subprocess.run([sys.executable, "-m", "build", "-q", "--sdist", "--wheel", "--outdir", str(tmp_path / "dist"),
                          str(src)], capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    package = [f for f in files if f.startswith("mjxsweep/") and "__pycache__" not in f]
    sdist = next((tmp_path / "dist").glob("*.tar.gz"))
    with tarfile.open(sdist) as tf:
        in_sdist = {n.split("/", 1)[1] for n in tf.getnames() if "/" in n}
    wheel = next((tmp_path / "dist").glob("*.whl"))
    in_wheel = set(zipfile.ZipFile(wheel).namelist())
    assert not [f for f in package if f not in in_sdist], "files missing from the sdist"
    assert not [f for f in package if f not in in_wheel], "files missing from the wheel"
    assert any(f.endswith(".xml") for f in in_wheel) and any(f.endswith(".toml") for f in in_wheel)
    entry = [n for n in in_wheel if n.endswith("entry_points.txt")]
    text = zipfile.ZipFile(wheel).read(entry[0]).decode()
    assert "mjxsweep = mjxsweep.cli.entry:main" in text
