import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import pytest  # noqa: E402

from mjxsweep.studies.cases import QuadCase, load_cases, parse_cases, run_cases  # noqa: E402
from mjxsweep.core.config import make_config  # noqa: E402
from mjxsweep.engine import run_sweep  # noqa: E402

# Quadruped rows of the shared cases run: λ = 1 passive; the same stiffness as an undelayed 1 kHz motor; a delayed,
# duty-cycled hybrid.
QUAD_POINTS = [QuadCase(case=101, k_total=1.6717, lam=1.0, freq_hz=1000.0, delay_ms=0.0, drop_height_m=0.4),
               QuadCase(case=102, k_total=1.6717, lam=0.0, freq_hz=1000.0, delay_ms=0.0, drop_height_m=0.4),
               QuadCase(case=103, k_total=2.5076, lam=0.5, freq_hz=250.0, delay_ms=12.0, drop_height_m=0.55, duty=0.5)]


@pytest.fixture(scope="session")
def small_config():
    """36 configurations, 1.2 s: big enough to show landings and failures, small enough for CI."""
    return make_config({"lam": [0.0, 0.5, 1.0], "delay_ms": [0.0, 20.0, 50.0], "freq_hz": [50.0, 1000.0],
                        "duty": [0.5, 1.0], "duration_s": 1.2})


@pytest.fixture(scope="session")
def small_sweep(small_config):
    """The small grid on MuJoCo C (the default tier's MJX check is test_rollout.py: trajectories against MuJoCo C)."""
    return run_sweep(small_config, backend="native", progress=False)


@pytest.fixture(scope="session")
def small_sweep_mjx(small_config):
    """The same grid on MJX (the slow tier: one more MJX compile)."""
    return run_sweep(small_config, backend="mjx", progress=False)


@pytest.fixture(scope="session")
def quad_case_file():
    """The shipped case file's settings and criteria, 1.5 s, with the three QUAD_POINTS as its cases."""
    raw = load_cases().to_dict()
    settings = {k: v for k, v in raw["settings"].items() if k != "model"} | {"duration_s": 1.5,
                                                                            "snapshot_s": [0.0, 1.5]}
    criteria = raw["criteria"] | {"max_settling_s": 1.0, "final_window_s": 0.3}
    cases = [{k: v for k, v in vars(c).items() if v is not None} for c in QUAD_POINTS]
    return parse_cases({"settings": settings, "criteria": criteria, "case": cases})


@pytest.fixture(scope="session")
def quad_cases(quad_case_file, tmp_path_factory):
    """`run_cases` end to end (one MuJoCo C batch through the engine, HDF5, figures, images) on QUAD_POINTS, 1.5 s."""
    return run_cases(quad_case_file, tmp_path_factory.mktemp("cases") / "quadruped_cases.h5", images=True,
                     backend="native")


@pytest.fixture(scope="session")
def quad_cases_mjx(quad_case_file, tmp_path_factory):
    """The same cases as one MJX batch (the slow tier: the quadruped's MJX compile is the suite's longest)."""
    return run_cases(quad_case_file, tmp_path_factory.mktemp("cases_mjx") / "quadruped_cases.h5", images=False,
                     backend="mjx")
