"""Reduced-order model of the hybrid knee: a linearised pendulum with a passive spring and a delayed active spring.

    I θ'' + B θ' + (K_p + mgl) θ + K_a θ(t − τ) = 0,     K_p = λ K_total,  K_a = (1 − λ) K_total,

with closed-loop transfer function (K_a e^{−τs} + K_p + mgl) / (I s² + B s + K_a e^{−τs} + K_p + mgl).

Three views of its stability, from the idealised to the one the simulation actually runs:

* `poles`: the paper's analysis, the delay replaced by a Padé approximant (finite-dimensional, approximate);
* `critical_delay`: the exact continuous-time delay margin of the quasi-polynomial (crossing-frequency method);
* `spectral_radius`: the sampled-data loop with the simulation's controller timing (sampling at f, delay, duty-cycled
  motor window, all rounded to whole physics steps), exact for a linear plant.

`delay_lower_bound` gives B / K_a: for no inertia and no gravity stiffness does a shorter delay destabilise the
continuous loop (one stable without delay).

Pure NumPy/SciPy; nothing here imports JAX or MuJoCo, so it serves as an independent reference for the simulation.
Units: seconds, rad, N·m/rad (stiffness), N·m·s/rad (damping), kg·m² (inertia), Hz.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import scipy.linalg
import scipy.optimize

from ..core.config import ConfigError

G = 9.81  # m/s², standard gravity as used in the paper
PAPER_MASS_KG = 0.5
PAPER_K_TOTAL = 1.15  # Nm/rad
PAPER_DAMPING = 0.14  # Nms/rad
# The paper does not state l (nor I); 0.16 m is one Solo leg segment, and a point mass gives I = m l².
PAPER_LENGTH_M = 0.16


# --------------------------------------------------------------------------------------------- validation


def _check(name: str, value, allowed: str, ok) -> float:
    """Return `value` as a float, or raise ConfigError naming `name`, the value and the allowed range."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{name}: expected a number, got {value!r}; allowed: {allowed}") from None
    if not (math.isfinite(v) and ok(v)):
        raise ConfigError(f"{name}: {value!r} is out of range; allowed: {allowed}")
    return v


def _check_plant(inertia, damping, k_passive, k_active, mgl) -> tuple[float, float, float, float, float]:
    return (
        _check("inertia", inertia, "inertia > 0 kg·m², finite", lambda v: v > 0),
        _check("damping", damping, "damping >= 0 Nms/rad, finite", lambda v: v >= 0),
        _check("k_passive", k_passive, "any finite stiffness (Nm/rad)", lambda v: True),
        _check("k_active", k_active, "any finite stiffness (Nm/rad)", lambda v: True),
        _check("mgl", mgl, "any finite gravity stiffness (Nm/rad; < 0 for an inverted pendulum)", lambda v: True),
    )


def _check_delay(name: str, delay) -> float:
    return _check(name, delay, f"{name} >= 0 s, finite", lambda v: v >= 0)


def _check_order(order) -> int:
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 1 <= order <= 10:
        raise ConfigError(f"order: {order!r} is out of range; allowed: an integer 1 <= order <= 10")
    return int(order)


def _check_axis(name: str, values, allowed: str, ok) -> np.ndarray:
    arr = np.atleast_1d(np.asarray(values, dtype=float))
    if arr.ndim != 1 or arr.size == 0:
        raise ConfigError(f"{name}: expected a non-empty 1-D axis, got shape {arr.shape}; allowed: {allowed}")
    for v in arr:
        _check(name, v, allowed, ok)
    return arr


# --------------------------------------------------------------------------------------------- parameters


