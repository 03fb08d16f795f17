"""Synthetic stand-ins for the paper's hardware drops, for trying `mjxsweep compare` (docs/compare.md).

The "measured" drops are NOT the simulation that compare runs: they are one engine batch of a perturbed leg (knee
damping 0.08 instead of the MJCF's 0.05 Nms/rad), read by a recorder that starts 8 ms after the release, samples at
200 Hz for 2 s and adds 0.5 mm of Gaussian noise (seed 2024), over the paper's hardware grid (the `hardware`
preset: λ 0, 0.37, 0.67, 1 × 10, 100, 1000 Hz × delays 0, 10, 20, 30, 50 ms, DC 100 %).

    python examples/hardware_synthetic.py outputs/hardware_synthetic
    mjxsweep compare outputs/hardware_synthetic/manifest.toml --plot docs/figures/compare_hardware_map.png \
        --json outputs/hardware_synthetic/compare.json --csv outputs/hardware_synthetic/compare.csv

writes one CSV per drop (its configuration in the header) and a manifest.toml listing them.
"""

import argparse
import itertools

from mjxsweep.studies.compare import synthetic_drops, write_drop_set
from mjxsweep.core.config import PRESETS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", nargs="?", default="outputs/hardware_synthetic", help="folder for the CSVs")
    parser.add_argument("--knee-damping-nms", type=float, default=0.08, help="the perturbed model's knee damping")
    parser.add_argument("--offset-s", type=float, default=0.008, help="recorder start after the release (s)")
    parser.add_argument("--noise-m", type=float, default=5e-4, help="sensor noise, standard deviation (m)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--backend", default="auto", help="simulator: auto, mjx or native")
    args = parser.parse_args()
    grid = PRESETS["hardware"]
    drops = [dict(lam=lam, freq_hz=f, delay_ms=d, duty=duty)
             for f, lam, d, duty in itertools.product(grid["freq_hz"], grid["lam"], grid["delay_ms"], grid["duty"])]
    measured = synthetic_drops(drops, knee_damping_nms=args.knee_damping_nms, offset_s=args.offset_s,
                               noise_m=args.noise_m, seed=args.seed, backend=args.backend)
    folder = write_drop_set(args.out, measured)
    print(f"{len(measured)} synthetic drops and manifest.toml in {folder}")


if __name__ == "__main__":
    main()
