"""The registered robots. A new robot is one module here (a `Robot` subclass) plus one MJCF file in models/."""

from __future__ import annotations

import types
from typing import Any

from ..config import ConfigError, SweepConfig, make_config
from .base import Failure, Layout, ModelError, Robot, Tracked
from .leg import Leg
from .quadruped import Quadruped

ROBOTS = types.MappingProxyType({"leg": Leg(), "quadruped": Quadruped()})


def get_robot(robot: str | Robot) -> Robot:
    """A robot by name (or the robot itself, e.g. one defined in a notebook or a test)."""
    if isinstance(robot, Robot):
        return robot
    if robot not in ROBOTS:
        raise ConfigError(f"robot: {robot!r} is not one of {', '.join(ROBOTS)}")
    return ROBOTS[robot]


def robot_config(overrides: dict[str, Any] | None = None, robot: str | Robot | None = None) -> SweepConfig:
    """A validated config for a robot: its defaults (Robot.defaults), then `overrides`. The robot is `robot`, else
    the overrides' `robot` key, else the leg."""
    overrides = dict(overrides or {})
    chosen = get_robot(robot if robot is not None else overrides.get("robot", "leg"))
    return make_config({**chosen.defaults, **overrides, "robot": chosen.name})


__all__ = ["Failure", "Layout", "ModelError", "ROBOTS", "Robot", "Tracked", "get_robot", "robot_config"]
