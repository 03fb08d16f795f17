"""mjxsweep: how much passive compliance does a leg need to survive sensorimotor delays and low control rates?

The public API, flat (docs/api.md): build a config, pick a machine, run the sweep in memory or to a file, read
results. The names are
loaded on first use (PEP 562), so that `mjxsweep.cli.entry` can install the CLI's signal handlers before JAX is
imported (JAX's import runs Python callbacks that swallow a KeyboardInterrupt).
"""

import importlib
from importlib import metadata as _metadata

_API = {
    # the config: flat keys as in TOML files, grouped by concern (grid, settings, verdict, execution)
    "ConfigError": "core.config", "MjxsweepError": "core.config", "SweepConfig": "core.config",
    "parse_spec": "core.config", "Threshold": "core.config", "make_config": "robots", "robot_config": "robots", "points": "core.grid",
    # the robots
    "ROBOTS": "robots", "Robot": "robots", "get_robot": "robots", "METRICS": "core.metrics", "Status": "core.metrics",
    # the engine: pick a machine, price a batch, run it, keep what a SaveAt names
    "Machine": "engine", "select": "engine", "Estimate": "engine", "estimate": "engine", "SaveAt": "engine",
    "SweepResult": "engine", "Provenance": "engine", "run": "engine", "run_to_file": "engine",
    "run_sweep": "engine", "sweep_to_file": "engine", "simulate_points": "engine", "validate": "engine",
    # results on disk
    "read_results": "storage", "StorageError": "storage",
    # the boundary search
    "make_search": "studies.boundary", "search_boundary": "studies.boundary", "read_boundary": "studies.boundary",
}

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
