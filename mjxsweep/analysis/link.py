"""The simulated leg as the analytic module's pendulum, and the analytic verdict compared with the simulated one.

Standing on its foot, the leg has one degree of freedom: with the foot on the floor under the hip (the MJCF
equality hip = −knee/2), the knee flexion q fixes the whole pose,

    qpos(q) = [rail = 2 L cos(q/2) + r_foot,  hip = −q/2,  knee = q].

`knee_linearisation` linearises MuJoCo's own dynamics along that path: inertia Jᵀ M J (mj_fullM), damping
Jᵀ diag(dof_damping) J, gravity stiffness d²V/dq² (central difference of Jᵀ qfrc_bias at rest), J = dqpos/dq.
`leg_pendulum` does so at the landed equilibrium of a `SweepConfig`. On a results file (`storage.read_results`):
`analytic_viable` gives the analytic verdict per cell under one of three criteria (`CRITERIA`), `agreement` the share
of cells where it equals the simulated `viable`.

MuJoCo C and NumPy/SciPy only (no JAX). Units: m, rad, s, kg·m², Nm/rad, Nms/rad, Hz.
"""

from __future__ import annotations

import math
import warnings
from typing import Any

import mujoco
import numpy as np
import scipy.linalg
import scipy.optimize

from .pendulum import PendulumParams, stability_map
from ..core.config import ConfigError, SweepConfig
from ..core.grid import delay_steps, on_steps, period_steps
from ..robots import Layout, get_robot, make_config

# "stable": asymptotic stability of the sampled linear loop; "settles": its dominant decay rate and duty-averaged
# standing height against the simulation's thresholds; "response": the linear leg's landing run through the
# simulation's own viability rules (see `analytic_viable`).
CRITERIA = ("stable", "settles", "response")
# Central-difference step (rad) for d²V/dq²: truncation ~h²·V'''' and round-off ~eps·|V'|/h both stay below 1e-9.
FD_STEP_RAD = 1e-4
_BLOCK = 4096  # cells simulated at once by `linear_response` (bounds its memory to ~_BLOCK·n_steps floats)


# --------------------------------------------------------------------------------------------- the standing path


def _dof(mj_model: mujoco.MjModel, joint: str) -> int:
    return int(mj_model.jnt_dofadr[mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, joint)])


def _knee_range(mj_model: mujoco.MjModel) -> tuple[float, float]:
    knee = mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_JOINT, "knee")
    if mj_model.jnt_limited[knee]:
        return float(mj_model.jnt_range[knee, 0]), float(mj_model.jnt_range[knee, 1])
    return 0.0, math.pi - 1e-6


def standing_pose(mj_model: mujoco.MjModel, layout: Layout, q: float) -> tuple[np.ndarray, np.ndarray]:
    """(qpos (nq,), J (nv,)) of the leg standing on its foot at knee flexion q (rad); J = dqpos/dq in dof space."""
    qpos = mj_model.qpos0.copy()
    qpos[layout.height_qpos] = layout.standing_height(q)
    qpos[layout.hip_qpos[0]] = -0.5 * q
    qpos[layout.knee_qpos[0]] = q
    jac = np.zeros(mj_model.nv)
    jac[layout.height_dof] = -layout.segment_length_m * math.sin(0.5 * q)
    jac[_dof(mj_model, "hip")] = -0.5
    jac[layout.knee_dof[0]] = 1.0
    return qpos, jac


def _forward_at_rest(mj_model: mujoco.MjModel, data: mujoco.MjData, qpos: np.ndarray) -> None:
    data.qpos[:] = qpos
    data.qvel[:] = 0.0
    mujoco.mj_forward(mj_model, data)


