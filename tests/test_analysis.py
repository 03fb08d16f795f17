"""Tests of the reduced-order analysis against independent references (closed forms, argument principle, brute-force
simulation with the controller's timing rule written out step by step). CPU, float64, small: whole file in seconds."""

from __future__ import annotations

import json
import math
import time

import h5py
import numpy as np
import pytest
import scipy.linalg

from mjxsweep.analysis import pendulum as an
from mjxsweep.analysis import report as rep

PAPER = an.PendulumParams.paper()
# The simulated leg bent at 0.8 rad (0.6 kg at the hip, 0.16 m segments, the simulation's K_total): gravity
# destabilises it, and its delay margin (34 ms at λ = 0) falls inside the paper's delay range.
LEG = an.leg_linearisation(0.6, 0.16, 0.8, k_total=1.6717)


def plant(params: an.PendulumParams, lam: float) -> tuple[float, float, float, float, float]:
    return (params.inertia, params.damping, *params.gains(lam), params.mgl)


# ---------------------------------------------------------------------------------------------- references


def quasi_poly(inertia, damping, k_passive, k_active, mgl, tau, s):
    return inertia * s * s + damping * s + k_passive + mgl + k_active * np.exp(-tau * s)


def rhp_root_count(inertia, damping, k_passive, k_active, mgl, tau, n=200_001) -> float:
    """Winding number of the quasi-polynomial around the rectangle [0, R] × [−R, R] (argument principle).

    For Re s >= 0, |K_a e^{−τs}| <= |K_a|, so a root there has I|s|² <= B|s| + |K0| + |K_a|: R = 2 R0 + 1 encloses
    every right-half-plane root. Returned as a float so the test can also check it is close to an integer.
    """
    k0 = k_passive + mgl
    r0 = (damping + math.sqrt(damping**2 + 4 * inertia * (abs(k0) + abs(k_active)))) / (2 * inertia)
    r = 2 * r0 + 1
    u = np.linspace(0.0, 1.0, n)
    contour = np.concatenate([
        (u * r) - 1j * r,          # bottom, left to right
        r + 1j * r * (2 * u - 1),  # right, upwards
        r * (1 - u) + 1j * r,      # top, right to left
        1j * r * (1 - 2 * u),      # imaginary axis, downwards
    ])
    phase = np.unwrap(np.angle(quasi_poly(inertia, damping, k_passive, k_active, mgl, tau, contour)))
    return (phase[-1] - phase[0]) / (2 * np.pi)


def rightmost_root(inertia, damping, k_passive, k_active, mgl, tau) -> complex:
    """Newton on the quasi-polynomial from the Padé dominant pole (an accurate start for these delays)."""
    s = an.poles(inertia, damping, k_passive, k_active, mgl, tau)[0]
    for _ in range(60):
        e = np.exp(-tau * s)
        f = inertia * s * s + damping * s + k_passive + mgl + k_active * e
        s = s - f / (2 * inertia * s + damping - tau * k_active * e)
    assert abs(quasi_poly(inertia, damping, k_passive, k_active, mgl, tau, s)) < 1e-9
    return complex(s)


def simulate_sampled(inertia, damping, k_passive, k_active, mgl, delay_s, freq_hz, duty, dt, min_on_s, t_end):
    """θ at every physics step of the sampled loop, written out as the controller's rule (mjxsweep.core.controller):
    a ring of recorded angles, since_arrival = i − D, active iff since_arrival >= 0 and (since_arrival mod P) < A,
    command from the sample at step since_arrival − phase. Exact ZOH step of the plant (matrix exponential)."""
    period = max(int(math.floor(1 / (freq_hz * dt) + 0.5)), 1)
    delay = int(math.floor(delay_s / dt + 0.5))
    on = min(max(int(math.floor(min_on_s / dt + 0.5)), int(math.floor(duty * period + 0.5)), 1), period)
    k0 = k_passive + mgl
    block = np.array([[0, 1, 0], [-k0 / inertia, -damping / inertia, 1 / inertia], [0, 0, 0]]) * dt
    e = scipy.linalg.expm(block)
    p00, p01, p10, p11, g0, g1 = e[0, 0], e[0, 1], e[1, 0], e[1, 1], e[0, 2], e[1, 2]
    n = int(round(t_end / dt))
    history = np.zeros(n)
    x, v = 0.01, 0.0
    for i in range(n):
        history[i] = x
        since = i - delay
        phase = since % period
        u = -k_active * history[since - phase] if since >= 0 and phase < on else 0.0
        x, v = p00 * x + p01 * v + g0 * u, p10 * x + p11 * v + g1 * u
    return dt * np.arange(n), history


