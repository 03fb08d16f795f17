"""Notebooks never rot: each jupytext percent script runs (tiny grid) and its paired .ipynb holds the same code."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).parent.parent / "notebooks").glob("*.py"))


def code_cells_py(path: Path) -> list[str]:
    cells, current, kind = [], [], None
    for line in path.read_text().splitlines():
        if line.startswith("# %%"):
            if kind == "code":
                cells.append("\n".join(current).strip())
            kind = "markdown" if "[markdown]" in line else "code"
            current = []
        elif kind is not None:
            current.append(line)
    if kind == "code":
        cells.append("\n".join(current).strip())
    return [c for c in cells if c]


def code_cells_ipynb(path: Path) -> list[str]:
    nb = json.loads(path.read_text())
    return [src.strip() for c in nb["cells"] if c["cell_type"] == "code" and (src := "".join(c["source"])).strip()]


@pytest.mark.parametrize("script", NOTEBOOKS, ids=lambda p: p.stem)
def test_paired_notebook_is_in_sync(script):
    pair = script.with_suffix(".ipynb")
    assert pair.is_file(), f"{pair.name} is missing: run `jupytext --sync {script.name}`"
    assert code_cells_ipynb(pair) == code_cells_py(script), f"{pair.name} is stale: run `jupytext --sync {script.name}`"


@pytest.mark.parametrize("script", [s if s.stem.startswith("02") else pytest.param(s, marks=pytest.mark.slow)
                                    for s in NOTEBOOKS], ids=lambda p: p.stem)  # default: the xarray one
def test_notebook_runs_on_a_tiny_grid(script, tmp_path):
    env = {**os.environ, "MJXSWEEP_NOTEBOOK_TINY": "1", "MPLBACKEND": "Agg"}
    proc = subprocess.run([sys.executable, str(script)], cwd=tmp_path, env=env, capture_output=True, text=True,
                          timeout=900)
    assert proc.returncode == 0, proc.stderr[-3000:]
