"""How far λ* moves under each stochastic effect, and the figures of docs/robustness.md, from the sweep files that
`benchmarks/gpu_robustness.sh` writes (or any files of the same names in DIR).

    python benchmarks/robustness_shifts.py DIR [--out OUT] [--p 0.95]

DIR holds:
- shift_det.h5, shift_jitter5.h5, shift_noise05.h5, shift_loss5.h5: λ 0:1:0.05 × delay 0:70:5 ms × 100, 1000 Hz ×
  duty 0.25, 0.5, 1; deterministic, and with ±5 ms uniform jitter, 0.5° sensor noise or 5 % command loss
  (128 samples each);
- jit_0.h5 (deterministic), jit_1.h5, jit_2.h5, jit_5.h5, jit_10.h5: the paper's λ × delay × 5 rates at duty 1, with
  ±J ms uniform jitter (96 samples, `gpu_robustness.sh OUT WORK boundary`);
- paper_deterministic.h5, paper_xN.h5: benchmarks/samples.py's two runs (optional).
It prints λ*_p per delay (duty 1) for each effect beside the deterministic λ*, the shifts, and writes
OUT/shifts.json and the figures robustness_effects.png, robustness_jitter_levels.png and robustness_beside.png.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from mjxsweep.core.samples import reaches
from mjxsweep.plots.maps import plot_probability_beside
from mjxsweep.storage.results import read_results
from mjxsweep.studies.robustness import lam_star_of, plot_lam_star_curves, shifts

EFFECTS = {"deterministic": "shift_det", "jitter ±5 ms": "shift_jitter5", "noise 0.5°": "shift_noise05",
           "loss 5 %": "shift_loss5"}
JITTER = {"deterministic": "jit_0", "±1 ms": "jit_1", "±2 ms": "jit_2", "±5 ms": "jit_5", "±10 ms": "jit_10"}


def fmt(x) -> str:
    return "  —  " if np.isnan(x) else f"{x:5.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("dir")
    ap.add_argument("--out", default=None)
    ap.add_argument("--p", type=float, default=0.95)
    args = ap.parse_args(argv)
    src = Path(args.dir)
    out = Path(args.out or args.dir)
    out.mkdir(parents=True, exist_ok=True)
    report: dict = {"p": args.p}
    stars = {label: lam_star_of(src / f"{name}.h5", args.p) for label, name in EFFECTS.items()
             if (src / f"{name}.h5").is_file()}
    if "deterministic" in stars:
        ref = stars["deterministic"]
        delays = ref["delay_ms"]
        report["delay_ms"] = delays.tolist()
        report["freq_hz"] = ref["freq_hz"].tolist()
        report["duty"] = ref["duty"].tolist()
        moved = {label: shifts(ref, s) for label, s in stars.items()}
        for label, s in stars.items():
            sh = moved[label]
            report[label] = {"samples": s["samples"], "lam_star": s["star"].tolist(), "lo": s["lo"].tolist(),
                             "hi": s["hi"].tolist(), "mean_shift": sh["mean"].tolist(), "max_shift": sh["max"].tolist(),
                             "lost_delays_ms": [[delays[sh["lost"][:, c, d]].tolist() for d in range(ref["duty"].size)]
                                                for c in range(ref["freq_hz"].size)]}
        d = ref["duty"].size - 1
        for c, f in enumerate(ref["freq_hz"]):
            print(f"\n{f:g} Hz, duty {ref['duty'][d]:.0%}: λ* (deterministic) and λ*_{args.p:g} [95 % interval] "
                  f"per delay (ms); —: no λ reaches it")
            print("  delay        " + "".join(f"{x:>16g}" for x in delays))
            for label, s in stars.items():
                cells = "".join(f"{fmt(s['star'][i, c, d]):>6} [{fmt(s['lo'][i, c, d])},{fmt(s['hi'][i, c, d])}]"
                                if s["samples"] > 1 else f"{fmt(s['star'][i, c, d]):>16}" for i in range(delays.size))
                print(f"  {label:<13}{cells}")
            for label, sh in moved.items():
                if label == "deterministic":
                    continue
                print(f"  shift {label:<13} mean {sh['mean'][c, d]:+.3f}, max {sh['max'][c, d]:+.3f}; no λ reaches "
                      f"p at {sh['lost'][:, c, d].sum()} delays the deterministic leg lands")
        plot_lam_star_curves({k: src / f"{v}.h5" for k, v in EFFECTS.items() if (src / f"{v}.h5").is_file()},
                             out / "robustness_effects.png", args.p,
                             title=f"λ*: deterministic, and λ*_{args.p:g} with one effect added\n(128 drops per "
                                   "cell; bands: 95 % intervals)")
    jit = {k: src / f"{v}.h5" for k, v in JITTER.items() if (src / f"{v}.h5").is_file()}
    if jit:
        n = lam_star_of(next(iter(v for k, v in jit.items() if k != "deterministic")), args.p)["samples"]
        plot_lam_star_curves(jit, out / "robustness_jitter_levels.png", args.p,
                             title=f"λ*_{args.p:g} against delay per rate for uniform delay jitter ±J ({n} drops per "
                                   "cell; bands: 95 % intervals)")
        report["jitter_levels"] = {k: lam_star_of(v, args.p)["star"].tolist() for k, v in jit.items()}
    det, sampled = src / "paper_deterministic.h5", next(iter(sorted(src.glob("paper_x*.h5"))), None)
    if det.is_file() and sampled is not None:
        plain, s = read_results(det), read_results(sampled)
        cfg = s["config"]
        plot_probability_beside(plain, s, out / "robustness_beside.png",
                                title="the paper grid: deterministic (top) and P(viable) of "
                                      f"{len(s['axes']['sample'])} drops per cell (bottom)\nwith ±{cfg['delay_jitter_ms']:g} ms jitter, "
                                      f"{cfg['sensor_noise_deg']:g}° noise, {cfg['command_loss']:.0%} loss, "
                                      f"{cfg['mass_spread']:.0%} mass and {cfg['k_total_spread']:.0%} K_total spread")
        report["paper_viable_share"] = {"deterministic": float(plain["metrics"]["viable"].mean()),
                                        "p_viable_mean": float(s["metrics"]["p_viable"].mean()),
                                        "p_viable_ge_0.95": float(reaches(s["metrics"]["p_viable"], 0.95).mean())}
    (out / "shifts.json").write_text(json.dumps(report, indent=1))
    print(f"\nwrote {out / 'shifts.json'} and the figures in {out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