def envelope_rate(t, y, window_s, start_s) -> float:
    """Growth rate (1/s): slope of log(max |y|) over consecutive windows after start_s."""
    edges = np.arange(start_s, t[-1] - window_s + 1e-12, window_s)
    centre = edges + 0.5 * window_s
    peaks = [np.abs(y[(t >= a) & (t < a + window_s)]).max() for a in edges]
    return float(np.polyfit(centre, np.log(peaks), 1)[0])


# ---------------------------------------------------------------------------------------------- Padé, poles


def test_pade_closed_forms():
    tau = 0.037
    num1, den1 = an.pade(tau, order=1)
    np.testing.assert_allclose(num1, [-tau / 2, 1.0], rtol=1e-15)
    np.testing.assert_allclose(den1, [tau / 2, 1.0], rtol=1e-15)
    num3, den3 = an.pade(tau, order=3)
    np.testing.assert_allclose(num3, [-tau**3 / 120, tau**2 / 10, -tau / 2, 1.0], rtol=1e-14)
    np.testing.assert_allclose(den3, [tau**3 / 120, tau**2 / 10, tau / 2, 1.0], rtol=1e-14)
    num0, den0 = an.pade(0.0)
    assert num0.tolist() == [1.0] and den0.tolist() == [1.0]
    # [3/3] matches e^{−x} to O(x⁷): the error shrinks 2⁷-fold per halving of x.
    s = 1j * np.array([2.0, 1.0])
    err = np.abs(np.polyval(num3, s) / np.polyval(den3, s) - np.exp(-tau * s))
    assert 100 < err[0] / err[1] < 160


def test_poles_are_roots_of_the_pade_characteristic_polynomial():
    inertia, damping, kp, ka, mgl = plant(PAPER, 0.0)
    p0 = an.poles(inertia, damping, kp, ka, mgl, 0.0)
    closed = np.roots([inertia, damping, kp + ka + mgl])
    np.testing.assert_allclose(sorted(p0, key=lambda z: z.imag), sorted(closed, key=lambda z: z.imag), rtol=1e-12)
    tau = 0.05
    p = an.poles(inertia, damping, kp, ka, mgl, tau)
    assert p.shape == (5,) and p[0].real == max(p.real)
    num, den = an.pade(tau)
    residual = (inertia * p**2 + damping * p + kp + mgl) * np.polyval(den, p) + ka * np.polyval(num, p)
    assert np.max(np.abs(residual)) < 1e-8 * np.max(np.abs(p)) ** 5 * inertia * tau**3


# ---------------------------------------------------------------------------------------------- delay margins

TWO_CROSSINGS = (1.0, 0.1, 0.0, 0.5, 1.0)  # |K0| > |K_a|, light damping: two crossing frequencies


@pytest.mark.parametrize("case", [plant(PAPER, 0.0), plant(LEG, 0.0), plant(LEG, 0.3), TWO_CROSSINGS],
                         ids=["paper_lam0", "leg_lam0", "leg_lam0.3", "two_crossings"])
