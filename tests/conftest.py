import os

os.environ.setdefault("JAX_PLATFORMS", "cpu")

import pytest  # noqa: E402

from mjxsweep.config import make_config  # noqa: E402


@pytest.fixture(scope="session")
def small_config():
    """36 configurations, 1.2 s: big enough to show landings and failures, small enough for CI."""
    return make_config({"lam": [0.0, 0.5, 1.0], "delay_ms": [0.0, 20.0, 50.0], "freq_hz": [50.0, 1000.0],
                        "duty": [0.5, 1.0], "duration_s": 1.2})


@pytest.fixture(scope="session")
def small_sweep(small_config):
    from mjxsweep.sweep import run_sweep

    return run_sweep(small_config, progress=False)
