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
# # Load any results file with xarray and slice it
#
# Every mjxsweep file has its axes as HDF5 dimension scales, so xarray (engine `h5netcdf`) sees labelled
# dimensions. This notebook uses `outputs/leg_sweep.h5` when it exists, or makes a small file first.
# Set `MJXSWEEP_NOTEBOOK_TINY=1` for the tiny version CI runs.

# %%
import json
import os
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import xarray as xr

import mjxsweep

tiny = os.environ.get("MJXSWEEP_NOTEBOOK_TINY") == "1"
path = Path("outputs/leg_sweep.h5")
if tiny or not path.exists():
    path = Path(tempfile.mkdtemp()) / "leg_small.h5"
    cfg = mjxsweep.make_config({"lam": [0.0, 0.5, 0.7, 1.0], "delay_ms": [0.0, 20.0, 40.0], "freq_hz": [50.0, 1000.0],
                                "duty": [0.5, 1.0], "duration_s": 0.8 if tiny else 2.0})
    mjxsweep.sweep_to_file(cfg, path, backend="auto", progress=False)
ds = xr.open_dataset(path, engine="h5netcdf")
ds

# %% [markdown]
# Label-based slicing: the share of viable landings per λ at the highest rate, and one configuration's metrics.

# %%
top = ds.sel(freq_hz=ds.freq_hz.max(), duty=ds.duty.max())
print(top["viable"].mean("delay_s").to_series())
print(ds.sel(lam=0.5, delay_s=0.02, method="nearest").isel(freq_hz=-1, duty=-1)[["settling_time_s", "final_height_m",
                                                                                 "peak_motor_torque_nm", "status"]])
print("provenance:", json.loads(ds.attrs["versions"]), ds.attrs["device"])

# %%
top["settling_time_s"].where(top["viable"]).plot(x="delay_s", y="lam")
plt.title("settling time of viable landings (s)")
plt.show()