def test_critical_delay_vs_argument_principle(case):
    tau_c = an.critical_delay(*case)
    assert 0.0 < tau_c < math.inf
    # At τ_c a root sits exactly on the imaginary axis.
    omega = an._crossing_frequencies(case[0], case[1], case[2] + case[4], case[3])
    assert min(abs(quasi_poly(*case, tau_c, 1j * w)) for w in omega) < 1e-9
    below = rhp_root_count(*case, 0.97 * tau_c)
    above = rhp_root_count(*case, 1.03 * tau_c)
    assert abs(below) < 0.02, below
    assert abs(above - 2.0) < 0.02, above  # a complex pair has crossed


@pytest.mark.parametrize("params", [PAPER, LEG], ids=["paper", "leg"])
def test_critical_delay_vs_dde_simulation(params):
    case = plant(params, 0.0)
    tau_c = an.critical_delay(*case)
    period = 2 * np.pi / abs(rightmost_root(*case, tau_c).imag)
    rates = []
    for factor in (0.95, 1.05):
        t, th = an.step_response(*case, factor * tau_c, t_end=40 * period, dt=period / 400, exact=True)
        rates.append(envelope_rate(t, th - 1.0, 2 * period, 10 * period))
    assert rates[0] < 0 < rates[1], rates
    # And the simulated rates are those of the rightmost characteristic roots.
    for factor, rate in zip((0.95, 1.05), rates):
        assert rate == pytest.approx(rightmost_root(*case, factor * tau_c).real, rel=0.05)


def test_critical_delay_special_cases():
    inertia, damping = PAPER.inertia, PAPER.damping
    assert an.critical_delay(*plant(PAPER, 0.7)) == math.inf  # stable at τ = 0, no crossing frequency
    assert an.critical_delay(inertia, damping, 1.0, 0.0, 0.0) == math.inf  # no active spring
    assert an.critical_delay(inertia, damping, 0.2, 0.3, -0.6) == 0.0  # K0 + K_a < 0: unstable at τ = 0
    assert an.critical_delay(inertia, damping, 0.3, 0.3, -0.6) == 0.0  # s = 0 is a root for every τ
    assert an.critical_delay(inertia, 0.0, 1.0, 0.5, 0.0) == 0.0  # undamped: only marginal at τ = 0
    assert an.critical_delay(inertia, damping, 0.0, 0.0, -0.1) == 0.0
    assert an.critical_delay(inertia, damping, 1.0, -0.3, 0.0) == math.inf  # positive feedback, no crossing
    positive_feedback = (1.0, 0.1, 1.0, -0.5, 0.0)  # K_a < 0 with K0 + K_a > 0 and a crossing frequency
    tau_c = an.critical_delay(*positive_feedback)
    assert 0.0 < tau_c < math.inf
    assert abs(rhp_root_count(*positive_feedback, 0.97 * tau_c)) < 0.02
    assert abs(rhp_root_count(*positive_feedback, 1.03 * tau_c) - 2.0) < 0.02
    assert an.pade_critical_delay(*plant(PAPER, 0.7)) == math.inf
    assert an.pade_critical_delay(inertia, damping, 0.2, 0.3, -0.6) == 0.0


@pytest.mark.parametrize("case", [plant(PAPER, 0.0), plant(LEG, 0.0), TWO_CROSSINGS],
                         ids=["paper_lam0", "leg_lam0", "two_crossings"])
def test_pade_critical_delay_matches_pole_scan(case):
    """Brute force: scan the Padé-3 poles over τ, bisect the first sign change of max Re."""
    def max_re(tau):
        return an.poles(*case, tau)[0].real

    exact = an.critical_delay(*case)
    taus = np.linspace(1e-4, 3.0 * exact, 600)
    first = next(i for i, tau in enumerate(taus) if max_re(tau) >= 0)
    lo, hi = taus[first - 1], taus[first]
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if max_re(mid) < 0 else (lo, mid)
    assert an.pade_critical_delay(*case) == pytest.approx(hi, rel=1e-7, abs=1e-9)
    result = an.stability_map(an.PendulumParams(case[0], case[1], case[2] + case[3], case[4]),
                              [case[2] / (case[2] + case[3])], [0.0], [100.0], [1.0])
    assert result["pade_critical_delay_s"][0] == pytest.approx(hi, rel=1e-7)


