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
# **The fast path: search the boundary, do not grid it.** `mjxsweep.studies.boundary` pre-scans every delay column at 11 λ
# values, then bisects every bracket of every column in one batch per round, on the lattice λ = 0, 0.001, … 1: the
# smallest λ from which the leg lands, per delay, exactly as a grid at step 0.001 would give it where the verdict
# changes once inside a bracket, from a few percent of that grid's simulations (71 delays: about 1.5 % of 71 071).
#
# Below it, the fine grid (λ step 0.01 × delay step 1 ms: 101 × 71 = 7171 drops) as an independent check of the
# whole map. On a GPU both take seconds; on a laptop CPU the search takes well under a minute, the grid a few.
# Set `MJXSWEEP_NOTEBOOK_TINY=1` to run a tiny version (that is what CI does).

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import mjxsweep
from mjxsweep.studies.boundary_plots import analytic_star
from mjxsweep.analysis.link import analytic_viable, leg_pendulum
from mjxsweep.plots.maps import draw_map

tiny = os.environ.get("MJXSWEEP_NOTEBOOK_TINY") == "1"
delay_ms = np.arange(0, 71, 35 if tiny else 1.0)
duration_s = 0.8 if tiny else 2.0
bcfg = mjxsweep.make_config({"lam": [0.0, 1.0], "delay_ms": delay_ms.tolist(), "freq_hz": [1000.0], "duty": [1.0],
                             "duration_s": duration_s})
search = mjxsweep.make_search(bcfg, tol=0.05 if tiny else 0.001, prescan=5 if tiny else 11)
found = mjxsweep.search_boundary(search, backend="auto", progress=not tiny)
s = found["stats"]
print(f"{s['n_simulations']} simulations ({search.grid_equivalent} for a grid at step {search.tol:g}) in "
      f"{s['wall_s']:.1f} s on {found['device']}, {found['backend']}")
lam_star = found["star"][:, 0, 0]
analytic = analytic_star({"axes": {"delay_s": delay_ms * 1e-3, "freq_hz": np.array([1000.0]),
                                   "duty": np.array([1.0])}, "config": bcfg.to_dict(), "along": "lam"})[:, 0, 0]

# %%
fig, ax = plt.subplots(figsize=(7, 4), constrained_layout=True)
ax.plot(delay_ms, lam_star, "k-o", ms=2.5, label=f"simulated λ* (tol {search.tol:g})")
ax.plot(delay_ms, analytic, "--", color="crimson", label="linearised leg: stable from")
ax.set_xlabel("delay (ms)")
ax.set_ylabel("smallest λ from which every λ lands")
ax.set_title("1 kHz, duty 100 %: the boundary, searched")
ax.legend()
plt.show()

# %% [markdown]
# ## The whole map, gridded

# %%
lam = np.round(np.arange(0, 1.0001, 0.25 if tiny else 0.01), 2)
cfg = mjxsweep.make_config({"lam": lam.tolist(), "delay_ms": delay_ms.tolist(), "freq_hz": [1000.0], "duty": [1.0],
                            "duration_s": duration_s})
res = mjxsweep.run_sweep(cfg, backend="auto", progress=not tiny)
print(res.device, res.backend, res.timings)
viable_grid = res.metrics["viable"].reshape(lam.size, delay_ms.size).astype(bool)
above = np.flip(np.logical_and.accumulate(np.flip(viable_grid, 0), 0), 0)
grid_star = np.where(above.any(0), lam[np.argmax(above, 0)], np.nan)
step = lam[1] - lam[0]
inside = (np.isnan(grid_star) & np.isnan(lam_star)) | ((lam_star <= grid_star + 1e-6) & (lam_star > grid_star - step - 1e-6))
print(f"searched λ* inside the grid's bracketing step in {inside.sum()} of {inside.size} delays")

# %% [markdown]
# The analytic side: the leg linearised at its standing equilibrium (`mjxsweep.analysis.link.leg_pendulum`), its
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
ax.plot(delay_ms, lam_star, "w-", lw=1.5, label="searched λ*")
ax.legend(loc="upper left", fontsize=8)
fig.colorbar(mesh, label="settling time (s)")
ax.set_xlabel("delay (ms)")
ax.set_ylabel("λ")
ax.set_title("1 kHz: simulated (colour/grey), searched λ* (white), analytic (red dashed), response (orange)",
             fontsize=9)
plt.show()
