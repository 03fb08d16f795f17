"""The simulated leg as the analytic module's pendulum, and the analytic verdict compared with the simulated one.

The leg standing on its foot has one degree of freedom: with the foot on the floor under the hip (the MJCF equality
hip = −knee/2), the knee flexion q fixes the whole pose,

    qpos(q) = [rail = 2 L cos(q/2) + r_foot,  hip = −q/2,  knee = q].

`leg_pendulum` linearises MuJoCo's own dynamics along that path at the standing equilibrium: inertia Jᵀ M J,
damping Jᵀ diag(dof_damping) J (J = dqpos/dq) and the gravity stiffness d²V/dq², numerically from `qfrc_bias`.
`analytic_viable` runs `analysis.stability_map` with it on a results file's axes and the simulation's timing;
`agreement` counts the cells where the analytic verdict equals the simulated `viable`.

MuJoCo C and NumPy/SciPy only (no JAX), so it runs next to a sweep without touching the device.
Units: m, rad, s, kg·m², Nm/rad, Nms/rad, Hz.
"""

from __future__ import annotations

import math
from typing import Any

import mujoco
import numpy as np
import scipy.optimize

from .analysis import PendulumParams, stability_map
from .config import SweepConfig, make_config
from .model import LegLayout, leg_layout, load_model, standing_height

CRITERIA = ("stable", "settles")
# Central-difference step (rad) for d²V/dq²: truncation ~h²·V'''' and round-off ~eps·|V'|/h are both < 1e-9 Nm/rad.
FD_STEP_RAD = 1e-4


# --------------------------------------------------------------------------------------------- the standing path


