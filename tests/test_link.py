"""The leg's knee-space linear model against independent computations, and the analytic-vs-simulated verdicts.

References: the leg's kinematics written out by hand from the compiled body frames (not MuJoCo's mass matrix or
bias forces), the point-mass formula of `analysis.leg_linearisation`, a settled MuJoCo C landing, and a closed-form
(matrix exponential) landing. Synthetic results dicts stand in for sweep files. CPU, a few seconds.
"""

from __future__ import annotations

import json
import math

import mujoco
import numpy as np
import pytest

from mjxsweep.analysis import pendulum as an
from mjxsweep.analysis import link
from mjxsweep.core.config import make_config
from mjxsweep.robots import get_robot

LEG = get_robot("leg")
load_model = LEG.load
leg_layout = LEG.layout
standing_height = lambda layout, q: layout.standing_height(q)

REL = 1e-6  # model quantities vs the hand-written kinematics (finite differences, ~1e-8 measured)
G = 9.81


@pytest.fixture(scope="module")
def config():
    return make_config({})


@pytest.fixture(scope="module")
def model():
    m = load_model()
    return m, leg_layout(m)


# ---------------------------------------------------------------------------------------------- references


def chain(m: mujoco.MjModel, q: float):
    """Per moving body: (mass, I_yy, CoM (x, z) as a function of q, absolute pitch rate dθ/dq), by hand.

    Body frame on the rail at the standing height; the thigh pitches by the hip angle −q/2, the shank and the foot
    by −q/2 + q = q/2 (hinges about +y: (x, z) → (x cos θ + z sin θ, −x sin θ + z cos θ)).
    """
    names = ["body", "thigh", "shank", "foot"]
    ids = [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in names]
    assert np.allclose(m.jnt_pos, 0.0) and np.allclose(m.body_iquat[ids], [1, 0, 0, 0])
    L2 = 2 * np.linalg.norm(m.body_pos[ids[2]])
    r = m.geom_size[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "foot"), 0]
    rate = {"body": 0.0, "thigh": -0.5, "shank": 0.5, "foot": 0.5}

    def rot(theta, x, z):
        return x * np.cos(theta) + z * np.sin(theta), -x * np.sin(theta) + z * np.cos(theta)

    def com(qq, name):
        origin = np.array([0.0, L2 * np.cos(qq / 2) + r])
        theta = 0.0
        for n, b in zip(names, ids):
            if n != "body":
                origin = origin + np.array(rot(theta, m.body_pos[b, 0], m.body_pos[b, 2]))
                theta = rate[n] * qq
            if n == name:
                return origin + np.array(rot(theta, m.body_ipos[b, 0], m.body_ipos[b, 2]))

    return [(m.body_mass[b], m.body_inertia[b, 1], (lambda qq, n=n: com(qq, n)), rate[n]) for n, b in zip(names, ids)]


def hand_linearisation(m: mujoco.MjModel, q: float) -> tuple[float, float, float]:
    """(inertia, d²V/dq², knee rate after a plastic landing at q) from the hand-written kinematics."""
    h = 1e-5
    inertia = momentum = 0.0
    v = lambda qq: sum(mass * G * pos(qq)[1] for mass, _, pos, _ in chain(m, qq))
    for mass, iyy, pos, rate in chain(m, q):
        dp = (pos(q + h) - pos(q - h)) / (2 * h)
        inertia += mass * dp @ dp + iyy * rate**2
        momentum += mass * dp[1]  # falling velocity (0, −v0) for every body: p_q = −v0 Σ m dz/dq
    hh = 1e-4
    stiffness = (v(q + hh) - 2 * v(q) + v(q - hh)) / hh**2
    return inertia, stiffness, momentum / inertia


# ---------------------------------------------------------------------------------------------- linear model


@pytest.mark.parametrize("q", [0.3, 0.6, 1.2])
def test_linearisation_matches_hand_kinematics(model, q):
    m, lay = model
    p = link.knee_linearisation(m, q, 1.0, lay)
    inertia, stiffness, _ = hand_linearisation(m, q)
    assert p.inertia == pytest.approx(inertia, rel=REL)
    assert p.mgl == pytest.approx(stiffness, rel=REL)
    assert p.mgl < 0  # gravity destabilises the bent leg
    assert p.damping == pytest.approx(0.05 + 0.01 / 4, rel=1e-12)  # knee + hip seen at half the rate


def test_touchdown_rate_is_plastic_impact(config, model):
    m, lay = model
    step, rate = link.touchdown(config)
    q_d = math.radians(config.knee_rest_deg)
    fall = config.scalar("drop_height_m") - standing_height(lay, q_d)
    assert step == round(math.sqrt(2 * fall / G) / config.timestep_s)
    v0 = math.sqrt(2 * G * fall)
    assert rate == pytest.approx(-v0 * hand_linearisation(m, q_d)[2], rel=REL)
    assert rate > 0  # landing flexes the knee