def gravity_gradient(mj_model: mujoco.MjModel, layout: Layout, q: float, data: mujoco.MjData | None = None) -> float:
    """dV/dq (Nm/rad) along the standing path: Jᵀ qfrc_bias at rest (qfrc_bias = ∂V/∂qpos when qvel = 0).

    Negative for a bent leg: flexing lowers the body, so gravity pushes the knee further into flexion.
    """
    data = data or mujoco.MjData(mj_model)
    qpos, jac = standing_pose(mj_model, layout, q)
    _forward_at_rest(mj_model, data, qpos)
    return float(jac @ data.qfrc_bias)


def static_knee_angle(mj_model: mujoco.MjModel, layout: Layout, stiffness: float, rest_rad: float) -> float:
    """Knee flexion (rad) at which a knee spring `stiffness` (Nm/rad) about `rest_rad` holds the standing leg:
    stiffness·(q − rest) = −dV/dq, searched between the rest angle and the knee's upper limit.

    Raises ValueError when the spring cannot carry the weight before the knee stop (too soft) or when the weight
    does not load the spring at all.
    """
    data = mujoco.MjData(mj_model)
    hi = _knee_range(mj_model)[1]

    def balance(q: float) -> float:
        return stiffness * (q - rest_rad) + gravity_gradient(mj_model, layout, q, data)

    if balance(rest_rad) > 0.0:
        raise ConfigError(f"rest_rad: the weight does not flex the knee beyond the rest angle {rest_rad!r} rad")
    if balance(hi) <= 0.0:
        raise ConfigError(f"stiffness: {stiffness!r} Nm/rad cannot carry the leg's weight before the knee stop at "
                         f"{hi:g} rad; allowed: a stiffer knee")
    return float(scipy.optimize.brentq(balance, rest_rad, hi, xtol=1e-12, rtol=1e-12))


def knee_linearisation(mj_model: mujoco.MjModel, q_eq: float, k_total: float,
                       layout: Layout | None = None) -> PendulumParams:
    """Pendulum of the standing leg about knee flexion `q_eq` (rad), from the compiled MuJoCo model.

    inertia = Jᵀ M(q_eq) J (kg·m²; mj_fullM, so link masses, link inertias and armature are all in it),
    damping = Jᵀ diag(dof_damping) J (Nms/rad), mgl = d²V/dq² (Nm/rad; central difference of `gravity_gradient`,
    which carries the J′ᵀ ∂V/∂qpos term of the curved path); `k_total` (Nm/rad) is copied.
    The foot is taken as pinned: the softness of the contact and of the hip equality is not in it.
    """
    layout = layout or get_robot("leg").layout(mj_model)
    data = mujoco.MjData(mj_model)
    qpos, jac = standing_pose(mj_model, layout, q_eq)
    _forward_at_rest(mj_model, data, qpos)
    mass = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, data, mass)
    h = FD_STEP_RAD
    stiffness = (gravity_gradient(mj_model, layout, q_eq + h, data)
                 - gravity_gradient(mj_model, layout, q_eq - h, data)) / (2.0 * h)
    return PendulumParams(inertia=float(jac @ mass @ jac), damping=float(jac @ (mj_model.dof_damping * jac)),
                          k_total=float(k_total), mgl=float(stiffness))


def _model(config: SweepConfig) -> tuple[mujoco.MjModel, Layout]:
    robot = get_robot(config.robot)
    mj_model = robot.load(config.model or None, timestep_s=config.timestep_s)
    return mj_model, robot.layout(mj_model)