def _dof(mj_model: mujoco.MjModel, joint: str) -> int:
    return int(mj_model.jnt_dofadr[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def standing_pose(mj_model: mujoco.MjModel, layout: LegLayout, q: float) -> tuple[np.ndarray, np.ndarray]:
    """(qpos (nq,), J (nv,)) of the leg standing on its foot with knee flexion q (rad); J = dqpos/dq in dof space."""
    half_leg = 0.5 * layout.leg_length_m
    qpos = mj_model.qpos0.copy()
    qpos[layout.rail_qpos] = standing_height(layout, q)
    qpos[layout.hip_qpos] = -0.5 * q
    qpos[layout.knee_qpos] = q
    jac = np.zeros(mj_model.nv)
    jac[layout.rail_dof] = -half_leg * math.sin(0.5 * q)
    jac[_dof(mj_model, "hip")] = -0.5
    jac[layout.knee_dof] = 1.0
    return qpos, jac


def _at(mj_model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> None:
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(mj_model, data)


def gravity_gradient(mj_model: mujoco.MjModel, layout: LegLayout, q: float, data: mujoco.MjData | None = None) -> float:
    """dV/dq (Nm/rad) along the standing path: Jᵀ qfrc_bias at rest (qfrc_bias = ∂V/∂qpos when qvel = 0).

    Negative for a bent leg: flexing lowers the body, so gravity pushes the knee further into flexion.
    """
    data = data or mujoco.MjData(mj_model)
    qpos, jac = standing_pose(mj_model, layout, q)
    _at(mj_model, data, qpos)
    return float(jac @ data.qfrc_bias)


def static_knee_angle(mj_model: mujoco.MjModel, layout: LegLayout, stiffness: float, rest_rad: float,
                      hi_rad: float | None = None) -> float:
    """Knee flexion (rad) at which a knee spring `stiffness` (Nm/rad) about `rest_rad` holds the standing leg:
    stiffness·(q − rest) = −dV/dq. Raises ValueError when there is no such angle below `hi_rad` (default: the
    knee's upper joint limit), i.e. when the spring is too soft to carry the weight before the stop.
    """
    knee = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, "knee")
    if hi_rad is None:
        hi_rad = float(mj_model.jnt_range[knee, 1]) if mj_model.jnt_limited[knee] else math.pi - 1e-6
    data = mujoco.MjData(mj_model)

    def balance(q: float) -> float:
        return stiffness * (q - rest_rad) + gravity_gradient(mj_model, layout, q, data)

    lo = rest_rad
    if balance(lo) > 0.0:  # the weight already holds the leg straighter than rest (no load): nothing to balance
        raise ValueError(f"stiffness: no standing equilibrium above the rest angle {rest_rad!r} rad")
    if balance(hi_rad) <= 0.0:
        raise ValueError(f"stiffness: {stiffness!r} Nm/rad cannot carry the leg's weight before the knee reaches "
                         f"{hi_rad:.3f} rad; allowed: a stiffer spring")
    return float(scipy.optimize.brentq(balance, lo, hi_rad, xtol=1e-12, rtol=1e-12))


def knee_linearisation(mj_model: mujoco.MjModel, q_eq: float, k_total: float,
                       layout: LegLayout | None = None) -> PendulumParams:
    """Pendulum of the standing leg about knee flexion `q_eq` (rad), from the compiled MuJoCo model.

    inertia = Jᵀ M(q_eq) J (kg·m², mj_fullM), damping = Jᵀ diag(dof_damping) J (Nms/rad),
    mgl = d²V/dq² (Nm/rad, central difference of `gravity_gradient`, which includes the J′ᵀ ∂V/∂qpos term);
    `k_total` (Nm/rad) is copied. The foot is taken as pinned to the floor: contact and equality softness are not in it.
    """
    layout = layout or leg_layout(mj_model)
    data = mujoco.MjData(mj_model)
    qpos, jac = standing_pose(mj_model, layout, q_eq)
    _at(mj_model, data, qpos)
    mass = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, data, mass)
    h = FD_STEP_RAD
    stiffness = (gravity_gradient(mj_model, layout, q_eq + h, data)
                 - gravity_gradient(mj_model, layout, q_eq - h, data)) / (2.0 * h)
    return PendulumParams(inertia=float(jac @ mass @ jac), damping=float(jac @ (mj_model.dof_damping * jac)),
                          k_total=float(k_total), mgl=float(stiffness))


def _model(config: SweepConfig) -> tuple[mujoco.MjModel, LegLayout]:
    mj_model = load_model(config.model or None, timestep_s=config.timestep_s)
    return mj_model, leg_layout(mj_model)


def equilibrium_knee(config: SweepConfig, final_height_m: float | None = None) -> float:
    """Knee flexion (rad) of the landed leg.

    Default (None): the static balance K_total·(q − q_d) = −dV/dq, the equilibrium of every λ at 100 % duty (the
    motor then adds (1 − λ)K_total about the same rest angle, so the total is λ-independent). Given a measured
    `final_height_m` (m): the inverse of `model.standing_height`. The default is preferred: the simulated hip sits
    ~2 mm below the rigid-contact height (the soft foot contact sinks under the weight), which inverting the height
    turns into a knee angle ~0.05 rad too bent (see docs/analysis.md).
    """
    mj_model, layout = _model(config)
    if final_height_m is None:
        return static_knee_angle(mj_model, layout, config.k_total, math.radians(config.knee_rest_deg))
    ratio = (float(final_height_m) - layout.foot_radius_m) / layout.leg_length_m
    if not (math.isfinite(ratio) and 0.0 < ratio < 1.0):
        raise ValueError(f"final_height_m: {final_height_m!r} m is out of range; allowed: foot radius "
                         f"{layout.foot_radius_m:g} m < height < {layout.leg_length_m + layout.foot_radius_m:g} m")
    return 2.0 * math.acos(ratio)


def leg_pendulum(config: SweepConfig, final_height_m: float | None = None) -> PendulumParams:
    """Knee-space linear model of the landed leg for `config` (its model, k_total and knee_rest_deg).

    q_eq from `equilibrium_knee(config, final_height_m)` (static balance by default), then `knee_linearisation`.
    """
    mj_model, layout = _model(config)
    return knee_linearisation(mj_model, equilibrium_knee(config, final_height_m), config.k_total, layout)


# --------------------------------------------------------------------------------------------- verdicts


def _config(data: dict[str, Any]) -> SweepConfig:
    return make_config(data["config"])


def _stability(data: dict[str, Any], params: PendulumParams) -> dict[str, np.ndarray]:
    config = _config(data)
    ax = data["axes"]
    return stability_map(params, ax["lam"], ax["delay_s"], ax["freq_hz"], ax["duty"], dt=config.timestep_s,
                         min_on_s=config.min_on_ms * 1e-3)


def analytic_stable(data: dict[str, Any]) -> np.ndarray:
    """Sampled-data stability (lam, delay, freq, duty) bool of `leg_pendulum` on a results file's axes and timing.

    `data` is `storage.read_results(path)` (or a dict with its `axes` and `config`).
    """
    return _stability(data, leg_pendulum(_config(data)))["stable"]


def flight_time_s(config: SweepConfig) -> float:
    """Free fall (s) from release (hip at drop_height_m, knee at q_d, at rest) to touchdown of the foot."""
    mj_model, layout = _model(config)
    fall = config.drop_height_m - standing_height(layout, math.radians(config.knee_rest_deg))
    g = float(np.linalg.norm(mj_model.opt.gravity))
    return math.sqrt(2.0 * max(fall, 0.0) / g)


def settling_rate_per_s(config: SweepConfig) -> float:
    """Largest growth rate (1/s, < 0) whose envelope e^{rate·t} shrinks to settle_band within the stance time.

    Stance time = max_settling_s − flight_time_s (settling is timed from release; the leg is airborne until
    touchdown). Derived from the config alone, nothing fitted to a simulation.
    """
    stance = config.max_settling_s - flight_time_s(config)
    if stance <= 0.0:
        return -math.inf
    return math.log(config.settle_band) / stance


def mean_stiffness(config: SweepConfig, lam: np.ndarray, freq_hz: np.ndarray, duty: np.ndarray) -> np.ndarray:
    """Period-averaged knee stiffness (Nm/rad) (lam, freq, duty): λK + (A/N)(1 − λ)K, A/N the on-share in whole steps."""
    from .grid import on_steps, period_steps  # noqa: PLC0415 (grid warns on rounding; keep it out of import time)
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        period = period_steps(np.asarray(freq_hz, float), config.timestep_s)
    on = on_steps(period[:, None], np.asarray(duty, float)[None, :], config.min_on_ms * 1e-3, config.timestep_s)
    share = on / period[:, None]
    lam = np.asarray(lam, float)[:, None, None]
    return config.k_total * (lam + (1.0 - lam) * share[None])


def predicted_final_height(config: SweepConfig, stiffness: np.ndarray) -> np.ndarray:
    """Standing hip height (m) under a knee stiffness (Nm/rad, any shape) about q_d; −inf where it cannot stand."""
    mj_model, layout = _model(config)
    rest = math.radians(config.knee_rest_deg)
    out = np.empty(np.shape(stiffness))
    cache: dict[float, float] = {}
    for idx, k in np.ndenumerate(np.asarray(stiffness, float)):
        if k not in cache:
            try:
                cache[k] = standing_height(layout, static_knee_angle(mj_model, layout, k, rest))
            except ValueError:
                cache[k] = -math.inf
        out[idx] = cache[k]
    return out


def analytic_viable(data: dict[str, Any], criterion: str = "stable") -> np.ndarray:
    """Analytic verdict (lam, delay, freq, duty) bool for a results file.

    "stable": the linear sampled-data loop is asymptotically stable (spectral radius < 1), = `analytic_stable`.
    "settles": the simulation's own criteria carried over to the linear model, from the config alone: growth rate
      f·ln ρ <= `settling_rate_per_s(config)` (the dominant mode decays into the settling band within the stance
      time), and the standing height under the period-averaged stiffness (λ + (1 − λ)A/N)K_total is at least
      min_final_height_m (the duty cycle softens the mean spring, so the leg settles lower).
    """
    if criterion not in CRITERIA:
        raise ValueError(f"criterion: {criterion!r} is not known; allowed: {', '.join(CRITERIA)}")
    config = _config(data)
    result = _stability(data, leg_pendulum(config))
    if criterion == "stable":
        return result["stable"]
    ax = data["axes"]
    fast = result["growth_rate_per_s"] <= settling_rate_per_s(config)
    height = predicted_final_height(config, mean_stiffness(config, ax["lam"], ax["freq_hz"], ax["duty"]))
    high = height >= config.min_final_height_m  # (lam, freq, duty)
    return fast & high[:, None, :, :]


def agreement(data: dict[str, Any], criterion: str = "stable") -> dict[str, Any]:
    """How often the analytic verdict (`analytic_viable(data, criterion)`) equals the simulated `viable`.

    Returns plain floats, ints and lists (JSON-serialisable):
      share: fraction of all cells that agree; share_by_freq_duty: [freq][duty] fractions (over λ × delay);
      sim_viable_analytic_unstable, analytic_viable_sim_failed: counts of the two disagreements; cells;
      sim_viable_share, analytic_viable_share; criterion; freq_hz, duty (the nested list's axes);
      params: the linear model (inertia, damping, k_total, mgl) and q_eq_rad.
    """
    config = _config(data)
    analytic = analytic_viable(data, criterion)
    viable = np.asarray(data["metrics"]["viable"], bool)
    if viable.shape != analytic.shape:
        raise ValueError(f"metrics.viable: shape {viable.shape} does not match the axes {analytic.shape}")
    agree = analytic == viable
    params = leg_pendulum(config)
    return {
        "criterion": criterion,
        "cells": int(agree.size),
        "share": float(agree.mean()),
        "share_by_freq_duty": agree.mean(axis=(0, 1)).tolist(),
        "freq_hz": np.asarray(data["axes"]["freq_hz"], float).tolist(),
        "duty": np.asarray(data["axes"]["duty"], float).tolist(),
        "sim_viable_analytic_unstable": int((viable & ~analytic).sum()),
        "analytic_viable_sim_failed": int((analytic & ~viable).sum()),
        "sim_viable_share": float(viable.mean()),
        "analytic_viable_share": float(analytic.mean()),
        "params": {"inertia": params.inertia, "damping": params.damping, "k_total": params.k_total,
                   "mgl": params.mgl, "q_eq_rad": equilibrium_knee(config)},
    }
