"""The paper's single-leg claims as functions of a viability map (lam × delay × freq × duty), so that every
command checks them the same way (scripts/headline.py, `mjxsweep identify`)."""

from __future__ import annotations

import numpy as np

TOL = 1e-9


def leg_claims(viable: np.ndarray, lam: np.ndarray, delay_ms: np.ndarray, freq_hz: np.ndarray) -> dict[str, bool]:
    """The two headline claims on a viability array of shape (lam, delay, freq, duty):

    - `active_fails_from_30ms`: at the highest rate (1 kHz), λ = 0 fails for every delay ≥ 30 ms and every duty;
    - `hybrid_lands_to_60ms`: every λ ≥ 0.7 lands with every delay ≤ 60 ms at every rate and duty.
    A claim whose cells are absent from the grid (no λ = 0, no delay ≥ 30 ms, ...) is False."""
    viable = np.asarray(viable, bool)
    lam, delay_ms, freq_hz = (np.asarray(x, float) for x in (lam, delay_ms, freq_hz))
    zero, late, top = lam <= TOL, delay_ms >= 30 - TOL, int(np.argmax(freq_hz))
    hi, early = lam >= 0.7 - TOL, delay_ms <= 60 + TOL
    c1 = bool(zero.any() and late.any() and not viable[np.ix_(zero, late)][:, :, top, :].any())
    c2 = bool(hi.any() and early.any() and viable[np.ix_(hi, early)].all())
    return {"active_fails_from_30ms": c1, "hybrid_lands_to_60ms": c2}
