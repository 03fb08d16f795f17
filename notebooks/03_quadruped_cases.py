# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # The paper's seven quadruped cases
#
# One batch (through the sweep engine, on MJX) of seven 10 s drops of the 2 kg Solo-8-style quadruped (the case file is data:
# `mjxsweep/models/quadruped_cases.toml`). Our verdicts against the paper's, the metrics behind them, and the
# base trajectories. `MJXSWEEP_NOTEBOOK_TINY=1` shortens the drops to 1.2 s (CI); verdicts then mean little.

# %%
import os
import tempfile
from pathlib import Path

import h5py
import matplotlib.pyplot as plt

from mjxsweep.studies.cases import default_cases_path, format_case_table, run_cases

tiny = os.environ.get("MJXSWEEP_NOTEBOOK_TINY") == "1"
cases = default_cases_path()
workdir = Path(tempfile.mkdtemp())
if tiny:
    text = cases.read_text().replace("duration_s = 10.0", "duration_s = 1.2").replace(
        "snapshot_s = [0.0, 4.0, 10.0]", "snapshot_s = [0.0, 0.6, 1.2]").replace(
        "max_settling_s = 5.0", "max_settling_s = 0.6")
    cases = workdir / "cases_tiny.toml"
    cases.write_text(text)
result = run_cases(cases, workdir / "quadruped_cases.h5", images=not tiny)
print(format_case_table(result))
print(result["timings"])

# %% [markdown]
# The file has a `case` axis and the leg file's metric names where they apply.

# %%
with h5py.File(result["path"]) as fh:
    print(sorted(fh.keys()))
    print("viable:", fh["viable"][...], "paper:", fh["paper_success"][...])

# %%
for fig_path in result["figures"][:2]:
    img = plt.imread(fig_path)
    plt.figure(figsize=(8, 5))
    plt.imshow(img)
    plt.axis("off")
plt.show()
