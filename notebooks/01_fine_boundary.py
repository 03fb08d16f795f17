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
# # The stability boundary at 1 kHz, finely resolved, against the analytic prediction
#
# A λ step of 0.01 and a delay step of 1 ms at one control rate (1 kHz, duty 100 %): 101 × 71 = 7171 drops.
# On a GPU this takes seconds; on a laptop CPU about a minute with the MuJoCo C backend.
# Set `MJXSWEEP_NOTEBOOK_TINY=1` to run a tiny version (that is what CI does).

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import mjxsweep
from mjxsweep.link import analytic_viable, leg_pendulum
from mjxsweep.plots import draw_map

tiny = os.environ.get("MJXSWEEP_NOTEBOOK_TINY") == "1"
lam = np.round(np.arange(0, 1.0001, 0.25 if tiny else 0.01), 2)
delay_ms = np.arange(0, 71, 35 if tiny else 1.0)
cfg = mjxsweep.make_config({"lam": lam.tolist(), "delay_ms": delay_ms.tolist(), "freq_hz": [1000.0], "duty": [1.0],
                            "duration_s": 0.8 if tiny else 2.0})
res = mjxsweep.run_sweep(cfg, backend="auto", progress=not tiny)
print(res.device, res.backend, res.timings)

# %% [markdown]
# The analytic side: the leg linearised at its standing equilibrium (`mjxsweep.link.leg_pendulum`), its
# sampled-data stability on the same grid, and the stricter "response" criterion (the linear leg scored by the
# simulation's own settling-time and height rules).

# %%
data = {"axes": {"lam": lam, "delay_s": delay_ms * 1e-3, "freq_hz": np.array([1000.0]), "duty": np.array([1.0])},
        "metrics": {k: v.reshape(cfg.grid_shape) for k, v in res.metrics.items()}, "config": cfg.to_dict(),
        "reference": {"metrics": res.reference}}
print(leg_pendulum(cfg))
stable = analytic_viable(data, "stable")
response = analytic_viable(data, "response")
viable = data["metrics"]["viable"]
print(f"agreement with the simulation: stable {np.mean(stable == viable):.1%}, response {np.mean(response == viable):.1%}")

# %%
fig, ax = plt.subplots(figsize=(7, 5), constrained_layout=True)
mesh = draw_map(ax, delay_ms, lam, data["metrics"]["settling_time_s"][:, :, 0, 0], viable[:, :, 0, 0], vmax=0.7,
                boundary=stable[:, :, 0, 0])
if lam.size > 1 and delay_ms.size > 1:
    ax.contour(delay_ms, lam, response[:, :, 0, 0].astype(float), levels=[0.5], colors="orange", linewidths=1.2)
fig.colorbar(mesh, label="settling time (s)")
ax.set_xlabel("delay (ms)")
ax.set_ylabel("λ")
ax.set_title("1 kHz: simulated (colour/grey), analytic stability (red dashed), linear response (orange)")
plt.show()
