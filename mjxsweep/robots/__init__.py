"""The robots: the built-in leg and quadruped, and any robot another installed package registers.

A new robot is a `Robot` subclass and its MJCF file: a module here (built in), or a package of its own that
names it under the entry-point group `mjxsweep.robots` (`[project.entry-points."mjxsweep.robots"] NAME =
"pkg.module:MyRobot"`; the entry's name must be the robot's `name`).
"""

from __future__ import annotations

import functools
import types
import warnings
from collections.abc import Iterator, Mapping
from importlib.metadata import entry_points
from typing import Any

from ..core.config import FIELDS, ConfigError, SweepConfig, make_config as _make_config
from .base import Failure, Layout, ModelError, Robot, Tracked, model_path
from .leg import Leg
from .quadruped import Quadruped

BUILT_IN = types.MappingProxyType({"leg": Leg(), "quadruped": Quadruped()})
ENTRY_POINTS = "mjxsweep.robots"


@functools.cache
def _registered() -> Mapping[str, Robot]:
    """The built-in robots and those of the entry points (loaded once, on first use). An entry that cannot be loaded,
    is not a Robot, or reuses a name is skipped with a warning, so one broken plug-in does not stop the rest."""
    found = dict(BUILT_IN)
    for ep in sorted(entry_points(group=ENTRY_POINTS), key=lambda e: e.name):
        try:
            obj = ep.load()
            robot = obj() if isinstance(obj, type) else obj
        except Exception as err:  # a plug-in's own bug: report it, keep the others
            warnings.warn(f"robot plug-in {ep.name!r} ({ep.value}) cannot be loaded: {err!r}", stacklevel=2)
            continue
        if not isinstance(robot, Robot) or getattr(robot, "name", None) != ep.name or ep.name in found:
            warnings.warn(f"robot plug-in {ep.name!r} ({ep.value}) is skipped: it must be a Robot whose name is the "
                          "entry's name, and no other robot's", stacklevel=2)
            continue
        clash = sorted(set(robot.thresholds) & (set(FIELDS) | set(dir(SweepConfig))))
        if clash:
            warnings.warn(f"robot plug-in {ep.name!r} ({ep.value}) is skipped: its thresholds {clash} are config "
                          "keys already", stacklevel=2)
            continue
        found[ep.name] = robot
    return types.MappingProxyType(found)


class _Robots(Mapping):
    """name -> Robot of every robot: built in, then registered through entry points."""

    def __getitem__(self, name: str) -> Robot:
        return _registered()[name]

    def __iter__(self) -> Iterator[str]:
        return iter(_registered())

    def __len__(self) -> int:
        return len(_registered())

    def __repr__(self) -> str:
        return f"ROBOTS({', '.join(self)})"


ROBOTS = _Robots()


def get_robot(robot: str | Robot) -> Robot:
    """A robot by name (or the robot itself, e.g. one defined in a notebook or a test)."""
    if isinstance(robot, Robot):
        return robot
    if robot not in ROBOTS:
        raise ConfigError(f"robot: {robot!r} is not one of {', '.join(ROBOTS)}")
    return ROBOTS[robot]


def make_config(overrides: dict[str, Any] | None = None, base: SweepConfig | None = None) -> SweepConfig:
    """A validated config: `base` (default: the paper's leg grid) with `overrides` (flat keys, as in TOML files)
    applied; the robot's own thresholds (Robot.thresholds) are known keys with their defaults and ranges."""
    name = (overrides or {}).get("robot", base.robot if base is not None else "leg")
    robot = ROBOTS.get(name) if isinstance(name, str) else None  # an unknown name fails in get_robot later
    return _make_config(overrides, base, thresholds=robot.thresholds if robot is not None else None)


def robot_config(overrides: dict[str, Any] | None = None, robot: str | Robot | None = None) -> SweepConfig:
    """A validated config for a robot: its defaults (Robot.defaults), then `overrides`. The robot is `robot`, else
    the overrides' `robot` key, else the leg."""
    overrides = dict(overrides or {})
    chosen = get_robot(robot if robot is not None else overrides.get("robot", "leg"))
    return _make_config({**chosen.defaults, **overrides, "robot": chosen.name}, thresholds=chosen.thresholds)


__all__ = ["BUILT_IN", "Failure", "Layout", "ModelError", "ROBOTS", "Robot", "Tracked", "get_robot", "make_config",
           "model_path", "robot_config"]
