# ---
# jupyter:
#   jupytext:
#     formats: ipynb,py:percent
#     text_representation:
#       extension: .py
#       format_name: percent
#       format_version: '1.3'
#       jupytext_version: 1.19.8
#   kernelspec:
#     display_name: Python 3
#     language: python
#     name: python3
# ---

# %% [markdown]
# # Delay jitter against the spring fraction: how much passive compliance a jittery loop needs
#
# The paper's delay is one number. Here the delay of every sample is 30 ms ± J (uniform, in whole 1 ms steps) at
# 100 Hz, and each cell of a fine grid of J × λ gets N independently drawn drops. The question a designer asks: which
# spring fraction lands 95 % of drops at this jitter? That is λ*_0.95, the smallest λ from which every larger λ lands
# with probability at least 0.95, with its 95 % interval from the Wilson intervals of P(viable).
#
# J is a setting, not a grid axis, so each jitter level is one sweep (a λ axis × N samples). On a GPU the whole grid
# takes seconds; on a laptop CPU several minutes. Set `MJXSWEEP_NOTEBOOK_TINY=1` to run a tiny version (CI does).

# %%
import os

import matplotlib.pyplot as plt
import numpy as np

import mjxsweep
from mjxsweep.core.samples import lam_star_p

tiny = os.environ.get("MJXSWEEP_NOTEBOOK_TINY") == "1"
jitter_ms = [0.0, 5.0, 10.0] if tiny else [float(j) for j in range(0, 16)]
lam = [0.0, 0.5, 1.0] if tiny else [round(0.05 * i, 10) for i in range(21)]
samples = 4 if tiny else 96  # 96: enough for a Wilson lower end above 0.95 (73 is the least)
base = {"lam": lam, "delay_ms": [30.0], "freq_hz": [100.0], "duty": [1.0], "duration_s": 0.8 if tiny else 2.0,
        "seed": 7}

p_viable, lo, hi, settle = [], [], [], []
for j in jitter_ms:
    extra = {"delay_jitter_ms": j, "samples": samples} if j > 0 else {}
    res = mjxsweep.run(mjxsweep.make_config({**base, **extra}), progress=False)
    if j > 0:
        p = res.probabilities()
        p_viable.append(p["p_viable"][:, 0, 0, 0]); lo.append(p["p_viable_lo"][:, 0, 0, 0])
        hi.append(p["p_viable_hi"][:, 0, 0, 0]); settle.append(p["settling_q50_s"][:, 0, 0, 0])
    else:  # the deterministic loop: P(viable) is its verdict
        v = res["viable"][:, 0, 0, 0].astype(float)
        p_viable.append(v); lo.append(v); hi.append(v); settle.append(res["settling_time_s"][:, 0, 0, 0])
p_viable, lo, hi, settle = map(np.array, (p_viable, lo, hi, settle))  # (jitter, λ)
print(f"{len(jitter_ms)} jitter levels × {len(lam)} λ × {samples} drops on {res.device}, {res.backend}")

# %% [markdown]
# P(viable) over J × λ, and λ*_0.95 against J: the point estimate, and the band between the λ from which no larger
# λ is surely below 0.95 and the λ from which every larger λ surely reaches it.

# %%
star = lam_star_p(p_viable, np.array(lam), 0.95, axis=1)
band = lam_star_p(hi, np.array(lam), 0.95, axis=1), lam_star_p(lo, np.array(lam), 0.95, axis=1)
fig, (a, b) = plt.subplots(1, 2, figsize=(10, 3.8), layout="constrained")
mesh = a.pcolormesh(jitter_ms, lam, p_viable.T, cmap="cividis", vmin=0, vmax=1, shading="nearest")
a.contour(jitter_ms, lam, p_viable.T, levels=[0.95], colors="crimson")
a.set_xlabel("delay jitter ±J (ms), at 30 ms and 100 Hz")
a.set_ylabel(r"$\lambda$")
fig.colorbar(mesh, ax=a, label=f"P(viable), {samples} drops")
b.plot(jitter_ms, star, "o-", label=r"$\lambda^*_{0.95}$")
b.fill_between(jitter_ms, band[0], band[1], alpha=0.25, label="95 % interval")
b.set_xlabel("delay jitter ±J (ms)")
b.set_ylabel(r"$\lambda^*_{0.95}$")
b.set_ylim(-0.03, 1.03)
b.legend()
for j, s in zip(jitter_ms, star):
    print(f"J = {j:4.1f} ms: λ*_0.95 = {s:.2f}")