def equilibrium_knee(config: SweepConfig, final_height_m: float | None = None) -> float:
    """Knee flexion (rad) of the landed leg.

    Default (None): the static balance K_total·(q − q_d) = −dV/dq. It holds for every λ at 100 % duty (the motor
    then adds (1 − λ)K_total about the same rest angle q_d) and matches the settled MuJoCo knee to 1e-4 rad.
    Given a measured `final_height_m` (m): the inverse of `model.standing_height`. The measured height is ~2 mm
    below the rigid-contact one (the soft foot contact sinks under the weight), which this inversion turns into a
    knee ~0.05 rad too bent; use it only for heights of the rigid-contact kinematics.
    """
    mj_model, layout = _model(config)
    if final_height_m is None:
        return static_knee_angle(mj_model, layout, config.scalar("k_total"), math.radians(config.knee_rest_deg))
    ratio = (float(final_height_m) - layout.foot_radius_m) / layout.leg_length_m
    if not (math.isfinite(ratio) and 0.0 < ratio < 1.0):
        raise ConfigError(f"final_height_m: {final_height_m!r} m is out of range; allowed: {layout.foot_radius_m:g} m "
                         f"< final_height_m < {layout.leg_length_m + layout.foot_radius_m:g} m")
    return 2.0 * math.acos(ratio)


def leg_pendulum(config: SweepConfig, final_height_m: float | None = None) -> PendulumParams:
    """Knee-space linear model of the landed leg of `config` (its model, k_total, knee_rest_deg, timestep_s).

    Linearised at `equilibrium_knee(config, final_height_m)` (the static balance by default).
    """
    mj_model, layout = _model(config)
    return knee_linearisation(mj_model, equilibrium_knee(config, final_height_m), config.scalar("k_total"), layout)


# --------------------------------------------------------------------------------------------- landing inputs


def touchdown(config: SweepConfig) -> tuple[int, float]:
    """(first physics step with the foot on the floor, knee rate just after touchdown (rad/s)).

    The leg falls freely from drop_height_m with the knee at q_d until the foot reaches the floor; the impact is
    taken as plastic onto the standing path: q̇⁺ = Jᵀ M v⁻ / Jᵀ M J (the least-kinetic-energy projection of the
    falling velocity v⁻), evaluated at q_d.
    """
    mj_model, layout = _model(config)
    rest = math.radians(config.knee_rest_deg)
    g = float(np.linalg.norm(mj_model.opt.gravity))
    fall = max(config.scalar("drop_height_m") - layout.standing_height(rest), 0.0)
    data = mujoco.MjData(mj_model)
    qpos, jac = standing_pose(mj_model, layout, rest)
    _forward_at_rest(mj_model, data, qpos)
    mass = np.zeros((mj_model.nv, mj_model.nv))
    mujoco.mj_fullM(mj_model, data, mass)
    v_minus = np.zeros(mj_model.nv)
    v_minus[layout.height_dof] = -math.sqrt(2.0 * g * fall)
    step = int(math.floor(math.sqrt(2.0 * fall / g) / config.timestep_s + 0.5))
    return step, float(jac @ mass @ v_minus / (jac @ mass @ jac))


