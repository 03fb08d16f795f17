"""mjxsweep: how much passive compliance does a leg need to survive sensorimotor delays and low control rates?

The public API, flat: build a config, run the sweep in memory or to a file, read and plot results. The names are
loaded on first use (PEP 562), so that `mjxsweep._entry` can install the CLI's signal handlers before JAX is
imported (JAX's import runs Python callbacks that swallow a KeyboardInterrupt).
"""

import importlib
from importlib import metadata as _metadata

_API = {"ConfigError": "config", "SweepConfig": "config", "make_config": "config", "parse_spec": "config",
        "METRICS": "metrics", "Status": "metrics", "ROBOTS": "robots", "Robot": "robots", "get_robot": "robots",
        "robot_config": "robots", "read_results": "storage", "run_sweep": "sweep", "simulate_points": "sweep",
        "sweep_to_file": "sweep", "make_search": "boundary", "search_boundary": "boundary",
        "read_boundary": "boundary"}

try:
    __version__ = _metadata.version("mjxsweep")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"


def __getattr__(name: str):
    if name in _API:
        return getattr(importlib.import_module(f".{_API[name]}", __name__), name)
    raise AttributeError(f"module 'mjxsweep' has no attribute {name!r}")


def __dir__():
    return sorted([*_API, "__version__"])


__all__ = [*sorted(_API), "__version__"]
