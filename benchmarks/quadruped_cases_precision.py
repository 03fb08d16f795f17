"""A case file's cases on MJX (CPU) in the precision JAX runs in: per case the verdict, settling time and final base
height. Run it twice to compare MJX's float32 and float64 physics (docs/quadruped_identification.md):

    python benchmarks/quadruped_cases_precision.py [CASE_FILE]
    JAX_ENABLE_X64=1 python benchmarks/quadruped_cases_precision.py [CASE_FILE]
"""

import sys

import jax

from mjxsweep.cases import load_cases, simulate_cases


def main() -> None:
    cf = load_cases(sys.argv[1] if len(sys.argv) > 1 else "quadruped_cases_identified.toml")
    r = simulate_cases(cf, device="cpu", backend="mjx")
    m = r["metrics"]
    print(f"{cf.path}: MJX on {r['device']}, physics in {'float64' if jax.config.jax_enable_x64 else 'float32'}")
    print("| case | verdict | settle s | final base height m |")
    print("| --- | --- | --- | --- |")
    for i, c in enumerate(cf.cases):
        print(f"| {c.case} | {'success' if m['viable'][i] else 'failure'} | {float(m['settling_time_s'][i]):.3f} | "
              f"{float(m['final_height_m'][i]):.4f} |")


if __name__ == "__main__":
    main()