def test_point_mass_part_is_analysis_leg_linearisation(config, model):
    """With the links made massless and 0.6 kg at the hip, MuJoCo's linearisation is the closed form; the real
    links add rotational inertia and carry mass lower (the foot not at all), so inertia up, |mgl| down."""
    m, lay = model
    q = link.equilibrium_knee(config)
    point = load_model()
    for name in ("thigh", "shank", "foot"):
        b = mujoco.mj_name2id(point, mujoco.mjtObj.mjOBJ_BODY, name)
        point.body_mass[b], point.body_inertia[b] = 1e-12, 1e-15
    body = mujoco.mj_name2id(point, mujoco.mjtObj.mjOBJ_BODY, "body")
    total = float(m.body_mass.sum())
    point.body_mass[body] = total
    got = link.knee_linearisation(point, q, config.scalar("k_total"), lay)
    want = an.leg_linearisation(total, lay.segment_length_m, q, knee_damping=0.05, hip_damping=0.01,
                                k_total=config.scalar("k_total"))
    for field in ("inertia", "damping", "mgl", "k_total"):
        assert getattr(got, field) == pytest.approx(getattr(want, field), rel=1e-8), field
    full = link.leg_pendulum(config)
    assert full.inertia > 1.1 * want.inertia and abs(full.mgl) < 0.95 * abs(want.mgl)


def test_equilibrium_is_where_mujoco_settles(config, model):
    m, lay = model
    q_d = math.radians(config.knee_rest_deg)
    q_eq = link.equilibrium_knee(config)
    assert config.scalar("k_total") * (q_eq - q_d) == pytest.approx(-link.gravity_gradient(m, lay, q_eq), abs=1e-10)
    # λ = 1 landing on MuJoCo C (spring only), as in the sweep's reference run
    d = mujoco.MjData(m)
    qpos, _ = link.standing_pose(m, lay, q_d)
    d.qpos[:] = qpos
    d.qpos[lay.height_qpos] = config.scalar("drop_height_m")
    for _ in range(1500):
        d.qfrc_applied[lay.knee_dof[0]] = -config.scalar("k_total") * (d.qpos[lay.knee_qpos[0]] - q_d)
        mujoco.mj_step(m, d)
    assert d.qpos[lay.knee_qpos[0]] == pytest.approx(q_eq, abs=1e-3)
    # the measured hip sits lower than the rigid-contact kinematics (soft contact): inverting it over-bends the knee
    assert d.qpos[lay.height_qpos] < standing_height(lay, q_eq) - 1e-3
    assert link.equilibrium_knee(config, d.qpos[lay.height_qpos]) > q_eq + 0.02
    assert link.equilibrium_knee(config, standing_height(lay, 0.7)) == pytest.approx(0.7, abs=1e-12)
    with pytest.raises(ValueError, match="final_height_m"):
        link.equilibrium_knee(config, 0.0)


def test_static_knee_angle_rejects_a_spring_too_soft(model):
    m, lay = model
    with pytest.raises(ValueError, match="stiffness"):
        link.static_knee_angle(m, lay, 0.01, 0.36)


# ---------------------------------------------------------------------------------------------- verdicts


def synthetic(config, viable=None) -> dict:
    """A dict in `storage.read_results` form on a 3 × 3 × 2 × 2 grid."""
    axes = {"lam": np.array([0.0, 0.5, 1.0]), "delay_s": np.array([0.0, 0.03, 0.07]),
            "freq_hz": np.array([50.0, 1000.0]), "duty": np.array([0.5, 1.0])}
    shape = tuple(a.size for a in axes.values())
    viable = np.zeros(shape, bool) if viable is None else viable
    return {"axes": axes, "config": config.to_dict(), "metrics": {"viable": viable},
            "reference": {"metrics": {"final_height_m": 0.321}}}


def test_analytic_stable_known_verdicts(config):
    data = synthetic(config)
    stable = link.analytic_stable(data)
    assert stable.shape == (3, 3, 2, 2) and stable.dtype == bool
    assert stable[2].all()  # λ = 1: a passive spring, no loop to destabilise
    assert not stable[0, 2, 1].any()  # λ = 0 at 1 kHz, 70 ms: beyond the 36 ms delay margin
    assert stable[0, 0, 1].all()
    p = link.leg_pendulum(config)
    assert 0.02 < an.critical_delay(p.inertia, p.damping, *p.gains(0.0), p.mgl) < 0.07


