"""The single leg: Solo-derived hip and knee on a vertical rail, one hybrid knee (models/leg.xml)."""

from __future__ import annotations

import dataclasses

import mujoco

from .base import Layout, ModelError, Robot, find, knee_chain

NEEDS = "the leg needs a slide joint 'rail', hinges 'hip' and 'knee' and a geom 'foot'"


@dataclasses.dataclass(frozen=True)
class Leg(Robot):
    name = "leg"
    xml = "leg.xml"

    def layout(self, mj_model: mujoco.MjModel) -> Layout:
        J = mujoco.mjtObj.mjOBJ_JOINT
        rail, hip, knee = (find(mj_model, J, n, NEEDS) for n in ("rail", "hip", "knee"))
        foot = find(mj_model, mujoco.mjtObj.mjOBJ_GEOM, "foot", NEEDS)
        for jid, kind in ((rail, mujoco.mjtJoint.mjJNT_SLIDE), (hip, mujoco.mjtJoint.mjJNT_HINGE),
                          (knee, mujoco.mjtJoint.mjJNT_HINGE)):
            if mj_model.jnt_type[jid] != kind:
                raise ModelError(f"model: joint {mujoco.mj_id2name(mj_model, J, jid)!r} has the wrong type ({NEEDS})")
        return Layout(height_qpos=int(mj_model.jnt_qposadr[rail]), height_dof=int(mj_model.jnt_dofadr[rail]),
                      **knee_chain(mj_model, [hip], [knee], [foot]))