# The leg's own linearisation (mjxsweep.analysis.link.leg_pendulum of the default config, rounded): docs/analysis.md.
LEG_MUJOCO = an.PendulumParams(inertia=1.095e-3, damping=0.0525, k_total=1.6717, mgl=-0.406)


@pytest.mark.parametrize("params", [PAPER, LEG_MUJOCO], ids=["paper", "leg_mujoco"])
def test_critical_delay_is_at_least_b_over_k_active(params):
    """τ_c >= B/K_a for every inertia and mgl (K_a sin ωτ = Bω at a crossing, and x >= sin x for x >= 0), and the
    bound is sharp: slow crossings (large I, K_p + mgl + K_a small) come within 1 % of it, so a bound off by any
    factor beyond 1 % either way fails here."""
    ratios = []
    cases = [(params.inertia, params.mgl)] + [(i, g) for i in np.geomspace(1e-4, 10.0, 6)
                                              for g in (-1.0, -0.4, 0.0, 0.785, 2.0)]
    for lam in (0.0, 0.2, 0.5, 0.8, 0.95):
        bound = an.delay_lower_bound(params, lam)
        assert bound == pytest.approx(params.damping / ((1.0 - lam) * params.k_total), rel=1e-12)
        for inertia, mgl in cases:
            case = (inertia, params.damping, *params.gains(lam), mgl)
            exact = an.critical_delay(*case)
            if exact == 0.0:  # unstable without delay: no margin to bound
                continue
            assert exact >= bound, (lam, inertia, mgl, exact, bound)
            assert an.pade_critical_delay(*case) >= bound, (lam, inertia, mgl)
            if math.isfinite(exact):
                ratios.append(exact / bound)
    assert len(ratios) >= 40
    assert 1.0 <= min(ratios) < 1.01, min(ratios)
    assert an.delay_lower_bound(params, 1.0) == math.inf


def test_paper_damping_excludes_short_critical_delays():
    """With the paper's B and K_total no inertia or mgl puts the λ = 0 margin near the 20 ms of its Fig. 2."""
    assert an.delay_lower_bound(PAPER, 0.0) == pytest.approx(0.14 / 1.15)
    assert an.delay_lower_bound(PAPER, 0.0) > 0.121
    for length in (0.05, 0.1, 0.16, 0.3, 1.0):
        assert an.critical_delay(*plant(an.PendulumParams.paper(length), 0.0)) >= 0.122
    assert an.critical_delay(*plant(PAPER, 0.0)) == pytest.approx(0.18366, abs=1e-5)
    # The leg's own linearisation has the short margin the paper describes.
    assert an.critical_delay(*plant(LEG_MUJOCO, 0.0)) == pytest.approx(0.03586, abs=1e-5)
    assert an.critical_delay(*plant(LEG_MUJOCO, 0.62)) < math.inf
    assert an.critical_delay(*plant(LEG_MUJOCO, 0.625)) == math.inf


# ---------------------------------------------------------------------------------------------- sampled-data loop


@pytest.mark.parametrize("params, lam, delay_s, freq_hz, duty", [
    (PAPER, 0.0, 0.07, 50.0, 0.5),   # stable, delay (140 steps) longer than three periods (40 steps)
    (LEG, 0.0, 0.05, 20.0, 1.0),     # unstable, hold over the whole period
    (LEG, 0.2, 0.06, 50.0, 1.0),     # unstable, weakly
    (LEG, 0.3, 0.03, 1000.0, 0.25),  # stable, 1 ms motor window = the whole period
], ids=["paper_stable", "leg_unstable", "leg_weak", "leg_1khz"])
def test_spectral_radius_vs_direct_simulation(params, lam, delay_s, freq_hz, duty):
    dt, min_on = 5e-4, 1e-3
    case = plant(params, lam)
    rho = an.spectral_radius(*case, delay_s, freq_hz, duty, dt=dt, min_on_s=min_on)
    predicted = freq_hz * math.log(rho)
    t, th = simulate_sampled(*case, delay_s, freq_hz, duty, dt, min_on, t_end=12.0)
    measured = envelope_rate(t, th, 1.0, 4.0)
    assert measured == pytest.approx(predicted, rel=0.03, abs=0.03)