def _timing(config: SweepConfig, axes: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per-cell λ, period N, delay D, on-time A (whole steps, the simulation's rounding), C order over the axes."""
    dt = config.timestep_s
    lam, delay, freq, duty = np.meshgrid(*(np.asarray(axes[k], float) for k in ("lam", "delay_s", "freq_hz", "duty")),
                                         indexing="ij")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # a file's axes are already rounded to whole steps
        period = period_steps(freq.ravel(), dt)
        dly = delay_steps(delay.ravel(), dt)
    return {"lam": lam.ravel(), "period": period, "delay": dly,
            "on": on_steps(period, duty.ravel(), config.min_on_ms * 1e-3, dt), "shape": lam.shape}


def mean_stiffness(config: SweepConfig, axes: dict[str, np.ndarray]) -> np.ndarray:
    """Period-averaged knee stiffness (Nm/rad), (lam, delay, freq, duty): (λ + (1 − λ)A/N)·K_total.

    The motor acts only A of every N steps, so its mean stiffness is (A/N)(1 − λ)K_total; it sets where the
    duty-cycled leg settles.
    """
    t = _timing(config, axes)
    share = t["on"] / t["period"]
    return (config.scalar("k_total") * (t["lam"] + (1.0 - t["lam"]) * share)).reshape(t["shape"])


def _standing_equilibria(config: SweepConfig, stiffness: np.ndarray) -> dict[float, float]:
    """Static knee angle (rad) per distinct stiffness (Nm/rad); nan where the leg cannot stand."""
    mj_model, layout = _model(config)
    rest = math.radians(config.knee_rest_deg)
    out = {}
    for k in np.unique(stiffness):
        try:
            out[float(k)] = static_knee_angle(mj_model, layout, float(k), rest)
        except ValueError:
            out[float(k)] = math.nan
    return out


def predicted_final_height(config: SweepConfig, axes: dict[str, np.ndarray]) -> np.ndarray:
    """Standing hip height (m) under the period-averaged stiffness, (lam, delay, freq, duty); −inf: cannot stand."""
    layout = _model(config)[1]
    stiffness = np.round(mean_stiffness(config, axes), 12)  # equal shares must share one root solve
    angle = _standing_equilibria(config, stiffness)
    height = {k: (layout.standing_height(q) if math.isfinite(q) else -math.inf) for k, q in angle.items()}
    return np.vectorize(height.__getitem__, otypes=[float])(stiffness)


def settling_rate_per_s(config: SweepConfig) -> float:
    """Largest growth rate (1/s, < 0) whose envelope e^{rate·t} shrinks to settle_band within the stance time
    max_settling_s − (touchdown time): settling is timed from release, and the leg is airborne until touchdown.
    From the config alone; nothing is fitted to a simulation.
    """
    stance = config.max_settling_s - touchdown(config)[0] * config.timestep_s
    return math.log(config.settle_band) / stance if stance > 0.0 else -math.inf


# --------------------------------------------------------------------------------------------- the linear landing


def _zoh(inertia: float, damping: float, stiffness: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    aug = np.zeros((3, 3))
    aug[0, 1] = 1.0
    aug[1, 0] = -stiffness / inertia
    aug[1, 1] = -damping / inertia
    aug[1, 2] = 1.0 / inertia
    e = scipy.linalg.expm(aug * dt)  # [[Φ, Γ], [0, 1]]: exact over one step with the torque held
    return e[:2, :2], e[:2, 2]


def _land(config: SweepConfig, layout: Layout, knee_range: tuple[float, float], cells: dict[str, np.ndarray],
          touch: tuple[int, float], band: float) -> tuple[np.ndarray, np.ndarray]:
    """Settling time (s) and final height (m), (n,), of n linear landings; `cells` holds per-cell (n, ...) arrays
    phi, gamma (one-step ZOH), q_eq, k_active, share and the step counts period, delay, on."""
    n_steps, dt = config.n_steps, config.timestep_s
    step0, rate0 = touch
    lo, hi = knee_range
    c = cells
    n = c["q_eq"].size
    offset = c["q_eq"] - math.radians(config.knee_rest_deg)
    preload = c["share"] * c["k_active"] * offset
    hist_len = int(c["delay"].max() + c["period"].max() + 1)
    hist = np.repeat(-offset[:, None], hist_len, axis=1)  # the samples taken in flight: knee at q_d
    x = np.stack([-offset, np.full(n, rate0)], axis=1)
    heights = np.full((n, n_steps), math.inf)  # airborne: outside any band
    rows = np.arange(n)
    with np.errstate(over="ignore", invalid="ignore"):  # unstable cells may overflow; they never settle
        for i in range(step0, n_steps):
            hist[:, i % hist_len] = x[:, 0]
            # the timing rule of controller.py: the command due at step i comes from the latest sample whose
            # delayed window has opened
            since = i - c["delay"]
            phase = np.remainder(since, c["period"])
            active = (since >= 0) & (phase < c["on"])
            sampled = hist[rows, np.remainder(since - phase, hist_len)]
            command = np.clip(-c["k_active"] * (sampled + offset), -config.torque_limit_nm, config.torque_limit_nm)
            u = preload + np.where(active, command, 0.0)
            x = np.einsum("cij,cj->ci", c["phi"], x) + c["gamma"] * u[:, None]
            knee = np.clip(c["q_eq"] + np.nan_to_num(x[:, 0], nan=hi, posinf=hi, neginf=lo), lo, hi)
            heights[:, i] = layout.leg_length_m * np.cos(0.5 * knee) + layout.foot_radius_m
    diverged = ~np.all(np.isfinite(x), axis=1)
    final = heights[:, -max(1, int(round(config.final_window_s / dt))):].mean(axis=1)
    outside = ~(np.abs(heights - final[:, None]) <= band)
    last = np.where(outside.any(axis=1), n_steps - 1 - np.argmax(outside[:, ::-1], axis=1), -1)
    settle = np.where(diverged | (last == n_steps - 1), math.inf, (last + 2) * dt)  # metrics.settling_time
    return settle, np.where(diverged, math.nan, final)


def linear_response(data: dict[str, Any]) -> dict[str, np.ndarray]:
    """The linear leg's drop landing in every cell of a results file, scored like the simulation.

    Per cell, the leg is linearised (`knee_linearisation`) at its own standing equilibrium q_eq under the
    period-averaged stiffness (`mean_stiffness`; at 100 % duty, `leg_pendulum`'s). From touchdown (`touchdown`: knee
    at q_d, plastic impact) it runs I δ̈ + B δ̇ + (K_p + mgl) δ = s K_a c + τ_m with an exact zero-order hold over dt,
    δ = q − q_eq, c = q_eq − q_d, s = A/N, τ_m the simulation's controller: −K_a (q(t_k) − q_d) sampled every N
    steps, applied D steps later for A steps, bounded by torque_limit_nm, zero elsewhere (s K_a c is the part of the
    weight that the spring alone does not carry at q_eq: the mean of τ_m balances it). Hip height: `standing_height`
    of the knee angle (clipped to the joint range). Scored as the simulation: final height = mean over
    final_window_s; settling time from release until the height stays within final ± settle_band·(drop_height_m −
    the linear λ = 1 final height), inf if never.

    Returns settling_time_s (s), final_height_m (m; nan where the averaged spring cannot hold the leg before the
    knee stop), stands (bool), q_eq_rad, each (lam, delay, freq, duty).
    """
    config = _config(data)
    mj_model, layout = _model(config)
    t = _timing(config, data["axes"])
    stiffness = np.round(mean_stiffness(config, data["axes"]).ravel(), 12)  # equal shares share one root solve
    angle = _standing_equilibria(config, stiffness)
    q_eq = np.array([angle[float(k)] for k in stiffness])
    stands = np.isfinite(q_eq)
    plants = {k: knee_linearisation(mj_model, q, config.scalar("k_total"), layout) for k, q in angle.items() if math.isfinite(q)}
    k_passive = t["lam"] * config.scalar("k_total")
    zoh: dict[tuple[float, float], tuple[np.ndarray, np.ndarray]] = {}
    for k, kp in {(float(a), float(b)) for a, b in zip(stiffness[stands], k_passive[stands])}:
        p = plants[k]
        zoh[(k, kp)] = _zoh(p.inertia, p.damping, kp + p.mgl, config.timestep_s)
    touch = touchdown(config)
    band = config.settle_band * (config.scalar("drop_height_m") - layout.standing_height(equilibrium_knee(config)))

    settle = np.full(q_eq.shape, math.inf)
    final = np.full(q_eq.shape, math.nan)
    todo = np.flatnonzero(stands)
    for start in range(0, todo.size, _BLOCK):
        idx = todo[start:start + _BLOCK]
        pairs = [zoh[(float(stiffness[i]), float(k_passive[i]))] for i in idx]
        cells = {"phi": np.stack([p[0] for p in pairs]), "gamma": np.stack([p[1] for p in pairs]),
                 "q_eq": q_eq[idx], "k_active": config.scalar("k_total") - k_passive[idx],
                 "share": t["on"][idx] / t["period"][idx],
                 "period": t["period"][idx], "delay": t["delay"][idx], "on": t["on"][idx]}
        settle[idx], final[idx] = _land(config, layout, _knee_range(mj_model), cells, touch, band)
    shape = t["shape"]
    return {"settling_time_s": settle.reshape(shape), "final_height_m": final.reshape(shape),
            "stands": stands.reshape(shape), "q_eq_rad": q_eq.reshape(shape)}


# --------------------------------------------------------------------------------------------- verdicts


def _config(data: dict[str, Any]) -> SweepConfig:
    return make_config(data["config"])


def _stability(data: dict[str, Any], params: PendulumParams) -> dict[str, np.ndarray]:
    config = _config(data)
    ax = data["axes"]
    return stability_map(params, ax["lam"], ax["delay_s"], ax["freq_hz"], ax["duty"], dt=config.timestep_s,
                         min_on_s=config.min_on_ms * 1e-3)


def analytic_stable(data: dict[str, Any]) -> np.ndarray:
    """Sampled-data stability, (lam, delay, freq, duty) bool, of `leg_pendulum` on a results file's axes and timing.

    `data` is `storage.read_results(path)` or any dict with its `axes` and `config`. dt = timestep_s,
    min_on_s = min_on_ms·1e-3.
    """
    return _stability(data, leg_pendulum(_config(data)))["stable"]


def analytic_viable(data: dict[str, Any], criterion: str = "stable") -> np.ndarray:
    """Analytic verdict, (lam, delay, freq, duty) bool, for a results file.

    "stable": the sampled linear loop is asymptotically stable (spectral radius < 1) = `analytic_stable`.
    "settles": the simulation's thresholds carried over to the same linear loop: growth rate f·ln ρ at most
      `settling_rate_per_s(config)` (the slowest mode decays into the band within the stance time), and the
      standing height under the period-averaged stiffness (`predicted_final_height`) at least min_final_height_m.
    "response": `linear_response` settles within max_settling_s with a final height of at least min_final_height_m
      (the simulation's own `viable` rule, applied to the linear leg's landing).
    All three use only the config and the MuJoCo model; nothing is fitted to the simulated verdicts.
    """
    if criterion not in CRITERIA:
        raise ConfigError(f"criterion: {criterion!r} is not known; allowed: {', '.join(CRITERIA)}")
    config = _config(data)
    if criterion == "response":
        r = linear_response(data)
        return r["stands"] & (r["settling_time_s"] <= config.max_settling_s) & (
            r["final_height_m"] >= config.min_final_height_m)
    result = _stability(data, leg_pendulum(config))
    if criterion == "stable":
        return result["stable"]
    fast = result["growth_rate_per_s"] <= settling_rate_per_s(config)
    return fast & (predicted_final_height(config, data["axes"]) >= config.min_final_height_m)


def agreement(data: dict[str, Any], criterion: str = "stable") -> dict[str, Any]:
    """How often the analytic verdict `analytic_viable(data, criterion)` equals the simulated `viable`.

    Plain floats, ints and lists (JSON-serialisable):
      criterion; cells; share (all cells that agree, 0..1); share_by_freq_duty ([freq][duty], over λ × delay) with
      its axes freq_hz, duty; sim_viable_analytic_unstable and analytic_viable_sim_failed (counts of the two
      disagreements); sim_viable_share, analytic_viable_share; params (the `leg_pendulum` model: inertia, damping,
      k_total, mgl, q_eq_rad).
    """
    config = _config(data)
    analytic = np.asarray(analytic_viable(data, criterion), bool)
    viable = np.asarray(data["metrics"]["viable"], bool)
    if viable.shape != analytic.shape:
        raise ConfigError(f"metrics.viable: shape {viable.shape} does not match the axes' {analytic.shape}")
    agree = analytic == viable
    q_eq = equilibrium_knee(config)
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
                   "mgl": params.mgl, "q_eq_rad": q_eq},
    }
