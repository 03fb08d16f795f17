"""The share of time the motor is on under the timing rule with delay jitter, computed from the rule alone (plain
NumPy, no simulation): sample k is taken at step k·P, arrives at k·P + max(0, D + j_k) with j_k uniform on −J .. J
steps; the newest arrived sample takes over, and the torque is on for A steps from its arrival (docs/robustness.md).

    python benchmarks/jitter_active_share.py
"""

import numpy as np


def active_share(period: int, window: int, jitter: int, delay: int = 20, steps: int = 200_000, seed: int = 0) -> float:
    rng = np.random.default_rng(seed)
    k = np.arange(steps // period)
    arrival = k * period + np.maximum(delay + rng.integers(-jitter, jitter + 1, k.size), 0)
    order = np.lexsort((k, arrival))  # by arrival step, then sample index
    takes = arrival[order][np.maximum.accumulate(k[order]) == k[order]]  # newer than every sample arrived before
    on = np.zeros(steps + delay + jitter + window, bool)
    for t in np.unique(takes):
        on[t:t + window] = True
    return float(on[delay + jitter + 50:steps].mean())


if __name__ == "__main__":
    for period, window, jitter in ((1, 1, 0), (1, 1, 1), (1, 1, 2), (1, 1, 5), (1, 1, 10), (4, 4, 5), (10, 10, 5),
                                   (10, 5, 5)):
        print(f"period {period:2d} ms, window {window:2d} ms, jitter ±{jitter:2d} ms: the motor is on "
              f"{active_share(period, window, jitter):.1%} of the time")