@pytest.mark.parametrize("params, factor", [(LEG, 0.8), (LEG, 1.2), (PAPER, 0.8), (PAPER, 1.2)],
                         ids=["leg_below", "leg_above", "paper_below", "paper_above"])
def test_spectral_radius_tends_to_continuous_verdict(params, factor):
    """At 2 kHz, 100 % duty (a 0.5 ms hold), the sampled loop behaves like the continuous one."""
    case = plant(params, 0.0)
    tau = factor * an.critical_delay(*case)
    rho = an.spectral_radius(*case, tau, 2000.0, 1.0, dt=1e-4, min_on_s=0.0)
    assert (rho < 1.0) == (factor < 1.0)
    # The hold adds about half a period of delay: rates agree to a few percent.
    assert 2000.0 * math.log(rho) == pytest.approx(rightmost_root(*case, tau).real, rel=0.1)


def test_spectral_radius_stable_for_all_delays_case():
    # λ = 0.7 of the paper: no delay margin; the sampled loop at 1 kHz stays stable at 70 ms.
    assert an.spectral_radius(*plant(PAPER, 0.7), 0.07, 1000.0, 1.0) < 1.0


def test_spectral_radius_duty_and_rounding():
    case = plant(LEG, 0.0)
    # On-time below min_on is raised to min_on: at 1 kHz with a 1 ms minimum, duty does not matter.
    r = [an.spectral_radius(*case, 0.02, 1000.0, u) for u in (0.25, 0.5, 1.0)]
    assert r[0] == r[1] == r[2]
    # Delays are rounded to whole dt steps: 20.2 ms and 20.0 ms are the same 40-step delay.
    assert an.spectral_radius(*case, 0.0202, 50.0, 0.5) == an.spectral_radius(*case, 0.020, 50.0, 0.5)
    # Less on-time, less average active stiffness: the gravity-loaded leg falls over at 25 % duty even without delay.
    assert an.spectral_radius(*case, 0.0, 100.0, 0.25) > 1.0 > an.spectral_radius(*case, 0.0, 100.0, 1.0)


def test_stability_map_shapes_and_cells():
    lam, delay, freq, duty = [0.0, 0.5, 1.0], [0.0, 0.01, 0.045, 0.07], [20.0, 250.0], [0.25, 1.0]
    out = an.stability_map(LEG, lam, delay, freq, duty)
    assert out["spectral_radius"].shape == (3, 4, 2, 2) and out["stable"].dtype == bool
    assert out["critical_delay_s"].shape == (3,) and out["pade_critical_delay_s"].shape == (3,)
    np.testing.assert_array_equal(out["stable"], out["spectral_radius"] < 1)
    for idx in [(0, 2, 0, 1), (1, 3, 1, 0), (2, 1, 0, 0), (0, 0, 1, 1)]:
        i, j, k, c = idx
        expected = an.spectral_radius(*plant(LEG, lam[i]), delay[j], freq[k], duty[c])
        assert out["spectral_radius"][idx] == pytest.approx(expected, rel=1e-12)
    assert out["critical_delay_s"][0] == an.critical_delay(*plant(LEG, 0.0))
    assert out["critical_delay_s"][2] == math.inf  # λ = 1: no active spring
    np.testing.assert_allclose(out["growth_rate_per_s"],
                               np.log(out["spectral_radius"]) * np.array(freq)[None, None, :, None])