@dataclasses.dataclass(frozen=True)
class PendulumParams:
    """Linearised knee pendulum.

    inertia: kg·m² (> 0); damping: Nms/rad (>= 0); k_total: Nm/rad, passive + active stiffness;
    mgl: Nm/rad, gravity stiffness of the linearisation (> 0 hanging, 0 horizontal, < 0 inverted/destabilising).
    """

    inertia: float
    damping: float
    k_total: float
    mgl: float

    def __post_init__(self):
        _check("inertia", self.inertia, "1e-9 <= inertia <= 1e3 kg·m²", lambda v: 1e-9 <= v <= 1e3)
        _check("damping", self.damping, "0 <= damping <= 1e4 Nms/rad", lambda v: 0 <= v <= 1e4)
        _check("k_total", self.k_total, "0 <= k_total <= 1e5 Nm/rad", lambda v: 0 <= v <= 1e5)
        _check("mgl", self.mgl, "|mgl| <= 1e5 Nm/rad (a gravity stiffness)", lambda v: abs(v) <= 1e5)

    @classmethod
    def paper(cls, length_m: float = PAPER_LENGTH_M) -> "PendulumParams":
        """The paper's pendulum: m = 0.5 kg, K_total = 1.15 Nm/rad, B = 0.14 Nms/rad.

        The paper gives neither l nor I: the default is a point mass at l = `length_m` = 0.16 m (one Solo segment),
        so I = m l² = 0.0128 kg·m² and mgl = m g l = 0.785 Nm/rad (hanging: gravity adds stiffness, as in the
        paper's `+ m g l sin(θ − θ_d)`).
        """
        length_m = _check("length_m", length_m, "0 < length_m <= 10 m", lambda v: 0 < v <= 10)
        return cls(inertia=PAPER_MASS_KG * length_m**2, damping=PAPER_DAMPING, k_total=PAPER_K_TOTAL,
                   mgl=PAPER_MASS_KG * G * length_m)

    def gains(self, lam: float) -> tuple[float, float]:
        """(k_passive, k_active) in Nm/rad for a passive fraction 0 <= lam <= 1."""
        lam = _check("lam", lam, "0 <= lam <= 1", lambda v: 0.0 <= v <= 1.0)
        return lam * self.k_total, (1.0 - lam) * self.k_total


# --------------------------------------------------------------------------------------------- Padé model


