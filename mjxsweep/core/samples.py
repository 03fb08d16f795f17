"""Drops per cell -> probabilities: P(viable) with its Wilson interval, the settling time's mean and quantiles
(`reduce_samples`, jitted: on the device JAX runs on), and λ*_p along the λ axis (`lam_star_p`). Knows nothing of
MuJoCo or files.

A cell's N drops are its samples (the outermost grid dimension `sample`). The Wilson score interval of k viable
drops of N at z = 1.96 (95 %) is (p̂ + z²/2N ± z·√(p̂(1 − p̂)/N + z²/4N²)) / (1 + z²/N): it stays inside [0, 1] and
is not empty at k = 0 or k = N, as the normal approximation is.
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

Z_95 = 1.959963984540054  # the standard normal's 97.5 % quantile: a two-sided 95 % interval
QUANTILES = (0.05, 0.5, 0.95)  # settling-time quantiles the reduction stores, as settling_q05_s, _q50_s, _q95_s
SPECS = {  # name -> (units, description) of the reduced datasets
    "p_viable": ("1", "share of the cell's drops that are viable (P(viable), the point estimate)"),
    "p_viable_lo": ("1", "lower end of P(viable)'s Wilson 95 % interval"),
    "p_viable_hi": ("1", "upper end of P(viable)'s Wilson 95 % interval"),
    "n_viable": ("1", "viable drops of the cell"),
    "settling_mean_s": ("s", "mean settling time of the cell's drops that settled (nan: none did)"),
    **{f"settling_q{round(q * 100):02d}_s": ("s", f"the {q:.0%} quantile of the settling time over all of the cell's drops"
                                                  + " (inf: more drops than that never settled; diverged drops count "
                                                  "as never settled)") for q in QUANTILES},
}


def wilson(k, n, z: float = Z_95, xp=jnp):
    """The Wilson score interval (lo, hi) of k successes in n trials (arrays; n > 0); NumPy or JAX."""
    p = k / n
    z2 = z * z
    centre = (p + z2 / (2 * n)) / (1 + z2 / n)
    half = z * xp.sqrt(p * (1 - p) / n + z2 / (4 * n * n)) / (1 + z2 / n)
    lo = xp.where(k <= 0, 0.0, xp.clip(centre - half, 0.0, p))  # exact at the ends, whatever the rounding
    return lo, xp.where(k >= n, 1.0, xp.clip(centre + half, p, 1.0))


@functools.partial(jax.jit, static_argnames=("quantiles",))
def reduce_samples(viable: jax.Array, settling_s: jax.Array, quantiles: tuple[float, ...] = QUANTILES
                   ) -> dict[str, jax.Array]:
    """Per cell, from its N drops along axis 0 (viable (N, ...) bool, settling_s (N, ...), inf where never settled,
    nan where diverged): P(viable), its Wilson interval, the number viable, the mean settling time of the drops that
    settled and the settling time's quantiles over all drops (SPECS)."""
    n = viable.shape[0]
    k = viable.sum(axis=0).astype(jnp.float32)
    lo, hi = wilson(k, n)
    settling = jnp.where(jnp.isnan(settling_s), jnp.inf, settling_s).astype(jnp.float32)
    settled = jnp.isfinite(settling)
    count = settled.sum(axis=0)
    mean = jnp.where(count > 0, jnp.where(settled, settling, 0.0).sum(axis=0) / jnp.maximum(count, 1), jnp.nan)
    ordered = jnp.sort(settling, axis=0)  # the lower empirical quantile: the ⌈qN⌉-th smallest drop
    quant = {f"settling_q{round(q * 100):02d}_s": ordered[max(0, int(np.ceil(q * n)) - 1)] for q in quantiles}
    return {"p_viable": k / n, "p_viable_lo": lo, "p_viable_hi": hi, "n_viable": k.astype(jnp.int32),
            "settling_mean_s": mean.astype(jnp.float32), **quant}


def reduce_metrics(metrics: dict[str, np.ndarray], shape: tuple[int, ...]) -> dict[str, np.ndarray]:
    """`reduce_samples` of flat per-drop metrics (C order over `shape`, the sample first) -> NumPy of shape[1:]."""
    viable = np.asarray(metrics["viable"], bool).reshape(shape)
    settling = np.asarray(metrics["settling_time_s"], np.float32).reshape(shape)
    return {k: np.asarray(v) for k, v in reduce_samples(viable, settling).items()}


def lowest_from_which_all(values: np.ndarray, ok: np.ndarray, axis: int = 0) -> np.ndarray:
    """The smallest of `values` (ascending, along `axis` of `ok`) such that `ok` holds there and at every larger
    value, e.g. the smallest λ from which every λ lands; NaN where `ok` fails at the largest value."""
    ok = np.asarray(ok, bool)
    above = np.flip(np.logical_and.accumulate(np.flip(ok, axis), axis), axis)
    return np.where(above.any(axis), np.asarray(values)[np.argmax(above, axis)], np.nan)


REACH_TOL = 1e-6  # below the spacing 1/N of shares k/N (N <= 10^5), above float32's rounding of them


def reaches(p: np.ndarray, prob: float) -> np.ndarray:
    """p ≥ prob for probabilities as files store them (float32): a share k/N equal to prob counts as reaching it,
    as the boundary search's float64 k/N ≥ prob does."""
    return np.asarray(p, np.float64) >= prob - REACH_TOL


def lam_star_p(p: np.ndarray, lam: np.ndarray, prob: float, axis: int = 0) -> np.ndarray:
    """λ*_p along `axis` of p (P(viable), or an end of its interval, over the λ values `lam` in ascending order):
    the smallest λ from which every larger λ lands with probability ≥ prob (`reaches`); nan where the largest λ
    does not."""
    if np.any(np.diff(np.asarray(lam, float)) <= 0):
        raise ValueError("lam: the values must be ascending")
    return lowest_from_which_all(np.asarray(lam, float), reaches(p, prob), axis)