def test_stability_map_paper_grid():
    """The paper's 4725 cells in one call (about a second). With the paper's pendulum every cell is stable:
    its delay margin at λ = 0 (184 ms) lies far beyond the grid's 70 ms."""
    start = time.perf_counter()
    out = an.stability_map(PAPER, rep.PAPER_LAM, rep.PAPER_DELAY_S, rep.PAPER_FREQ_HZ, rep.PAPER_DUTY)
    assert time.perf_counter() - start < 30.0
    assert out["spectral_radius"].shape == (21, 15, 5, 3)
    assert out["stable"].all()
    assert np.isinf(out["critical_delay_s"][4:]).all()
    assert out["critical_delay_s"][0] == pytest.approx(0.18366, abs=1e-5)


# ---------------------------------------------------------------------------------------------- time responses


def test_step_response_exact_vs_references():
    case = plant(PAPER, 0.0)
    inertia, damping, kp, ka, mgl = case
    tau = 0.03
    t, th = an.step_response(*case, tau, t_end=0.5, dt=1e-4, exact=True)
    # Before τ the motor has seen nothing: the plant answers the spring's step alone (closed-form ODE solution).
    early = t <= tau
    k0 = kp + mgl
    _, th0 = an.step_response(inertia, damping, kp, 0.0, mgl, 0.0, t_end=0.5, dt=1e-4, exact=False)
    np.testing.assert_allclose(th[early], th0[: early.sum()], atol=1e-10)
    # 4th-order accurate: halving dt changes the answer by far less than the Padé error.
    t2, th2 = an.step_response(*case, tau, t_end=0.5, dt=5e-5, exact=True)
    assert np.max(np.abs(th2[::2] - th)) < 1e-9
    # Padé-3 is close for this small delay but measurably not exact.
    tp, thp = an.step_response(*case, tau, t_end=0.5, dt=1e-4, exact=False)
    err = np.max(np.abs(thp - th))
    assert 1e-6 < err < 2e-2
    # Stable: settles to θ_d (numerator and denominator agree at s = 0).
    _, th_long = an.step_response(*case, tau, t_end=6.0, dt=1e-3, exact=True)
    assert th_long[-1] == pytest.approx(1.0, abs=1e-4)
    assert k0 + ka > 0


def test_step_response_without_delay_matches_lti():
    case = plant(PAPER, 0.3)
    t, th = an.step_response(*case, 0.0, t_end=1.0, dt=1e-4, exact=True)
    tp, thp = an.step_response(*case, 0.0, t_end=1.0, dt=1e-4, exact=False)
    np.testing.assert_allclose(th, thp, atol=1e-9)


# ---------------------------------------------------------------------------------------------- parameters


def test_paper_params_and_gains():
    assert PAPER.inertia == pytest.approx(0.5 * 0.16**2)
    assert PAPER.mgl == pytest.approx(0.5 * 9.81 * 0.16)
    assert (PAPER.damping, PAPER.k_total) == (0.14, 1.15)
    assert PAPER.gains(0.7) == pytest.approx((0.805, 0.345))
    with pytest.raises(ValueError, match="lam"):
        PAPER.gains(1.5)


def test_leg_linearisation_vs_finite_differences():
    mass, length, q, foot = 0.6, 0.16, 0.8, 0.012
    p = an.leg_linearisation(mass, length, q, knee_damping=0.05, hip_damping=0.01, link_inertia=1e-4, k_total=2.0)

    def height(x):
        return 2 * length * np.cos(x / 2) + foot

    h = 1e-4
    dh = (height(q + h) - height(q - h)) / (2 * h)
    d2h = (height(q + h) - 2 * height(q) + height(q - h)) / h**2
    assert p.inertia == pytest.approx(mass * dh**2 + 1e-4, rel=1e-7)
    assert p.mgl == pytest.approx(mass * 9.81 * d2h, rel=1e-6)
    assert p.mgl < 0
    assert p.damping == pytest.approx(0.05 + 0.01 / 4)
    assert p.k_total == 2.0


# ---------------------------------------------------------------------------------------------- validation


