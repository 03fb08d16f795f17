"""Why PyBullet lands more of the leg's paper grid than MuJoCo: the same passive drop (λ = 1, no motor) in both,
with and without knee damping, and the MuJoCo leg with a stiffer floor contact and a stiffer hip equality.

    python benchmarks/engine_dissipation.py

Prints, per engine and knee damping, the settling time and the first hip-height minima after touchdown (how deep
each bounce goes: a faster rise means more energy lost per bounce); then the λ = 0 / 30 ms / 1 kHz cell that the
paper's first claim is about, under the three MuJoCo contact and equality variants beside PyBullet.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from mjxsweep.core.config import make_config
from mjxsweep.engine import SaveAt, run
from mjxsweep.robots import model_path


def minima(h: np.ndarray, n: int = 4) -> list[float]:
    idx = [i for i in range(1, h.size - 1) if h[i] < h[i - 1] and h[i] <= h[i + 1]][:n]
    return [round(float(h[i]), 4) for i in idx]


def main() -> None:
    for kd in (0.0, 0.05):
        cfg = make_config({"lam": [1.0], "delay_ms": [0], "freq_hz": [1000], "duty": [1.0], "duration_s": 2.0,
                           "knee_damping_nms": [kd]})
        for backend in ("native", "pybullet"):
            r = run(cfg, backend=backend, progress=False, save=SaveAt(outputs=True))
            h = np.asarray(r.outputs.heights, np.float64)[-1]
            print(f"lam 1, knee damping {kd:g}: {r.provenance.simulator:22s} settles at "
                  f"{float(np.asarray(r['settling_time_s']).ravel()[0]):.3f} s; hip minima {minima(h)} m")
    leg = model_path("leg.xml").read_text()
    variants = {"leg.xml": leg,
                "floor contact solref 0.004": leg.replace('friction="1 1"/>', 'friction="1 1" solref="0.004 1"/>'),
                "hip equality solref 0.004": leg.replace('polycoef="0 -0.5 0 0 0"/>',
                                                         'polycoef="0 -0.5 0 0 0" solref="0.004 1"/>')}
    with tempfile.TemporaryDirectory() as tmp:
        for name, xml in variants.items():
            path = Path(tmp) / f"{len(name)}.xml"
            path.write_text(xml)
            cfg = make_config({"lam": [0.0, 0.2], "delay_ms": [30], "freq_hz": [1000], "duty": [1.0],
                               "duration_s": 2.0, "model": str(path)})
            for backend in ("native", "pybullet") if name == "leg.xml" else ("native",):
                r = run(cfg, backend=backend, progress=False)
                s = [round(float(x), 3) for x in np.asarray(r["settling_time_s"]).ravel()]
                v = np.asarray(r["viable"]).ravel().astype(int).tolist()
                print(f"lam 0 and 0.2, 30 ms, 1 kHz, {name:28s} {r.provenance.simulator:22s} settling {s} s, viable {v}")


if __name__ == "__main__":
    main()
