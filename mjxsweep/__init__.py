"""mjxsweep: how much passive compliance does a leg need to survive sensorimotor delays and low control rates?

The public API, flat: build a config, run the sweep in memory or to a file, read and plot results.
"""

from importlib import metadata as _metadata

from .config import ConfigError, SweepConfig, make_config, parse_spec
from .metrics import METRICS, Status
from .robots import ROBOTS, Robot, get_robot, robot_config
from .storage import read_results
from .sweep import run_sweep, simulate_points, sweep_to_file

try:
    __version__ = _metadata.version("mjxsweep")
except _metadata.PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"

__all__ = ["ConfigError", "METRICS", "ROBOTS", "Robot", "Status", "SweepConfig", "get_robot", "make_config",
           "parse_spec", "read_results", "robot_config", "run_sweep", "simulate_points", "sweep_to_file",
           "__version__"]