def pade(tau: float, order: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """Padé [order/order] approximant of e^{−τs}: returns (num, den), polynomial coefficients in s, highest power first.

    num(s) = Σ_k c_k (−τs)^k, den(s) = Σ_k c_k (τs)^k, c_k = (2n−k)! n! / ((2n)! k! (n−k)!); both of length
    order + 1. For tau = 0 the leading coefficients would vanish, so ([1.], [1.]) is returned instead (the same
    polynomials with the zeros trimmed, which keeps `np.roots` and `np.polymul` well posed).
    """
    tau = _check_delay("tau", tau)
    n = _check_order(order)
    if tau == 0.0:
        return np.array([1.0]), np.array([1.0])
    c = np.array([math.factorial(2 * n - k) * math.factorial(n) / (math.factorial(2 * n) * math.factorial(k)
                                                                     * math.factorial(n - k)) for k in range(n + 1)])
    k = np.arange(n + 1)
    num = (c * (-tau) ** k)[::-1]
    den = (c * tau**k)[::-1]
    return num, den


def _characteristic(inertia, damping, k_passive, k_active, mgl, delay_s, order) -> np.ndarray:
    num, den = pade(delay_s, order)
    plant = np.array([inertia, damping, k_passive + mgl])
    return np.polyadd(np.polymul(plant, den), k_active * num)


def poles(inertia, damping, k_passive, k_active, mgl, delay_s, order=3) -> np.ndarray:
    """Closed-loop poles (1/s) of the Padé-delayed loop: roots of (I s² + B s + K_p + mgl)·den(s) + K_a·num(s).

    Returns a complex array of 2 + order poles (2 when delay_s = 0), sorted by decreasing real part,
    so `poles(...)[0]` is a dominant pole.
    """
    inertia, damping, k_passive, k_active, mgl = _check_plant(inertia, damping, k_passive, k_active, mgl)
    delay_s = _check_delay("delay_s", delay_s)
    roots = np.roots(_characteristic(inertia, damping, k_passive, k_active, mgl, delay_s, order)).astype(complex)
    return roots[np.lexsort((-roots.imag, -roots.real))]


# --------------------------------------------------------------------------------------------- exact delay margin


def _crossing_frequencies(inertia: float, damping: float, k0: float, k_active: float) -> np.ndarray:
    """ω > 0 (rad/s) with |K0 − Iω² + jBω| = |K_a|: the only frequencies at which a root can sit on the jω axis.

    Squaring gives a quadratic in w = ω²: I² w² + (B² − 2 I K0) w + (K0² − K_a²) = 0. The same frequencies hold
    for any Padé order, since |num(jω)| = |den(jω)| (the approximant is all-pass).
    """
    a = inertia**2
    b = damping**2 - 2.0 * inertia * k0
    c = k0**2 - k_active**2
    disc = b * b - 4.0 * a * c
    if disc < 0.0:
        return np.empty(0)
    # Cancellation-free quadratic roots (b² can dwarf 4ac).
    q = -0.5 * (b + math.copysign(math.sqrt(disc), b))
    w = [q / a] + ([c / q] if q != 0.0 else [])
    return np.sqrt(np.unique([x for x in w if x > 0.0]))


def _stable_without_delay(inertia: float, damping: float, stiffness: float) -> bool:
    """Hurwitz test of I s² + B s + stiffness (I > 0). B = 0 is only marginal, hence not stable."""
    return damping > 0.0 and stiffness > 0.0


def _crossing_phase(inertia, damping, k0, k_active, omega) -> float:
    """ψ in [0, 2π): the delay phase ωτ (mod 2π) that puts a root at jω, from K_a e^{−jωτ} = −(K0 − Iω² + jBω)."""
    z = -(k0 - inertia * omega**2 + 1j * damping * omega) / k_active
    return float(np.mod(-np.angle(z), 2.0 * np.pi))


def critical_delay(inertia, damping, k_passive, k_active, mgl) -> float:
    """Exact delay margin (s): the smallest τ at which a root of I s² + B s + K_p + mgl + K_a e^{−τs} reaches Re s = 0.

    Crossing-frequency method: a root s = jω (ω > 0) needs |K_p + mgl − Iω² + jBω| = |K_a| (gives ω) and
    ωτ = ψ(ω) mod 2π (gives τ); the smallest positive τ over the crossing frequencies is the margin, because the
    roots move continuously with τ (retarded equation, I > 0) and the loop is stable at τ = 0.
    s = 0 is a root for every τ iff K_p + mgl + K_a = 0, so it never ends a stable interval.

    Returns 0.0 when the loop is not asymptotically stable already at τ = 0 (K_p + mgl + K_a <= 0 or B = 0; a loop
    that stabilises at some τ > 0 is not looked for), math.inf when it is stable at τ = 0 and no root ever reaches
    the axis (K_a = 0, or no crossing frequency). K_a < 0 (positive feedback) is handled by the same formulas.
    """
    return _delay_margin(inertia, damping, k_passive, k_active, mgl, lambda psi: psi)


def _delay_margin(inertia, damping, k_passive, k_active, mgl, phase_to_x) -> float:
    """Smallest τ = x(ψ(ω)) / ω over the crossing frequencies ω, where `phase_to_x` maps the phase ψ a crossing
    needs to the ωτ that supplies it (the identity for the true delay, the Padé phase inverse for its model);
    0.0 when unstable without delay, math.inf when no crossing is reachable."""
    inertia, damping, k_passive, k_active, mgl = _check_plant(inertia, damping, k_passive, k_active, mgl)
    k0 = k_passive + mgl
    if not _stable_without_delay(inertia, damping, k0 + k_active):
        return 0.0
    if k_active == 0.0:
        return math.inf
    best = math.inf
    for omega in _crossing_frequencies(inertia, damping, k0, k_active):
        psi = _crossing_phase(inertia, damping, k0, k_active, omega)
        # ψ = 0 would be a root on the axis at τ = 0, excluded by the stability test; guard against round-off.
        x = phase_to_x(psi if psi > 1e-12 else 2.0 * np.pi)
        if math.isfinite(x):
            best = min(best, float(x / omega))
    return best


def _allpass_phase_inverse(psi: float, order: int) -> float:
    """x = ωτ >= 0 at which the Padé all-pass phase lag 2·arg den(jx) equals ψ; nan if ψ >= order·π (unreachable).

    The lag is 2 Σ_i arg(jx − r_i) over the (left-half-plane) roots r_i of den at τ = 1: continuous and increasing
    from 0 to order·π, so the first solution is unique and found by bracketing.
    """
    if psi >= order * np.pi:
        return math.nan
    _, den = pade(1.0, order)
    r = np.roots(den)

    def lag(x: float) -> float:
        return 2.0 * float(np.sum(np.angle(1j * x - r))) - psi

    hi = 1.0
    while lag(hi) < 0.0:
        hi *= 2.0
    return scipy.optimize.brentq(lag, 0.0, hi, xtol=1e-14, rtol=1e-14)


def pade_critical_delay(inertia, damping, k_passive, k_active, mgl, order=3) -> float:
    """Delay margin (s) predicted by the Padé model: smallest τ at which a pole of `poles(..., order)` reaches Re s = 0.

    Same crossing frequencies as the exact margin (the approximant is all-pass on the jω axis), but the phase
    condition uses the Padé phase lag, which saturates at order·π, instead of ωτ. Returns 0.0 / math.inf in the same
    cases as `critical_delay`. Cross-checked against a brute-force pole scan in the tests.
    """
    order = _check_order(order)
    return _delay_margin(inertia, damping, k_passive, k_active, mgl, lambda psi: _allpass_phase_inverse(psi, order))


def delay_lower_bound(params: PendulumParams, lam: float) -> float:
    """B / K_a (s), K_a = (1 − λ) K_total: a lower bound on `critical_delay` for every inertia and mgl.

    At a crossing s = jω (ω > 0) the imaginary part of the characteristic equation gives K_a sin(ωτ) = Bω. For
    K_a > 0 the crossing has sin(ωτ) > 0, and x >= sin x for every x >= 0 (not only on (0, π]), so ωτ >= Bω/K_a,
    i.e. τ >= B/K_a, for the first crossing and any later one. s = 0 is no crossing of a loop stable at τ = 0 (it
    needs K_p + mgl + K_a = 0), so the margin of such a loop exceeds the bound (strictly when B > 0). The bound is
    approached by slow crossings (ωτ → 0: large inertia, K_p + mgl + K_a small). The Padé margin, never below
    the exact one, obeys it too. Returns math.inf at λ = 1 (no active spring, no delay can destabilise).
    """
    if not isinstance(params, PendulumParams):
        raise ConfigError(f"params: expected a PendulumParams, got {type(params).__name__}")
    _, k_active = params.gains(lam)
    return math.inf if k_active == 0.0 else params.damping / k_active


# --------------------------------------------------------------------------------------------- sampled-data loop


def _steps(seconds: float, dt: float) -> int:
    """Round to whole physics steps the way the simulation does (half up), so both see the same timing."""
    return int(math.floor(seconds / dt + 0.5))


def _timing(delay_s, freq_hz, duty, dt, min_on_s) -> tuple[int, int, int]:
    """(period N, delay D, on-time A) in whole dt steps, with A = max(min_on, duty·N) clipped to [1, N]."""
    dt = _check("dt", dt, "dt > 0 s, finite", lambda v: v > 0)
    delay_s = _check_delay("delay_s", delay_s)
    freq_hz = _check("freq_hz", freq_hz, "freq_hz > 0 Hz, finite", lambda v: v > 0)
    duty = _check("duty", duty, "0 < duty <= 1 (a fraction)", lambda v: 0.0 < v <= 1.0)
    min_on_s = _check("min_on_s", min_on_s, "min_on_s >= 0 s, finite", lambda v: v >= 0)
    if 1.0 / freq_hz < dt * (1.0 - 1e-9):
        raise ConfigError(f"freq_hz: {freq_hz!r} Hz has a control period shorter than dt = {dt!r} s; "
                         f"allowed: 0 < freq_hz <= 1/dt = {1.0 / dt:g} Hz")
    period = max(_steps(1.0 / freq_hz, dt), 1)
    delay = _steps(delay_s, dt)
    on = min(max(_steps(min_on_s, dt), _steps(duty * period * dt, dt), 1), period)
    return period, delay, on


def _zoh_powers(inertia, damping, stiffness, dt: float, n_max: int) -> tuple[np.ndarray, np.ndarray]:
    """Exact dt-step discretisation of x = (θ, θ'), ẋ = A x + b u with u (torque) held over each step.

    inertia, damping, stiffness: (L,) with stiffness = K_p + mgl. Returns phi_pow (L, n_max + 1, 2, 2) = Φ^i and
    csum (L, n_max + 1, 2) = Σ_{i<j} Φ^i Γ, from which every per-period input sum is a difference of two rows.
    """
    inertia, damping, stiffness = (np.atleast_1d(np.asarray(v, float)) for v in (inertia, damping, stiffness))
    n_lam = inertia.shape[0]
    phi = np.empty((n_lam, 2, 2))
    gamma = np.empty((n_lam, 2))
    for i in range(n_lam):
        aug = np.zeros((3, 3))
        aug[0, 1] = 1.0
        aug[1, 0] = -stiffness[i] / inertia[i]
        aug[1, 1] = -damping[i] / inertia[i]
        aug[1, 2] = 1.0 / inertia[i]
        e = scipy.linalg.expm(aug * dt)  # [[Φ, Γ], [0, 1]]: ZOH input folded into one exponential
        phi[i], gamma[i] = e[:2, :2], e[:2, 2]
    phi_pow = np.empty((n_lam, n_max + 1, 2, 2))
    phi_pow[:, 0] = np.eye(2)
    for j in range(1, n_max + 1):
        phi_pow[:, j] = phi_pow[:, j - 1] @ phi
    h = phi_pow[:, :n_max] @ gamma[:, None, :, None]  # (L, n_max, 2, 1): Φ^i Γ
    csum = np.concatenate([np.zeros((n_lam, 1, 2)), np.cumsum(h[..., 0], axis=1)], axis=1)
    return phi_pow, csum


def _monodromy(phi_pow, csum, k_active, period: int, delay: int, on: int) -> np.ndarray:
    """One-control-period map of the sampled loop, (L, 2 + P, 2 + P), for each of L plants.

    State at the sampling instant t_k: z_k = (θ_k, θ'_k, θ_{k−1}, …, θ_{k−P}), the plant plus the P earlier samples
    whose motor windows [t_j + D, t_j + D + A) are not yet over. P = ceil((D + A)/N) − 1 is the smallest exact
    state: fewer would drop a command still to act, and only samples (not the per-step history) are needed because
    the torque between samples is a fixed function of them. Since A <= N, windows never overlap.
    Command of sample k − m: u = −K_a θ_{k−m}, active at steps n in [D − mN, D − mN + A) ∩ [0, N) of this period,
    contributing Σ_n Φ^{N−1−n} Γ u to x_{k+1}.
    """
    n_hist = -(-(delay + on) // period) - 1
    dim = 2 + n_hist
    n_lam = phi_pow.shape[0]
    mono = np.zeros((n_lam, dim, dim))
    mono[:, :2, :2] = phi_pow[:, period]
    for m in range(delay // period, n_hist + 1):
        lo = max(0, delay - m * period)
        hi = min(period, delay - m * period + on)
        if hi <= lo:
            continue
        g = csum[:, period - lo] - csum[:, period - hi]  # (L, 2)
        col = 0 if m == 0 else 1 + m  # θ_k is state 0; θ_{k−m} sits at index 1 + m
        mono[:, :2, col] -= k_active[:, None] * g
    if n_hist >= 1:
        mono[:, 2, 0] = 1.0  # the new sample enters the shift register
        rows = np.arange(3, dim)
        mono[:, rows, rows - 1] = 1.0
    return mono


def _radius(mono: np.ndarray) -> np.ndarray:
    return np.abs(np.linalg.eigvals(mono)).max(axis=-1)


def spectral_radius(inertia, damping, k_passive, k_active, mgl, delay_s, freq_hz, duty, dt=5e-4,
                    min_on_s=1e-3) -> float:
    """Spectral radius of the one-period monodromy matrix of the sampled-data loop (< 1: asymptotically stable).

    Timing (that of mjxsweep.core.controller): θ is sampled at t_k = k/f; u_k = −K_a θ(t_k) acts on
    [t_k + delay, t_k + delay + a), a = max(min_on_s, duty/f), and is zero elsewhere; spring, gravity and damping act
    continuously. Delay, period and on-time are rounded to whole dt steps (half up; a clipped to [dt, 1/f]),
    as the simulation rounds them to whole physics steps. The plant is discretised exactly over dt
    (matrix exponential with zero-order-hold torque), so the result is exact for the linear model; delays longer
    than a control period are handled by a shift register of pending samples.

    Raises ValueError (naming the argument) for bad input, including a control period 1/freq_hz shorter than dt.
    """
    inertia, damping, k_passive, k_active, mgl = _check_plant(inertia, damping, k_passive, k_active, mgl)
    period, delay, on = _timing(delay_s, freq_hz, duty, dt, min_on_s)
    phi_pow, csum = _zoh_powers(inertia, damping, k_passive + mgl, float(dt), period)
    return float(_radius(_monodromy(phi_pow, csum, np.array([k_active]), period, delay, on))[0])


MAX_CELLS = 10**7  # cells of a stability map
MAX_BYTES = 2**30  # memory of its per-step matrix powers


def stability_map(params: PendulumParams, lam, delay_s, freq_hz, duty, dt=5e-4, min_on_s=1e-3) -> dict[str, np.ndarray]:
    """Sampled-data stability over a grid, axis order (lam, delay_s, freq_hz, duty) as in the simulation's HDF5 file.

    lam: (nl,) passive fraction; delay_s: (nd,) s; freq_hz: (nf,) Hz; duty: (nc,) fraction. Returns
      spectral_radius (nl, nd, nf, nc) float, stable (nl, nd, nf, nc) bool (radius < 1),
      growth_rate_per_s (nl, nd, nf, nc) = f·ln ρ (1/s; comparable across frequencies, unlike ρ per period),
      critical_delay_s (nl,) exact continuous-time margin, pade_critical_delay_s (nl,) Padé-3 margin,
      and the axes themselves (lam, delay_s, freq_hz, duty).
    Timings are rounded to whole dt steps as in `spectral_radius`. One matrix exponential per λ and one batched
    eigvals per distinct rounded (period, delay, on-time) over all λ: the paper's 4725-cell grid takes ~0.2 s.
    """
    if not isinstance(params, PendulumParams):
        raise ConfigError(f"params: expected a PendulumParams, got {type(params).__name__}")
    lam = _check_axis("lam", lam, "0 <= lam <= 1", lambda v: 0.0 <= v <= 1.0)
    delay_s = _check_axis("delay_s", delay_s, "delay_s >= 0 s, finite", lambda v: v >= 0)
    freq_hz = _check_axis("freq_hz", freq_hz, "freq_hz > 0 Hz, finite", lambda v: v > 0)
    duty = _check_axis("duty", duty, "0 < duty <= 1 (a fraction)", lambda v: 0.0 < v <= 1.0)
    cells = lam.size * delay_s.size * freq_hz.size * duty.size
    if cells > MAX_CELLS:
        raise ConfigError(f"grid: {cells} cells is more than {MAX_CELLS:.0e}; use coarser axes")
    dt = _check("dt", dt, "dt > 0 s, finite", lambda v: v > 0)
    longest = max(1.0 / freq_hz.min(), delay_s.max()) / dt
    if lam.size * longest * 48 > MAX_BYTES:  # the step powers: (λ, steps of the longest period, 2, 3) float64
        raise ConfigError(f"dt: {dt!r} s is out of range for this grid; allowed: dt >= "
                          f"{lam.size * max(1.0 / freq_hz.min(), delay_s.max()) * 48 / MAX_BYTES:.2g} s (the longest "
                          f"period or delay would take {longest:.3g} steps)")
    k_passive = lam * params.k_total
    k_active = (1.0 - lam) * params.k_total
    timing = {(i, j, c): _timing(d, f, u, dt, min_on_s)
              for j, d in enumerate(delay_s) for i, f in enumerate(freq_hz) for c, u in enumerate(duty)}
    n_max = max(t[0] for t in timing.values())
    ones = np.ones_like(lam)
    phi_pow, csum = _zoh_powers(params.inertia * ones, params.damping * ones, k_passive + params.mgl, float(dt), n_max)
    radius = np.empty((lam.size, delay_s.size, freq_hz.size, duty.size))
    cache: dict[tuple[int, int, int], np.ndarray] = {}  # equal rounded timings share one eigen-solve
    for (i, j, c), key in timing.items():
        if key not in cache:
            cache[key] = _radius(_monodromy(phi_pow, csum, k_active, *key))
        radius[:, j, i, c] = cache[key]
    plant = [(params.inertia, params.damping, kp, ka, params.mgl) for kp, ka in zip(k_passive, k_active)]
    with np.errstate(divide="ignore"):  # ρ = 0 (deadbeat) is a rate of −inf
        rate = np.log(radius) * freq_hz[None, None, :, None]
    return {
        "spectral_radius": radius,
        "stable": radius < 1.0,
        "growth_rate_per_s": rate,
        "critical_delay_s": np.array([critical_delay(*p) for p in plant]),
        "pade_critical_delay_s": np.array([pade_critical_delay(*p, order=3) for p in plant]),
        "lam": lam, "delay_s": delay_s, "freq_hz": freq_hz, "duty": duty,
    }


# --------------------------------------------------------------------------------------------- time responses


def _rk4_dde(inertia, damping, k0, k_active, delay_s, t_end, dt) -> tuple[np.ndarray, np.ndarray]:
    """Fixed-step RK4 for I θ'' + B θ' + K0(θ − 1) + K_a(θ(t − τ) − H(t − τ)) = 0, rest history (θ = 0 for t <= 0).

    The step h <= dt divides τ exactly (h = τ / ceil(τ/dt)), so the delayed reference step and the derivative jumps
    it propagates fall on grid nodes; delayed values at the RK4 half-steps come from cubic Hermite interpolation of
    the stored (θ, θ') nodes, which keeps the scheme 4th order. τ = 0 reduces to plain RK4 of the undelayed ODE.
    """
    if delay_s > 0.0:
        lag = max(int(math.ceil(delay_s / dt - 1e-9)), 1)
        h = delay_s / lag
    else:
        lag, h = 0, dt
    n = int(math.ceil(t_end / h - 1e-9))
    a, b, c = -k0 / inertia, -damping / inertia, -k_active / inertia
    th = [0.0] * (n + 1)
    om = [0.0] * (n + 1)
    x, w = 0.0, 0.0
    for i in range(n):
        if lag == 0:
            # Undelayed: the "delayed" angle is the stage angle itself.
            f0 = (k0 + k_active) / inertia
            a0 = a + c
            k1x, k1w = w, a0 * x + b * w + f0
            x2, w2 = x + 0.5 * h * k1x, w + 0.5 * h * k1w
            k2x, k2w = w2, a0 * x2 + b * w2 + f0
            x3, w3 = x + 0.5 * h * k2x, w + 0.5 * h * k2w
            k3x, k3w = w3, a0 * x3 + b * w3 + f0
            x4, w4 = x + h * k3x, w + h * k3w
            k4x, k4w = w4, a0 * x4 + b * w4 + f0
        else:
            j = i - lag
            ta, wa = (th[j], om[j]) if j >= 0 else (0.0, 0.0)
            tb, wb = (th[j + 1], om[j + 1]) if j + 1 >= 0 else (0.0, 0.0)
            tm = 0.5 * (ta + tb) + 0.125 * h * (wa - wb)
            f0 = (k0 + (k_active if j >= 0 else 0.0)) / inertia  # the reference reaches the motor τ late
            k1x, k1w = w, a * x + b * w + c * ta + f0
            x2, w2 = x + 0.5 * h * k1x, w + 0.5 * h * k1w
            k2x, k2w = w2, a * x2 + b * w2 + c * tm + f0
            x3, w3 = x + 0.5 * h * k2x, w + 0.5 * h * k2w
            k3x, k3w = w3, a * x3 + b * w3 + c * tm + f0
            x4, w4 = x + h * k3x, w + h * k3w
            k4x, k4w = w4, a * x4 + b * w4 + c * tb + f0
        x += h / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x)
        w += h / 6.0 * (k1w + 2.0 * k2w + 2.0 * k3w + k4w)
        th[i + 1], om[i + 1] = x, w
    return h * np.arange(n + 1), np.array(th)


def step_response(inertia, damping, k_passive, k_active, mgl, delay_s, t_end=1.0, dt=1e-4, exact=True,
                  order=3) -> tuple[np.ndarray, np.ndarray]:
    """Response θ(t) (rad) to a unit step of θ_d at t = 0, from rest at θ = 0; returns (t (n,) s, theta (n,)).

    The system is the one with the transfer function (K_a e^{−τs} + K0)/(I s² + B s + K_a e^{−τs} + K0),
    K0 = K_p + mgl: I θ'' + B θ' + K0 (θ − θ_d) + K_a (θ(t − τ) − θ_d(t − τ)) = 0, i.e. the motor sees the
    reference as late as the angle. (With an undelayed θ_d in the motor term the numerator would be K_a + K0:
    the same poles, a different response during the first τ.)
    exact=False: the Padé-`order` LTI model simulated with scipy.signal.lsim on t = 0, dt, …, >= t_end.
    exact=True: the true delay, by fixed-step RK4 with Hermite-interpolated history (4th order); the step is dt,
    or the largest step below dt that divides delay_s (delay_s itself when delay_s < dt, so microsecond delays are
    slow), and t runs to the first node >= t_end.
    """
    inertia, damping, k_passive, k_active, mgl = _check_plant(inertia, damping, k_passive, k_active, mgl)
    delay_s = _check_delay("delay_s", delay_s)
    t_end = _check("t_end", t_end, "t_end > 0 s, finite", lambda v: v > 0)
    dt = _check("dt", dt, "0 < dt <= t_end s", lambda v: 0 < v <= t_end)
    k0 = k_passive + mgl
    if exact:
        return _rk4_dde(inertia, damping, k0, k_active, delay_s, t_end, dt)
    pnum, pden = pade(delay_s, order)
    num = np.polyadd(k_active * pnum, k0 * pden)
    den = _characteristic(inertia, damping, k_passive, k_active, mgl, delay_s, order)
    t = dt * np.arange(int(math.ceil(t_end / dt - 1e-9)) + 1)
    import scipy.signal  # here: importing it takes 0.7 s of every command's start, and only this needs it

    _, theta, _ = scipy.signal.lsim((num, den), U=np.ones_like(t), T=t)
    return t, np.asarray(theta)


# --------------------------------------------------------------------------------------------- the simulated leg


def leg_linearisation(body_mass, segment_length, q_eq, knee_damping=0.05, hip_damping=0.01, link_inertia=0.0,
                      k_total=PAPER_K_TOTAL) -> PendulumParams:
    """Knee-coordinate pendulum of the simulated leg about the knee flexion q_eq (rad, 0 = straight, 0 < q_eq < π).

    Two equal segments L = `segment_length` (m), a point mass M = `body_mass` (kg) at the hip on a vertical rail, the
    hip held at half the knee angle so that the foot stays under the hip on the floor: hip height
    h(q) = 2 L cos(q/2) (+ foot radius, a constant that drops out). With q the only coordinate,
      kinetic energy ½ M ḣ² = ½ M (dh/dq)² q̇²  →  inertia = M L² sin²(q_eq/2) + link_inertia (kg·m²),
      potential M g h(q)                      →  mgl = d²(M g h)/dq² = −½ M g L cos(q_eq/2) (Nm/rad, < 0: gravity
                                                 destabilises the bent leg; the spring preload that holds the weight
                                                 at q_eq is a constant and does not enter the linearisation),
      damping: the knee's, plus the hip's seen through q̇_hip = q̇/2 (power b_h q̇²/4) → knee_damping + hip_damping/4.
    `link_inertia` (kg·m²) adds whatever the point-mass model leaves out (the segments' own masses);
    `k_total` (Nm/rad) is copied into the result. The velocity term M h'(q) h''(q) q̇² of the equation of motion is
    quadratic in q̇ and vanishes in the linearisation; the segment masses (unless given as `link_inertia`) and the
    compliance of the foot contact (the foot is taken as pinned) are neglected.
    """
    m = _check("body_mass", body_mass, "body_mass > 0 kg", lambda v: v > 0)
    length = _check("segment_length", segment_length, "segment_length > 0 m", lambda v: v > 0)
    q = _check("q_eq", q_eq, "0 < q_eq < π rad (knee flexion; 0 = straight leg)", lambda v: 0.0 < v < math.pi)
    b_k = _check("knee_damping", knee_damping, "knee_damping >= 0 Nms/rad", lambda v: v >= 0)
    b_h = _check("hip_damping", hip_damping, "hip_damping >= 0 Nms/rad", lambda v: v >= 0)
    j = _check("link_inertia", link_inertia, "link_inertia >= 0 kg·m²", lambda v: v >= 0)
    dh_dq = -length * math.sin(0.5 * q)
    d2h_dq2 = -0.5 * length * math.cos(0.5 * q)
    return PendulumParams(inertia=m * dh_dq**2 + j, damping=b_k + 0.25 * b_h, k_total=float(k_total),
                          mgl=m * G * d2h_dq2)
