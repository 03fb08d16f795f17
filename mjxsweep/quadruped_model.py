"""The Solo-8-style quadruped on the host: MJCF loading, static indices, release pose, MuJoCo C reference, calibration.

Everything here runs before any tracing (names become static integer indices), or is the independent MuJoCo C
reference of the MJX rollout: `native_quadruped` drives `mujoco.mj_step` with one plain-Python `QueueController`
(mjxsweep.native) per knee, so it checks the ring-buffer controller and the MJX physics at the same time.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from .model import ModelError, load_model, model_path
from .native import QueueController

QUADRUPED_XML = "quadruped.xml"
LEGS = ("FL", "FR", "HL", "HR")  # front left, front right, hind left, hind right
MASS_KG = 2.0


@dataclasses.dataclass(frozen=True)
class QuadLayout:
    """Static indices and geometry of the quadruped (ints and tuples only, so it can sit in a static spec)."""

    base_qpos: int  # free joint: qpos[base_qpos : base_qpos + 7] = x, y, z, qw, qx, qy, qz
    base_dof: int  # free joint: qvel[base_dof : base_dof + 6] = linear (world), angular (local)
    base_body: int
    base_half_size_m: tuple[float, float, float]  # half sizes of the base's collision box
    hip_qpos: tuple[int, ...]  # (4,) in LEGS order
    knee_qpos: tuple[int, ...]  # (4,)
    knee_dof: tuple[int, ...]  # (4,)
    knee_range_rad: tuple[float, float]  # mechanical range of every knee
    segment_length_m: float
    foot_radius_m: float

    @property
    def leg_length_m(self) -> float:
        """Hip-to-foot-centre distance of the straight leg (m)."""
        return 2.0 * self.segment_length_m

    def feet_clear_height(self, knee_rad: float) -> float:
        """Base height (m) at which the feet of the level robot, knees at `knee_rad`, just touch the floor."""
        return self.leg_length_m * math.cos(0.5 * knee_rad) + self.foot_radius_m


def load_quadruped(path: str | Path | None = None, *, timestep_s: float | None = None) -> mujoco.MjModel:
    """Compile the quadruped MJCF (default: the shipped `models/quadruped.xml`); optionally override the step (s)."""
    return load_model(path if path else model_path(QUADRUPED_XML), timestep_s=timestep_s)


def _id(mj_model: mujoco.MjModel, kind: mujoco.mjtObj, name: str) -> int:
    i = mujoco.mj_name2id(mj_model, kind, name)
    if i < 0:
        raise ModelError(f"model: {kind.name[6:].lower()} {name!r} is missing (the quadruped needs "
                         f"a free joint 'base', joints '<leg>_hip', '<leg>_knee' and geoms '<leg>_foot' for {LEGS})")
    return i


def quad_layout(mj_model: mujoco.MjModel) -> QuadLayout:
    """Resolve the base, hips, knees and feet of a quadruped model, and check the leg geometry."""
    base_j = _id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, "base")
    if mj_model.jnt_type[base_j] != mujoco.mjtJoint.mjJNT_FREE:
        raise ModelError("model: joint 'base' must be a free joint")
    base_body = int(mj_model.jnt_bodyid[base_j])
    base_geom = _id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, "base")
    if mj_model.geom_type[base_geom] != mujoco.mjtGeom.mjGEOM_BOX or np.any(mj_model.geom_pos[base_geom] != 0):
        raise ModelError("model: geom 'base' must be a box centred on the base body (its lowest corner is the "
                         "base-floor clearance)")
    hips = [_id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_hip") for leg in LEGS]
    knees = [_id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, f"{leg}_knee") for leg in LEGS]
    feet = [_id(mj_model, mujoco.mjtObj.mjOBJ_GEOM, f"{leg}_foot") for leg in LEGS]
    ranges = {tuple(mj_model.jnt_range[k]) for k in knees}
    if len(ranges) != 1 or not all(mj_model.jnt_limited[k] for k in knees):
        raise ModelError("model: the four knees must share one limited range")
    thigh = [float(abs(mj_model.body_pos[mj_model.jnt_bodyid[k]][2])) for k in knees]
    shank = [float(abs(mj_model.body_pos[mj_model.geom_bodyid[f]][2])) for f in feet]
    if not np.allclose(thigh + shank, thigh[0], rtol=1e-6):
        raise ModelError(f"model: segments differ (thighs {thigh} m, shanks {shank} m); the foot-under-hip rule "
                         "needs equal segments")
    return QuadLayout(
        base_qpos=int(mj_model.jnt_qposadr[base_j]),
        base_dof=int(mj_model.jnt_dofadr[base_j]),
        base_body=base_body,
        base_half_size_m=tuple(float(x) for x in mj_model.geom_size[base_geom]),
        hip_qpos=tuple(int(mj_model.jnt_qposadr[j]) for j in hips),
        knee_qpos=tuple(int(mj_model.jnt_qposadr[j]) for j in knees),
        knee_dof=tuple(int(mj_model.jnt_dofadr[j]) for j in knees),
        knee_range_rad=tuple(float(x) for x in ranges.pop()),
        segment_length_m=thigh[0],
        foot_radius_m=float(mj_model.geom_size[feet[0], 0]),
    )


def release_qpos(mj_model: mujoco.MjModel, layout: QuadLayout, drop_height_m: float, knee_rad: float) -> np.ndarray:
    """qpos at release: level base at `drop_height_m` (base centre = hip axes), knees at `knee_rad`, hips at −knee/2."""
    qpos = mj_model.qpos0.copy()
    b = layout.base_qpos
    qpos[b:b + 7] = (0.0, 0.0, drop_height_m, 1.0, 0.0, 0.0, 0.0)
    qpos[list(layout.knee_qpos)] = knee_rad
    qpos[list(layout.hip_qpos)] = -0.5 * knee_rad
    return qpos


def pitch_roll_deg(quat: np.ndarray) -> tuple[float, float]:
    """Pitch (about y, nose down positive) and roll (about x) of a unit quaternion (w, x, y, z), degrees (ZYX)."""
    w, x, y, z = quat
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    return math.degrees(pitch), math.degrees(roll)


def native_quadruped(mj_model: mujoco.MjModel, *, lam: float, k_total: float, q_ref: float, delay: int, period: int,
                     on: int, torque_limit: float, drop_height_m: float, n_steps: int, snapshot_steps: tuple[int, ...] = (),
                     layout: QuadLayout | None = None) -> dict[str, np.ndarray]:
    """One drop of the quadruped on MuJoCo C with four independent plain-Python controllers (steps: D, P, A).

    Returns per-step arrays at t_j = (j+1)·dt: `heights` (m), `pitch_deg`, `roll_deg`, `knee_rad` (n, 4),
    `grf_n` (total vertical contact force), `hip_torque_nm` (n, 4, the torque the hip = −knee/2 equalities
    exert on the hips), `clearance_m` (lowest corner of the base box); and `snapshots` (len(snapshot_steps), nq):
    qpos after that many steps.
    """
    layout = layout or quad_layout(mj_model)
    data = mujoco.MjData(mj_model)
    data.qpos[:] = release_qpos(mj_model, layout, drop_height_m, q_ref)
    mujoco.mj_forward(mj_model, data)
    ctrls = [QueueController((1.0 - lam) * k_total, q_ref, delay, period, on, torque_limit) for _ in LEGS]
    k_passive = lam * k_total
    out = {"heights": np.full(n_steps, np.nan), "pitch_deg": np.full(n_steps, np.nan),
           "roll_deg": np.full(n_steps, np.nan), "knee_rad": np.full((n_steps, 4), np.nan),
           "grf_n": np.full(n_steps, np.nan), "hip_torque_nm": np.full((n_steps, 4), np.nan),
           "clearance_m": np.full(n_steps, np.nan)}
    half = np.array(layout.base_half_size_m)
    snaps = {k: None for k in snapshot_steps}
    if 0 in snaps:
        snaps[0] = data.qpos.copy()
    b = layout.base_qpos
    for i in range(n_steps):
        for j, ctrl in enumerate(ctrls):
            q = data.qpos[layout.knee_qpos[j]]
            data.qfrc_applied[layout.knee_dof[j]] = -k_passive * (q - q_ref) + ctrl.step(i, q)
        mujoco.mj_step(mj_model, data)
        if not np.all(np.isfinite(data.qpos)):
            break
        out["heights"][i] = data.qpos[b + 2]
        out["pitch_deg"][i], out["roll_deg"][i] = pitch_roll_deg(data.qpos[b + 3:b + 7])
        out["knee_rad"][i] = data.qpos[list(layout.knee_qpos)]
        out["grf_n"][i] = data.qfrc_constraint[layout.base_dof + 2]
        out["clearance_m"][i] = data.qpos[b + 2] - np.abs(data.xmat[layout.base_body].reshape(3, 3)[2]) @ half
        eq = data.efc_type[:data.nefc] == mujoco.mjtConstraint.mjCNSTR_EQUALITY
        out["hip_torque_nm"][i] = data.efc_force[:data.nefc][eq][:4] if eq.sum() >= 4 else np.nan
        if i + 1 in snaps:
            snaps[i + 1] = data.qpos.copy()
    out["snapshots"] = np.array([snaps[k] if snaps[k] is not None else np.full(mj_model.nq, np.nan)
                                 for k in snapshot_steps]).reshape(len(snapshot_steps), mj_model.nq)
    return out


def standing_knee_deg(knee_rest_deg: float, *, k_total: float, mj_model: mujoco.MjModel | None = None,
                      drop_height_m: float = 0.35, duration_s: float = 4.0) -> float:
    """Knee flexion (deg) at which the λ = 1 quadruped stands, for a spring rest angle `knee_rest_deg` (MuJoCo C)."""
    mj_model = mj_model or load_quadruped()
    n = int(round(duration_s / mj_model.opt.timestep))
    out = native_quadruped(mj_model, lam=1.0, k_total=k_total, q_ref=math.radians(knee_rest_deg), delay=0, period=1,
                           on=1, torque_limit=0.0, drop_height_m=drop_height_m, n_steps=n)
    return math.degrees(float(np.mean(out["knee_rad"][-n // 8:])))


def calibrate_knee_rest(target_knee_deg: float = 30.20, *, k_total: float = 4680.0 * 0.0189**2,
                        lo_deg: float = 15.0, hi_deg: float = 35.0) -> float:
    """Rest angle (deg, to 0.01°) at which the λ = 1 quadruped stands with its knees at `target_knee_deg`.

    The default target is the standing knee flexion of the calibrated λ = 1 single leg (final hip height
    0.321 m, q_d = 20.62°): 2·acos((0.321 − 0.012)/0.32) = 30.20°. Takes a few seconds on MuJoCo C.
    """
    from scipy.optimize import brentq

    mj_model = load_quadruped()
    deg = brentq(lambda d: standing_knee_deg(d, k_total=k_total, mj_model=mj_model) - target_knee_deg,
                 lo_deg, hi_deg, xtol=0.005)
    return round(deg, 2)


def native_case(mj_model: mujoco.MjModel, case, settings, layout: QuadLayout | None = None) -> dict[str, np.ndarray]:
    """`native_quadruped` for one QuadCase under QuadSettings (delays and periods rounded as grid.py does)."""
    from .grid import delay_steps, on_steps, period_steps

    dt = mj_model.opt.timestep
    per = int(period_steps(np.array([case.freq_hz]), dt)[0])
    return native_quadruped(mj_model, lam=case.lam, k_total=case.k_total, q_ref=math.radians(settings.knee_rest_deg),
                            delay=int(delay_steps(np.array([case.delay_ms * 1e-3]), dt)[0]), period=per,
                            on=int(on_steps(np.array([per]), np.array([case.duty]), settings.min_on_ms * 1e-3, dt)[0]),
                            torque_limit=settings.torque_limit_nm, drop_height_m=case.drop_height_m,
                            n_steps=int(round(settings.duration_s / dt)), layout=layout)


def native_verdict(out: dict[str, np.ndarray], criteria, layout: QuadLayout, dt: float) -> dict[str, Any]:
    """The verdict of a MuJoCo C run, in plain NumPy (an independent check of quadruped.quad_metrics)."""
    h = out["heights"]
    if not np.all(np.isfinite(h)):
        return {"status": "diverged", "viable": False}
    n_final = max(1, int(round(criteria.final_window_s / dt)))
    final = float(np.mean(h[-n_final:]))
    outside = np.flatnonzero(np.abs(h - final) > criteria.settle_band_m)
    settle = 0.0 if outside.size == 0 else (math.inf if outside[-1] == h.size - 1 else (outside[-1] + 2) * dt)
    tilt = np.maximum(np.abs(out["pitch_deg"][-n_final:]), np.abs(out["roll_deg"][-n_final:])).max()
    knee_final = out["knee_rad"][-n_final:].max()
    checks = [("base_contact", out["clearance_m"].min() <= criteria.base_contact_clearance_m),
              ("fell", final < criteria.min_final_height_m), ("tipped", tilt > criteria.max_final_tilt_deg),
              ("knee_at_limit", knee_final >= layout.knee_range_rad[1] - math.radians(criteria.knee_limit_margin_deg)),
              ("not_settled", settle > criteria.max_settling_s)]
    status = next((name for name, bad in checks if bad), "ok")
    return {"status": status, "viable": status == "ok", "final_height_m": final, "settling_time_s": settle,
            "min_height_m": float(h.min()), "peak_pitch_deg": float(np.abs(out["pitch_deg"]).max()),
            "peak_roll_deg": float(np.abs(out["roll_deg"]).max()),
            "peak_knee_deg": math.degrees(float(out["knee_rad"].max())),
            "min_base_clearance_m": float(out["clearance_m"].min()), "peak_grf_n": float(out["grf_n"].max()),
            "peak_hip_torque_nm": float(np.abs(out["hip_torque_nm"]).max())}


def solver_check(case_file=None, *, iterations: int = 100, ls_iterations: int = 50,
                 compare_s: float = 2.0) -> list[dict[str, Any]]:
    """The cases on MuJoCo C with the shipped (capped) solver and with a converged one (`iterations`).

    Per case: the largest base-height difference over the first `compare_s` seconds and over the whole run, and
    both verdicts (native_verdict). About 5 s for the seven paper cases.
    """
    from .quadruped_cases import load_cases

    case_file = case_file or load_cases()
    s = case_file.settings
    capped = load_quadruped(s.model or None, timestep_s=s.timestep_s)
    converged = load_quadruped(s.model or None, timestep_s=s.timestep_s)
    converged.opt.iterations, converged.opt.ls_iterations = iterations, ls_iterations
    layout = quad_layout(capped)
    n_cmp = int(round(compare_s / s.timestep_s))
    rows = []
    for case in case_file.cases:
        a = native_case(capped, case, s, layout)
        b = native_case(converged, case, s, layout)
        dh = np.abs(a["heights"] - b["heights"])
        rows.append({"case": case.case, "max_dh_landing_m": float(np.nanmax(dh[:n_cmp])),
                     "max_dh_run_m": float(np.nanmax(dh)),
                     "capped": native_verdict(a, case_file.criteria, layout, s.timestep_s),
                     "converged": native_verdict(b, case_file.criteria, layout, s.timestep_s)})
    return rows
