"""The Solo-8-style quadruped: a free base and four hybrid knees (models/quadruped.xml), with base-attitude
signals and the failure rules of the paper's drop cases (base-floor contact, tipping, a folded knee)."""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import mujoco
import numpy as np

from ..core.config import Threshold
from ..core.metrics import Status
from .base import Failure, Layout, ModelError, Robot, Tracked, find, knee_chain

LEGS = ("FL", "FR", "HL", "HR")  # front left, front right, hind left, hind right
MASS_KG = 2.0
NEEDS = f"the quadruped needs a free joint 'base', a box geom 'base', joints '<leg>_hip', '<leg>_knee' and geoms " \
        f"'<leg>_foot' for {LEGS}"


@dataclasses.dataclass(frozen=True)
class QuadLayout(Layout):
    base_qpos: int = 0  # free joint: qpos[base_qpos : base_qpos + 7] = x, y, z, qw, qx, qy, qz
    base_half_size_m: tuple[float, float, float] = (0.0, 0.0, 0.0)  # half sizes of the base's collision box


def pitch_roll(quat: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Pitch (about y) and roll (about x) in degrees of a unit quaternion (w, x, y, z), ZYX convention."""
    w, x, y, z = quat[0], quat[1], quat[2], quat[3]
    roll = jnp.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = jnp.arcsin(jnp.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    return jnp.degrees(pitch), jnp.degrees(roll)


@dataclasses.dataclass(frozen=True)
class Quadruped(Robot):
    name = "quadruped"
    xml = "quadruped.xml"
    # The paper's quadruped drops (models/quadruped_cases.toml and docs/quadruped.md give the reasons).
    defaults = {"duration_s": 10.0, "knee_rest_deg": 24.13, "drop_height_m": (1.0,), "settle_band_m": 0.005,
                "max_settling_s": 5.0, "min_final_height_m": 0.2, "final_window_s": 0.5}
    tracked = (
        Tracked("peak_pitch_deg", "pitch_deg", "max_abs", "run", "deg", "peak |pitch| of the base"),
        Tracked("peak_roll_deg", "roll_deg", "max_abs", "run", "deg", "peak |roll| of the base"),
        Tracked("final_tilt_deg", "tilt_deg", "max", "final", "deg", "largest |pitch| or |roll| over the final window"),
        Tracked("peak_knee_deg", "knee_deg", "max", "run", "deg", "largest knee flexion of any knee"),
        Tracked("final_knee_deg", "knee_deg", "max", "final", "deg",
                "largest knee flexion of any knee over the final window"),
        Tracked("min_base_clearance_m", "clearance_m", "min", "run", "m", "lowest height of the base box's lowest corner"),
    )
    failure_rules = (
        Failure("base_floor_contact", Status.BASE_CONTACT,
                "the base box reached the floor (clearance <= base_contact_clearance_m) at some time"),
        Failure("tipped", Status.TIPPED, "final_tilt_deg above max_final_tilt_deg"),
        Failure("knee_at_limit", Status.KNEE_AT_LIMIT,
                "a knee within knee_limit_margin_deg of its range limit over the final window"),
        Failure("deflected", Status.DEFLECTED, "a knee flexed beyond max_peak_knee_deg, or the base below "
                "min_base_height_m, at some time (too much deflection; off by default)"),
    )
    thresholds = {
        "base_contact_clearance_m": Threshold(0.0, -1.0, 1.0, "-1 .. 1 m", "the base box's lowest corner at or below "
                                              "this height = base contact"),
        "knee_limit_margin_deg": Threshold(2.0, 0.0, 90.0, "0 .. 90 degrees", "a knee this close to its range limit "
                                           "over the final window = folded"),
        "max_final_tilt_deg": Threshold(10.0, 0.0, 180.0, "0 .. 180 degrees", "|pitch|, |roll| over the final window "
                                        "at most this"),
        "max_peak_knee_deg": Threshold(180.0, 0.0, 180.0, "0 .. 180 degrees", "a knee flexed beyond this at any time "
                                       "= too much deflection (180: off)"),
        "min_base_height_m": Threshold(-1.0, -1.0, 10.0, "-1 .. 10 m", "the base below this at any time = too much "
                                       "deflection (-1: off)"),
    }
    working_set_bytes = 32 * 1024
    cpu_chunk = 1024
    gpu_chunk = 131_072

    def layout(self, mj_model: mujoco.MjModel) -> QuadLayout:
        J, G = mujoco.mjtObj.mjOBJ_JOINT, mujoco.mjtObj.mjOBJ_GEOM
        base = find(mj_model, J, "base", NEEDS)
        if mj_model.jnt_type[base] != mujoco.mjtJoint.mjJNT_FREE:
            raise ModelError(f"model: joint 'base' must be a free joint ({NEEDS})")
        box = find(mj_model, G, "base", NEEDS)
        if mj_model.geom_type[box] != mujoco.mjtGeom.mjGEOM_BOX or (mj_model.geom_pos[box] != 0).any():
            raise ModelError("model: geom 'base' must be a box centred on the base body (its lowest corner is the "
                             "base-floor clearance)")
        chain = knee_chain(mj_model, [find(mj_model, J, f"{leg}_hip", NEEDS) for leg in LEGS],
                           [find(mj_model, J, f"{leg}_knee", NEEDS) for leg in LEGS],
                           [find(mj_model, G, f"{leg}_foot", NEEDS) for leg in LEGS])
        b, d = int(mj_model.jnt_qposadr[base]), int(mj_model.jnt_dofadr[base])
        return QuadLayout(height_qpos=b + 2, height_dof=d + 2, base_qpos=b,
                          base_half_size_m=tuple(float(x) for x in mj_model.geom_size[box]), **chain)

    def signals(self, layout: QuadLayout, qpos: jax.Array) -> dict[str, jax.Array]:
        b = layout.base_qpos
        quat = qpos[b + 3:b + 7]
        pitch, roll = pitch_roll(quat)
        w, x, y, z = quat[0], quat[1], quat[2], quat[3]
        # Lowest corner of the base box above the floor: z − Σ |R[2, k]| · half_k, R the base's rotation matrix.
        r2 = jnp.stack([2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)])
        clearance = qpos[b + 2] - jnp.sum(jnp.abs(r2) * jnp.asarray(layout.base_half_size_m, qpos.dtype))
        return {"pitch_deg": pitch, "roll_deg": roll, "tilt_deg": jnp.maximum(jnp.abs(pitch), jnp.abs(roll)),
                "knee_deg": jnp.degrees(jnp.max(qpos[jnp.asarray(layout.knee_qpos)])), "clearance_m": clearance}

    MARGIN_UNITS = {**Robot.MARGIN_UNITS,
                    "margin_tilt_deg": ("deg", "max_final_tilt_deg minus final_tilt_deg (> 0: upright)"),
                    "margin_knee_deg": ("deg", "the folded-knee line (range limit minus knee_limit_margin_deg) minus "
                                        "final_knee_deg (> 0: not folded)"),
                    "margin_base_clearance_m": ("m", "min_base_clearance_m minus base_contact_clearance_m (> 0: the "
                                                "base never reached the floor)"),
                    "margin_peak_knee_deg": ("deg", "max_peak_knee_deg minus peak_knee_deg (> 0: not deflected)"),
                    "margin_min_base_m": ("m", "min_height_m minus min_base_height_m (> 0: not deflected)")}

    def margins(self, layout, metrics, config):
        t = self.threshold_values(config)
        f = lambda k: np.asarray(metrics[k], np.float64)
        return {**super().margins(layout, metrics, config),
                "margin_tilt_deg": t["max_final_tilt_deg"] - f("final_tilt_deg"),
                "margin_knee_deg": np.degrees(layout.knee_range_rad[1]) - t["knee_limit_margin_deg"] - f("final_knee_deg"),
                "margin_base_clearance_m": f("min_base_clearance_m") - t["base_contact_clearance_m"],
                "margin_peak_knee_deg": t["max_peak_knee_deg"] - f("peak_knee_deg"),
                "margin_min_base_m": f("min_height_m") - t["min_base_height_m"]}

    def failures(self, layout, metrics, thresholds):
        knee_limit = jnp.degrees(layout.knee_range_rad[1]) - thresholds["knee_limit_margin_deg"]
        return {"base_floor_contact": metrics["min_base_clearance_m"] <= thresholds["base_contact_clearance_m"],
                "tipped": metrics["final_tilt_deg"] > thresholds["max_final_tilt_deg"],
                "knee_at_limit": metrics["final_knee_deg"] >= knee_limit,
                "deflected": (metrics["peak_knee_deg"] > thresholds["max_peak_knee_deg"])
                | (metrics["min_height_m"] < thresholds["min_base_height_m"])}
