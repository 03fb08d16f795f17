"""Check the paper's headline statements on a finished single-leg sweep (the default grid).

Usage: python scripts/headline.py outputs/leg_sweep.h5
"""

import sys

import numpy as np

from mjxsweep.analysis.claims import leg_claims
from mjxsweep.storage.results import read_results


def main(path: str) -> None:
    data = read_results(path)
    ax = data["axes"]
    viable = data["metrics"]["viable"].astype(bool)
    lam, delay_ms, freq, duty = ax["lam"], ax["delay_s"] * 1e3, ax["freq_hz"], ax["duty"]
    f1k = int(np.argmax(freq))
    print(f"λ = 0 at {freq[f1k]:g} Hz, viable by delay (ms) {delay_ms.tolist()}:")
    for j, d in enumerate(duty):
        print(f"  duty {d:.2f}: {viable[0, :, f1k, j].astype(int).tolist()}")
    claims = leg_claims(viable, lam, delay_ms, freq)
    print(f"claim 1: at 1 kHz λ = 0 fails for every delay ≥ 30 ms: {claims['active_fails_from_30ms']}")
    first_fail = delay_ms[np.argmax(~viable[0, :, f1k, -1])] if (~viable[0, :, f1k, -1]).any() else None
    print(f"         first failing delay at 1 kHz, duty 100 %: {first_fail} ms")
    hi, d60 = lam >= 0.7 - 1e-9, delay_ms <= 60 + 1e-9
    ok = claims["hybrid_lands_to_60ms"]
    print(f"claim 2: λ ≥ 0.7 lands for every delay ≤ 60 ms at every frequency and duty: {ok}")
    if not ok:
        bad = np.argwhere(~viable[np.ix_(hi, d60)])
        print("         failures (λ, delay, f, duty):", [(lam[hi][a], delay_ms[d60][b], freq[c], duty[e]) for a, b, c, e in bad][:20])
    robust = [lam[i] for i in range(lam.size) if viable[i:, d60].all()]
    print(f"smallest λ with every λ above it viable at all delays ≤ 60 ms, frequencies, duties: {robust[0] if robust else None}")
    for k, f in enumerate(freq):
        row = []
        for j, d in enumerate(duty):
            r = [lam[i] for i in range(lam.size) if viable[i:, d60, k, j].all()]
            row.append(f"DC {d:.0%}: {r[0] if r else '-'}")
        print(f"  {f:6g} Hz  " + ", ".join(row))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "outputs/leg_sweep.h5")
