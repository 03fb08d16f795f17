"""Two results files of one grid, cell by cell: where their verdicts differ, and which of those sit at a threshold."""

from __future__ import annotations

from typing import Any

import numpy as np

GRID_AXES = ("lam", "delay_s", "freq_hz", "duty")


def differing_cells(a: dict[str, Any], b: dict[str, Any], settle_margin: float = 0.02, height_margin: float = 1e-3
                    ) -> tuple[np.ndarray, np.ndarray]:
    """(differ, near) in the grid's shape for two `read_results` dicts: the cells whose `viable` verdicts differ,
    and the cells where either file's settling time is within `settle_margin` of max_settling_s or its final height
    within `height_margin` of min_final_height_m (a's config). Files of different grids raise SystemExit."""
    for k in GRID_AXES:
        if not np.array_equal(a["axes"][k], b["axes"][k]):
            raise SystemExit(f"the files have different {k} axes")
    cfg = a["config"]

    def near(d):
        s, h = d["metrics"]["settling_time_s"], d["metrics"]["final_height_m"]
        return (np.abs(s - cfg["max_settling_s"]) <= settle_margin) | (np.abs(h - cfg["min_final_height_m"]) <= height_margin)

    differ = a["metrics"]["viable"].astype(bool) != b["metrics"]["viable"].astype(bool)
    return differ, near(a) | near(b)