def test_agreement_counts_and_json(config):
    base = link.analytic_stable(synthetic(config))
    viable = base.copy()
    viable[0, 2, 1, 1] = True  # simulated viable, analytically unstable
    viable[2, 0, 0, 0] = viable[2, 1, 0, 0] = False  # analytically stable, simulated failed
    res = link.agreement(synthetic(config, viable))
    json.dumps(res)
    assert res["cells"] == 36
    assert res["share"] == pytest.approx(33 / 36)
    assert res["sim_viable_analytic_unstable"] == 1 and res["analytic_viable_sim_failed"] == 2
    by = np.array(res["share_by_freq_duty"])
    assert by.shape == (2, 2) and ((0 <= by) & (by <= 1)).all()
    assert by[1, 1] == pytest.approx(8 / 9) and by[0, 0] == pytest.approx(7 / 9)
    assert res["params"]["mgl"] < 0 and res["params"]["q_eq_rad"] > math.radians(config.knee_rest_deg)
    for criterion in link.CRITERIA:
        r = link.agreement(synthetic(config, viable), criterion)
        assert 0.0 <= r["share"] <= 1.0
    with pytest.raises(ValueError, match="criterion"):
        link.analytic_viable(synthetic(config), "asymptotic")
    with pytest.raises(ValueError, match="viable"):
        link.agreement(synthetic(config, np.zeros((3, 3, 2), bool)))


def test_linear_response_matches_closed_form_at_lambda_one(config, model):
    """λ = 1 has no motor and no preload term: the landing is e^{At} x0 exactly, scored with the sweep's rule."""
    m, lay = model
    res = link.linear_response(synthetic(config))
    q_eq = link.equilibrium_knee(config)
    p = link.leg_pendulum(config)
    step0, rate0 = link.touchdown(config)
    a = np.array([[0.0, 1.0], [-(p.k_total + p.mgl) / p.inertia, -p.damping / p.inertia]])
    dt, n = config.timestep_s, config.n_steps
    x0 = np.array([math.radians(config.knee_rest_deg) - q_eq, rate0])
    w, vec = np.linalg.eig(a)  # closed form by modes: x(t) = V e^{Λt} V⁻¹ x0
    t = dt * (np.arange(step0, n) + 1 - step0)
    delta = (vec @ (np.exp(np.outer(w, t)) * np.linalg.solve(vec, x0)[:, None]))[0].real
    heights = np.full(n, np.inf)
    heights[step0:] = lay.leg_length_m * np.cos(0.5 * (q_eq + delta)) + lay.foot_radius_m
    assert heights[-1] == pytest.approx(standing_height(lay, q_eq + delta[-1]), abs=1e-15)
    final = heights[-int(round(config.final_window_s / dt)):].mean()
    band = config.settle_band * (config.scalar("drop_height_m") - standing_height(lay, q_eq))
    last_out = max(i for i in range(n) if not abs(heights[i] - final) <= band)
    assert res["settling_time_s"][2] == pytest.approx((last_out + 2) * dt, abs=1e-12)
    assert res["final_height_m"][2] == pytest.approx(final, abs=1e-9)
    assert 0.1 < (last_out + 2) * dt < config.max_settling_s


def test_response_verdicts(config):
    data = synthetic(config)
    res = link.linear_response(data)
    assert res["stands"].all()
    assert np.isinf(res["settling_time_s"][0, 2, 1]).all()  # λ = 0, 1 kHz, 70 ms: unstable, never settles
    viable = link.analytic_viable(data, "response")
    assert viable[2].all() and viable[0, 0, 1].all() and not viable[0, 2].any()
    assert (viable <= link.analytic_stable(data)).all()  # settling needs stability (on this grid)
    # the landed height is the static one under the period-averaged spring (exact at 100 % duty; at 50 % duty,
    # 50 Hz the 20 ms ripple shifts the mean by ~20 µm): the preload and the duty cycle enter consistently
    settled = res["final_height_m"][:, 0]
    expected = link.predicted_final_height(config, data["axes"])[:, 0]
    assert settled == pytest.approx(expected, abs=5e-5)
    assert settled[..., 1] == pytest.approx(standing_height(leg_layout(load_model()), link.equilibrium_knee(config)),
                                            abs=1e-9)
    assert settled[0, 0, 0] < settled[0, 0, 1] - 5e-3  # λ = 0 at half duty: half the mean stiffness, sits lower


def test_settles_criterion(config):
    data = synthetic(config)
    stance = config.max_settling_s - link.touchdown(config)[0] * config.timestep_s
    assert link.settling_rate_per_s(config) == pytest.approx(math.log(config.settle_band) / stance, rel=1e-12)
    settles = link.analytic_viable(data, "settles")
    assert (settles <= link.analytic_stable(data)).all()  # a decay-rate threshold < 0 implies ρ < 1
    assert settles[2].all()  # λ = 1 decays at 23.7 /s, faster than the ~7 /s needed
    # a softer knee: at λ = 0, 50 Hz, 50 % duty the mean stiffness is 0.4 Nm/rad and the leg sags below 0.3 m
    # (at 1 kHz the 1 ms minimum window is the whole period, so duty does not soften it there)
    soft = make_config({"k_total": 0.8})
    low = link.predicted_final_height(soft, data["axes"])
    assert (low[0, :, 0, 0] < soft.min_final_height_m).all() and (low[0, :, 1, :] > soft.min_final_height_m).all()
    assert not link.analytic_viable(synthetic(soft), "settles")[0, :, 0, 0].any()
