"""Load the leg MJCF, resolve the joint indices once on the host, build initial states.

Everything here runs on the host before any tracing: names become static integer indices,
and the traced code only ever sees `LegLayout` ints and `mjx.Model` arrays.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path

import mujoco
import numpy as np

LEG_XML = "leg.xml"


class ModelError(ValueError):
    """A model file is missing, malformed, or lacks a joint or geom mjxsweep needs."""


def model_path(name: str = LEG_XML) -> Path:
    """Path of a model shipped in the package (works after a non-editable install)."""
    return Path(str(resources.files("mjxsweep.models") / name))


def load_model(path: str | Path | None = None, *, timestep_s: float | None = None) -> mujoco.MjModel:
    """Compile an MJCF file (default: the shipped leg); optionally override the physics step (s)."""
    path = Path(path) if path is not None else model_path()
    if not path.is_file():
        raise ModelError(f"model: file {str(path)!r} does not exist")
    try:
        mj_model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # MuJoCo reports XML and compile errors as ValueError
        raise ModelError(f"model: {path} could not be compiled: {err}") from None
    if timestep_s is not None:
        mj_model.opt.timestep = timestep_s
    return mj_model


@dataclasses.dataclass(frozen=True)
class LegLayout:
    """Static indices and geometry of the single leg (qpos/qvel addresses are ints, never traced)."""

    rail_qpos: int
    rail_dof: int
    hip_qpos: int
    knee_qpos: int
    knee_dof: int
    segment_length_m: float
    foot_radius_m: float

    @property
    def leg_length_m(self) -> float:
        """Hip-to-foot-centre distance of the straight leg (m)."""
        return 2.0 * self.segment_length_m


def _joint(mj_model: mujoco.MjModel, name: str, kind: int) -> int:
    jid = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, name)
    if jid < 0:
        raise ModelError(f"model: joint {name!r} is missing (the leg needs joints 'rail', 'hip', 'knee')")
    if mj_model.jnt_type[jid] != kind:
        raise ModelError(f"model: joint {name!r} has the wrong type")
    return jid


def leg_layout(mj_model: mujoco.MjModel) -> LegLayout:
    """Resolve the rail, hip and knee joints and the leg geometry of a leg model."""
    rail = _joint(mj_model, "rail", mujoco.mjtJoint.mjJNT_SLIDE)
    hip = _joint(mj_model, "hip", mujoco.mjtJoint.mjJNT_HINGE)
    knee = _joint(mj_model, "knee", mujoco.mjtJoint.mjJNT_HINGE)
    foot = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, "foot")
    if foot < 0:
        raise ModelError("model: geom 'foot' is missing")
    shank = mj_model.jnt_bodyid[knee]
    foot_body = mj_model.geom_bodyid[foot]
    # Segment lengths from the compiled body offsets: hip->knee and knee->foot.
    thigh_len = float(np.linalg.norm(mj_model.body_pos[shank]))
    shank_len = float(np.linalg.norm(mj_model.body_pos[foot_body]) + np.linalg.norm(mj_model.geom_pos[foot]))
    if not np.isclose(thigh_len, shank_len, rtol=1e-6):
        raise ModelError(f"model: segments differ ({thigh_len} m vs {shank_len} m); the foot-under-hip rule needs equal segments")
    return LegLayout(
        rail_qpos=int(mj_model.jnt_qposadr[rail]),
        rail_dof=int(mj_model.jnt_dofadr[rail]),
        hip_qpos=int(mj_model.jnt_qposadr[hip]),
        knee_qpos=int(mj_model.jnt_qposadr[knee]),
        knee_dof=int(mj_model.jnt_dofadr[knee]),
        segment_length_m=thigh_len,
        foot_radius_m=float(mj_model.geom_size[foot, 0]),
    )


def initial_qpos(mj_model: mujoco.MjModel, layout: LegLayout, drop_height_m: float, knee_rad: float) -> np.ndarray:
    """qpos at release: hip at `drop_height_m`, knee at `knee_rad`, hip at half the knee angle."""
    qpos = mj_model.qpos0.copy()
    qpos[layout.rail_qpos] = drop_height_m
    qpos[layout.knee_qpos] = knee_rad
    qpos[layout.hip_qpos] = -0.5 * knee_rad
    return qpos


def standing_height(layout: LegLayout, knee_rad: float) -> float:
    """Hip height (m) of the leg standing on its foot with the knee at `knee_rad`."""
    return layout.leg_length_m * float(np.cos(0.5 * knee_rad)) + layout.foot_radius_m