@pytest.mark.parametrize("call, name", [
    (lambda: an.poles(-1.0, 0.1, 1.0, 1.0, 0.0, 0.01), "inertia"),
    (lambda: an.critical_delay(0.01, -0.1, 1.0, 1.0, 0.0), "damping"),
    (lambda: an.critical_delay(0.01, 0.1, 1.0, float("nan"), 0.0), "k_active"),
    (lambda: an.poles(0.01, 0.1, 1.0, 1.0, float("inf"), 0.01), "mgl"),
    (lambda: an.poles(0.01, 0.1, 1.0, 1.0, 0.0, -0.01), "delay_s"),
    (lambda: an.pade(-0.01), "tau"),
    (lambda: an.pade(0.01, order=0), "order"),
    (lambda: an.spectral_radius(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, 0.0, 0.5), "freq_hz"),
    (lambda: an.spectral_radius(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, 5000.0, 0.5, dt=5e-4), "freq_hz"),
    (lambda: an.spectral_radius(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, 50.0, 0.0), "duty"),
    (lambda: an.spectral_radius(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, 50.0, 1.5), "duty"),
    (lambda: an.spectral_radius(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, 50.0, 0.5, dt=0.0), "dt"),
    (lambda: an.stability_map(PAPER, [0.0, 1.2], [0.0], [50.0], [0.5]), "lam"),
    (lambda: an.stability_map(PAPER, [0.0], [float("nan")], [50.0], [0.5]), "delay_s"),
    (lambda: an.step_response(0.01, 0.1, 1.0, 1.0, 0.0, 0.01, t_end=-1.0), "t_end"),
    (lambda: an.leg_linearisation(0.6, 0.16, 0.0), "q_eq"),
    (lambda: an.PendulumParams(0.0, 0.1, 1.0, 0.0), "inertia"),
    (lambda: an.delay_lower_bound(PAPER, 1.5), "lam"),
])
def test_validation_errors_name_the_argument(call, name):
    with pytest.raises(ValueError, match=rf"^{name}: .*allowed"):
        call()


# ---------------------------------------------------------------------------------------------- report


def test_run_analysis_tiny_grid(tmp_path):
    out = rep.run_analysis(tmp_path, params=LEG, lam=[0.0, 0.7], delay_s=[0.0, 0.04], freq_hz=[50.0, 1000.0],
                           duty=[0.5, 1.0])
    with h5py.File(out["h5"], "r") as f:
        assert f["spectral_radius"].shape == (2, 2, 2, 2) and f["stable"].shape == (2, 2, 2, 2)
        for i, axis in enumerate(rep.AXES):
            assert h5py.h5ds.is_scale(f[axis].id)
            assert f["spectral_radius"].dims[i][0] == f[axis]
            assert f["spectral_radius"].dims[i].label == axis
        assert f["critical_delay_s"].dims[0][0] == f["lam"]
        np.testing.assert_allclose(f["delay_s"][()], [0.0, 0.04])
        assert f["delay_s"].attrs["units"] == "s" and f["critical_delay_s"].attrs["units"] == "s"
        assert json.loads(f.attrs["params"])["inertia"] == LEG.inertia
        assert f["pade_critical_delay_s"][0] == pytest.approx(an.pade_critical_delay(*plant(LEG, 0.0)))
    for key in ("poles_png", "step_png", "critical_delay_png", "sampled_map_png"):
        with open(out[key], "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    assert out["n_cells"] == 16 and 0 < out["n_stable"] < 16
    assert out["critical_delay_s_lam0"] == pytest.approx(an.critical_delay(*plant(LEG, 0.0)))
    assert out["delay_lower_bound_s_lam0.7"] == pytest.approx(LEG.damping / (0.3 * LEG.k_total))


def test_scalar_report_is_plain():
    r = rep.scalar_report(PAPER, 0.0, 0.05, 100.0, 0.5)
    assert all(type(v) in (float, bool) for v in r.values())
    assert r["critical_delay_s"] == pytest.approx(an.critical_delay(*plant(PAPER, 0.0)))
    assert r["delay_lower_bound_s"] == pytest.approx(0.14 / 1.15)
    assert r["stable_continuous"] and r["stable_pade"] and r["stable_sampled"]
    json.dumps(r)
