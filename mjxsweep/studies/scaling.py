"""Animal sensorimotor delays and robot mass (`mjxsweep scaling`, docs/scaling.md).

The paper motivates its delays with the allometric law for the sensorimotor delay of animals, t = 0.031 · M^0.21
(t in s, M in kg): ≈ 28 ms for the 0.6 kg leg, ≈ 36 ms for a 2 kg quadruped. `animal_delay_s` is the law.

`run_scaling` asks what passive ratio λ a robot of mass M needs to land with an animal's delay: per mass, the leg
scaled geometrically to M (`robots.scaled_leg`, every exponent in its docstring) gets the law's delay (rounded to
whole physics steps), and the boundary search (`boundary.search_boundary`) finds λ* per control rate (and duty):
the smallest λ from which every λ lands. The dimensionless view: delay × ω_n, ω_n = √((K_total + mgl) / I) of the
linearised standing leg (`link.leg_pendulum`, docs/analysis.md), and the control period × ω_n. One engine search per
mass (each mass is another MJCF), all in one resumable batch job; the file is the one HDF5 layout of mjxsweep with
a `mass_kg` axis.
"""

from __future__ import annotations

import math
import os
import time
from pathlib import Path
from typing import Any, Sequence

import h5py
import matplotlib
import numpy as np
from matplotlib.figure import Figure
from matplotlib.ticker import FormatStrFormatter, NullFormatter
from tqdm import tqdm

from ..core.samples import lowest_from_which_all
from ..analysis.link import analytic_viable, leg_pendulum
from ..core.config import ConfigError, SweepConfig, parse_spec
from ..core.grid import AXIS_UNITS, axis_values
from ..core.metrics import STATUS_TABLE
from ..robots import get_robot, robot_config
from ..robots.scaled_leg import MASS_RANGE_KG, REFERENCE_MASS_KG, check_mass, scaled_leg
from ..storage import (BatchStore, batch_job_to_file, decoded_attrs, open_checked, write_figure, write_gridded,
                       write_labelled)
from .boundary import make_search, search_boundary

LAW_COEFF_S = 0.031  # s at 1 kg
LAW_EXPONENT = 0.21
DEFAULT_MASSES_KG = (0.1, 0.6, 2.0, 10.0, 100.0)
DEFAULT_FREQ_HZ = (20.0, 50.0, 100.0, 250.0, 1000.0)  # the paper's rates
DEFAULT_DUTY = (1.0,)
DEFAULT_TOL = 0.02
# 26 pre-scan values on the 51-value lattice of tol 0.02 leave one bisection round: two engine batches per mass. The
# native backend's batch costs ≈ 2.5 ms per physics step whatever its size (its per-step Python and JAX dispatch), so
# this halves the time of the boundary's default 11 (three rounds, four batches): 13.3 s against 24.7 s for the
# 0.6 kg leg at 3 rates on the 2-core CPU, the same λ*.
DEFAULT_PRESCAN = 26
FORMAT = "mjxsweep.scaling/1"
LINEAR_LAM = 101  # λ values of the linearised leg's boundary (step 0.01)
MAX_MASSES = 1000
UNITS = {**AXIS_UNITS, "mass_kg": "kg"}


# ------------------------------------------------------------------------------------------------ the law


def check_masses(values: Sequence[Any], field: str = "mass_kg",
                 allowed: tuple[float, float] | None = None) -> tuple[float, ...]:
    """Masses (kg) as a tuple of floats: non-empty, distinct, each finite and > 0 (and within `allowed`, the scaled
    leg's range for a sweep), else one ConfigError naming `field`."""
    values = tuple(np.atleast_1d(np.asarray(values, dtype=object)).tolist())
    if not values:
        raise ConfigError(f"{field}: the axis is empty; give at least one mass in kg")
    if len(values) > MAX_MASSES:
        raise ConfigError(f"{field}: {len(values)} masses is more than {MAX_MASSES}")
    out = tuple(_positive(v, field, "finite mass_kg > 0 kg") if allowed is None else check_mass(v, field, allowed)
                for v in values)
    if len(set(out)) != len(out):
        raise ConfigError(f"{field}: values must be distinct, got {list(out)}")
    return out


def _positive(value: Any, field: str, allowed: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ConfigError(f"{field}: {value!r} is not a number; allowed: {allowed}") from None
    if isinstance(value, bool) or not (math.isfinite(v) and v > 0):
        raise ConfigError(f"{field}: {value!r} is out of range; allowed: {allowed}")
    return v


def animal_delay_s(mass_kg: float | Sequence[float] | np.ndarray) -> float | np.ndarray:
    """Sensorimotor delay (s) of an animal of `mass_kg` (kg): 0.031 · M^0.21. A scalar gives a float, a sequence an
    array; a mass that is not finite and > 0 is a ConfigError naming mass_kg."""
    if np.ndim(mass_kg) == 0:
        return LAW_COEFF_S * _positive(mass_kg, "mass_kg", "finite mass_kg > 0 kg") ** LAW_EXPONENT
    masses = np.array([_positive(m, "mass_kg", "finite mass_kg > 0 kg") for m in np.ravel(mass_kg)], float)
    return (LAW_COEFF_S * masses**LAW_EXPONENT).reshape(np.shape(mass_kg))


def parse_masses(text: str) -> tuple[float, ...]:
    """A mass axis from the command line: `0.1,0.6,2` or `start:stop:step` (config.parse_spec), or `log:START:STOP:N`:
    N values evenly spaced in log M from START to STOP, both included, rounded to 4 significant digits."""
    text = text.strip()
    if not text.startswith("log:"):
        return check_masses(parse_spec("mass_kg", text))
    parts = text[4:].split(":")
    try:
        if len(parts) != 3:
            raise ValueError
        lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
    except ValueError:
        raise ConfigError(f"mass_kg: cannot parse {text!r}; use log:START:STOP:N (e.g. log:0.1:100:7)") from None
    lo, hi = _positive(lo, "mass_kg", "log:START:STOP:N with 0 < START"), _positive(hi, "mass_kg", "0 < STOP")
    if not (hi >= lo and 1 <= n <= MAX_MASSES) or (n == 1 and hi != lo):
        raise ConfigError(f"mass_kg: range {text!r} needs STOP >= START and 1 <= N <= {MAX_MASSES} (N = 1 only when "
                          "START = STOP)")
    values = np.geomspace(lo, hi, n) if n > 1 else np.array([lo])
    return check_masses(tuple(dict.fromkeys(float(f"{v:.4g}") for v in values)))


def delay_table(masses: Sequence[float] = DEFAULT_MASSES_KG) -> dict[str, list[float]]:
    """{"mass_kg": [...], "delay_s": [...]} of the law (what `mjxsweep scaling --json` prints)."""
    masses = check_masses(masses)
    return {"mass_kg": list(masses), "delay_s": [float(d) for d in animal_delay_s(masses)]}


def format_delay_table(masses: Sequence[float] = DEFAULT_MASSES_KG) -> str:
    t = delay_table(masses)
    lines = [f"sensorimotor delay of animals: t = {LAW_COEFF_S:g} * M^{LAW_EXPONENT:g} s",
             f"{'mass (kg)':>12} {'delay (ms)':>11}"]
    lines += [f"{m:>12g} {d * 1e3:>11.1f}" for m, d in zip(t["mass_kg"], t["delay_s"])]
    return "\n".join(lines)


# ------------------------------------------------------------------------------------------------ the search


def mass_config(mass_kg: float, freq_hz: Sequence[float] = DEFAULT_FREQ_HZ, duty: Sequence[float] = DEFAULT_DUTY,
                model_dir: str | Path | None = None) -> SweepConfig:
    """The scaled leg of `mass_kg` with its animal delay (whole physics steps), λ over 0 … 1, the rates and duties."""
    robot = scaled_leg(mass_kg, model_dir)
    dt_ms = robot_config({}, robot).timestep_s * 1e3
    delay_ms = round(animal_delay_s(mass_kg) * 1e3 / dt_ms) * dt_ms
    return robot_config({"lam": [0.0, 1.0], "delay_ms": [delay_ms], "freq_hz": list(freq_hz), "duty": list(duty)},
                        robot)


def make_scaling(masses: Sequence[float] = DEFAULT_MASSES_KG, *, freq_hz: Sequence[float] = DEFAULT_FREQ_HZ,
                 duty: Sequence[float] = DEFAULT_DUTY, tol: float = DEFAULT_TOL, prescan: int = DEFAULT_PRESCAN,
                 model_dir: str | Path | None = None) -> dict[str, Any]:
    """Every mass's config and boundary search, validated before anything compiles (one ConfigError naming the
    field): masses within the scaled leg's range, the rates and duties as a sweep's, tol and prescan as a search's."""
    masses = check_masses(masses, allowed=MASS_RANGE_KG)
    configs = [mass_config(m, freq_hz, duty, model_dir) for m in masses]
    searches = [make_search(c, along="lam", tol=tol, prescan=prescan) for c in configs]
    return {"masses": masses, "configs": configs, "searches": searches, "tol": searches[0].tol,
            "prescan": prescan, "freq_hz": axis_values(configs[0])["freq_hz"],
            "duty": np.asarray(configs[0].duty, float)}


def leg_numbers(config: SweepConfig) -> dict[str, float]:
    """The scaled leg's numbers: its linearisation at the standing equilibrium (I, B, mgl, ω_n, ζ), lengths, delay."""
    p = leg_pendulum(config)
    stiff = p.k_total + p.mgl
    robot = get_robot(config.robot)
    layout = robot.layout(robot.load(config.model or None))
    omega = math.sqrt(stiff / p.inertia)
    delay_s = config.delay_ms[0] * 1e-3
    return {"omega_n_rad_s": omega, "damping_ratio": p.damping / (2.0 * math.sqrt(stiff * p.inertia)),
            "inertia_kgm2": p.inertia, "damping_nms": p.damping, "mgl_nm": p.mgl, "k_total": p.k_total,
            "torque_limit_nm": config.torque_limit_nm, "drop_height_m": config.drop_height_m[0],
            "leg_length_m": layout.leg_length_m, "duration_s": config.duration_s,
            "max_settling_s": config.max_settling_s, "delay_s": delay_s, "delay_omega_n": delay_s * omega}


def linear_lam_star(config: SweepConfig) -> np.ndarray:
    """(freq, duty): the linearised leg's λ* on a 0.01 grid, the smallest λ from which every λ lands when the linear
    leg's own landing is scored by the simulation's viability rule (`link.analytic_viable(..., "response")`, which
    predicts 97.9 % of the paper grid's verdicts, docs/analysis.md); NaN where λ = 1 fails."""
    lam = np.linspace(0.0, 1.0, LINEAR_LAM)
    axes = axis_values(config)
    ok = analytic_viable({"axes": {"lam": lam, "delay_s": axes["delay_s"], "freq_hz": axes["freq_hz"],
                                   "duty": axes["duty"]}, "config": config.to_dict()}, "response")[:, 0]
    return lowest_from_which_all(lam, ok)  # (freq, duty): every λ at or above lands


def scaling_search(spec: dict[str, Any], *, device: str | None = None, backend: str | None = "auto",
                   progress: bool = True, store: BatchStore | None = None) -> dict[str, Any]:
    """Run every mass's boundary search; returns the (mass, freq, duty) arrays, the per-mass numbers and the work."""
    t0 = time.perf_counter()
    stars, n_tr, linear, numbers, stats = [], [], [], [], []
    bar = tqdm(list(zip(spec["masses"], spec["configs"], spec["searches"])), unit="mass", disable=not progress,
               desc="scaling")
    for mass, config, search in bar:
        bar.set_postfix(mass_kg=f"{mass:g}")
        res = search_boundary(search, device=device, backend=backend, progress=False, store=store)
        stars.append(res["star"][0])  # (delay = 1, freq, duty) -> (freq, duty)
        n_tr.append(res["n_transitions"][0])
        linear.append(linear_lam_star(config))
        numbers.append(leg_numbers(config))
        stats.append({"mass_kg": mass, **{k: res["stats"][k] for k in ("n_simulations", "n_configurations",
                                                                          "n_rounds", "compile_s", "run_s", "wall_s",
                                                                          "reused_batches")}})
        device_name, resolved = res["device"], res["backend"]
    omega = np.array([n["omega_n_rad_s"] for n in numbers])
    return {"spec": spec, "lam_star": np.array(stars), "n_transitions": np.array(n_tr, np.int32),
            "lam_star_linear": np.array(linear), "numbers": numbers, "per_mass": stats,
            "omega_n_period": omega[:, None, None] / spec["freq_hz"][None, :, None] * np.ones(len(spec["duty"])),
            "delay_law_s": np.asarray(animal_delay_s(spec["masses"])), "device": device_name, "backend": resolved,
            "n_simulations": int(sum(s["n_simulations"] for s in stats)), "wall_s": time.perf_counter() - t0}


# ------------------------------------------------------------------------------------------------ the file

PER_MASS = {  # per-mass datasets: name -> (key in leg_numbers, units, description)
    "delay_s": ("delay_s", "s", "the simulated delay: the law's, rounded to whole physics steps"),
    "omega_n_rad_s": ("omega_n_rad_s", "rad/s", "natural frequency sqrt((K_total + mgl) / I) of the linearised "
                      "standing leg at lam = 1 (mjxsweep.analysis.link)"),
    "delay_omega_n": ("delay_omega_n", "1", "delay_s x omega_n_rad_s: the dimensionless delay"),
    "damping_ratio": ("damping_ratio", "1", "B / (2 sqrt((K_total + mgl) I)) of the linearised leg"),
    "k_total": ("k_total", "Nm/rad", "knee stiffness K_total (scaled as M L)"),
    "torque_limit_nm": ("torque_limit_nm", "Nm", "motor torque bound (scaled as M L)"),
    "inertia_kgm2": ("inertia_kgm2", "kg m^2", "knee-space inertia of the standing leg"),
    "drop_height_m": ("drop_height_m", "m", "hip height at release (scaled as L)"),
    "leg_length_m": ("leg_length_m", "m", "hip-to-foot-centre length of the straight leg"),
    "duration_s": ("duration_s", "s", "simulated time after release (scaled as L^(1/2))"),
    "max_settling_s": ("max_settling_s", "s", "settling limit of the viability rule (scaled as L^(1/2))"),
}


def write_scaling(path: str | os.PathLike, result: dict[str, Any], attrs: dict[str, Any]) -> Path:
    """HDF5 in mjxsweep's layout: axes mass_kg × freq_hz × duty; `lam_star`, `lam_star_linear`, `n_transitions`,
    `omega_n_period` over them; the law's delay, the simulated delay, ω_n, delay × ω_n and the scaled quantities per
    mass; each mass's generated MJCF (`mjcf`); attributes: the law, tol, prescan, work, per-mass configs."""
    spec = result["spec"]
    axes = {"mass_kg": np.asarray(spec["masses"], float), "freq_hz": spec["freq_hz"], "duty": spec["duty"]}
    specs = {
        "lam_star": ("1", "the smallest lam such that every lam at or above it lands, with the animal delay of the "
                     "mass (NaN: lam = 1 fails)"),
        "lam_star_linear": ("1", "the linearised leg's: the smallest lam (step 0.01) from which every lam lands when "
                            "its linear landing is scored by the same viability rule (mjxsweep.analysis.link, 'response'; "
                            "NaN: lam = 1 fails)"),
        "n_transitions": ("1", "verdict changes bracketed by the pre-scan"),
        "omega_n_period": ("1", "omega_n / freq_hz: the control period in units of 1 / omega_n"),
    }
    metrics = {k: result[k] for k in specs}

    def extra(fh):
        scale = fh["mass_kg"]
        columns = {"delay_law_s": (result["delay_law_s"], "s", f"the animal delay {LAW_COEFF_S:g} * M^"
                                                               f"{LAW_EXPONENT:g}")}
        columns |= {name: (np.array([n[key] for n in result["numbers"]]), u, d) for name, (key, u, d) in
                    PER_MASS.items()}
        columns["mjcf"] = (np.array([Path(c.model).read_text() for c in spec["configs"]], dtype=h5py.string_dtype()),
                           "", "the generated MJCF of each mass (mjxsweep.robots.scaled_leg)")
        for name, (data, units, desc) in columns.items():
            write_labelled(fh, name, data, [scale], units, desc, label=True)

    config = {"mass_kg": list(spec["masses"]), "freq_hz": [float(f) for f in spec["freq_hz"]],
              "duty": [float(d) for d in spec["duty"]], "tol": spec["tol"], "prescan": spec["prescan"],
              "timestep_s": spec["configs"][0].timestep_s}
    all_attrs = {"law": {"coefficient_s": LAW_COEFF_S, "exponent": LAW_EXPONENT},
                 "reference_mass_kg": REFERENCE_MASS_KG, "tol": spec["tol"], "prescan": spec["prescan"],
                 "n_simulations": result["n_simulations"], "device": result["device"], "backend": result["backend"],
                 "robot": "leg", "per_mass": result["per_mass"], "wall_s": result["wall_s"],
                 "configs": [c.to_dict() for c in spec["configs"]], **attrs}
    return write_gridded(Path(path), FORMAT, axes, UNITS, metrics, specs, STATUS_TABLE, config, all_attrs,
                         extra=extra)


def run_scaling(spec: dict[str, Any], out_path: str | os.PathLike, *, device=None, backend="auto", progress=True,
                force=False, resume=False) -> dict[str, Any]:
    """Search every mass and write the file; finished batches are kept in OUT.partial/ until then (--resume)."""
    return batch_job_to_file(Path(out_path), resume=resume, force=force, what="scaling sweep", write=write_scaling,
                             compute=lambda store: scaling_search(spec, device=device, backend=backend,
                                                                  progress=progress, store=store))


def read_scaling(path: str | os.PathLike) -> dict[str, Any]:
    """A scaling file as plain NumPy: axes, the (mass, freq, duty) arrays, the per-mass arrays, attributes."""
    path = Path(path)
    with open_checked(path, fmt=FORMAT, what="an mjxsweep scaling file") as fh:
        attrs = decoded_attrs(fh)
        data = {k: fh[k][...] for k in fh if k != "mjcf"}
    return {"axes": {k: data.pop(k) for k in ("mass_kg", "freq_hz", "duty")}, **data, "attrs": attrs}


# ------------------------------------------------------------------------------------------------ figure, summary


def plot_scaling_file(path: str | os.PathLike, out: str | os.PathLike | None = None, fig: Figure | None = None) -> Path:
    """Three panels: λ* against mass per rate (log mass; the animal delay on the top axis); λ* against delay × ω_n
    per rate (the dimensionless delay); λ* against the control period × ω_n per mass (the dimensionless rate). The
    linearised leg's λ* dashed. Written to `out` (default: FILE_lam_star.png)."""
    path = Path(path)
    d = read_scaling(path)
    mass, freq, duty = d["axes"]["mass_kg"], d["axes"]["freq_hz"], d["axes"]["duty"]
    fig = fig if fig is not None else Figure(figsize=(15.0, 4.4), layout="constrained")
    (ax_m, ax_d, ax_t) = fig.subplots(1, 3, sharey=True)
    by_rate = matplotlib.colormaps["viridis"](np.linspace(0, 0.9, freq.size))
    by_mass = matplotlib.colormaps["plasma"](np.linspace(0, 0.85, mass.size))
    styles = ["-", ":", "-."]
    for r in range(duty.size):
        tag = f", duty {duty[r]:.0%}" if duty.size > 1 else ""
        for c in range(freq.size):
            period = d["omega_n_period"][:, c, r]
            for ax, x, label in ((ax_m, mass, f"{freq[c]:g} Hz{tag}"),
                                 (ax_d, d["delay_omega_n"], f"{freq[c]:g} Hz{tag} (ω_n T {period.max():.2g} … "
                                                            f"{period.min():.2g})")):
                ax.plot(x, d["lam_star"][:, c, r], styles[r % 3], marker="o", ms=3.5, lw=1.4, color=by_rate[c],
                        label=label)
                ax.plot(x, d["lam_star_linear"][:, c, r], "--", lw=0.9, color=by_rate[c])
        for i in range(mass.size):
            x = d["omega_n_period"][i, :, r]
            ax_t.plot(x, d["lam_star"][i, :, r], styles[r % 3], marker="o", ms=3.5, lw=1.4, color=by_mass[i],
                      label=f"{mass[i]:g} kg{tag} (τ ω_n {d['delay_omega_n'][i]:.2f})")
            ax_t.plot(x, d["lam_star_linear"][i, :, r], "--", lw=0.9, color=by_mass[i])
    ax_m.set_xscale("log")
    ax_m.set_xlabel("robot mass M (kg)")
    ax_m.set_ylabel(r"$\lambda^*$: smallest λ from which every λ lands")
    law = lambda m: 1e3 * LAW_COEFF_S * np.maximum(m, 1e-12) ** LAW_EXPONENT
    top = ax_m.secondary_xaxis("top", functions=(law, lambda t: (np.maximum(t, 1e-12) / (1e3 * LAW_COEFF_S))
                                                 ** (1 / LAW_EXPONENT)))
    top.set_xticks([t for t in (10, 15, 20, 30, 40, 60, 80, 100, 150) if law(mass.min()) * 0.9 <= t
                    <= law(mass.max()) * 1.1])
    top.xaxis.set_major_formatter(FormatStrFormatter("%g"))
    top.xaxis.set_minor_formatter(NullFormatter())
    top.set_xlabel(f"animal delay τ = {LAW_COEFF_S:g}·M^{LAW_EXPONENT:g} (ms)", fontsize=9)
    ax_d.set_xlabel(r"delay × natural frequency, τ $\omega_n$ (rad); $\omega_n = \sqrt{(K_{total} + mgl)/I}$")
    ax_t.set_xscale("log")
    ax_t.set_xlabel(r"control period × natural frequency, $\omega_n T = \omega_n / f$")
    for ax in (ax_m, ax_d, ax_t):
        ax.set_ylim(-0.03, 1.03)
        ax.grid(alpha=0.3)
    ax_m.legend(fontsize=7, loc="upper right", title="rate")
    ax_d.legend(fontsize=7, loc="upper right", title="rate (its ω_n T over the masses)", title_fontsize=7)
    ax_t.legend(fontsize=7, loc="upper left", title="mass (its τ ω_n)", title_fontsize=7)
    fig.suptitle(f"the geometrically scaled leg with the animal delay: solid, λ* simulated to {d['attrs']['tol']:g} "
                 f"({int(d['attrs']['n_simulations'])} simulations); dashed, the linearised leg's landing under the "
                 "same viability rule", fontsize=9)
    target = Path(out) if out else path.with_name(f"{path.stem}_lam_star.png")
    write_figure(fig, target, dpi=110)
    return target


def summary_table(result: dict[str, Any]) -> str:
    """Per mass: the delay, ω_n, delay × ω_n and λ* per rate (first duty; the linearised leg's in brackets)."""
    spec = result["spec"]
    freq, duty = spec["freq_hz"], spec["duty"]
    lines = []
    for r, du in enumerate(duty):
        lines.append(f"λ* (duty {du:.0%}; linearised leg in brackets; NaN: λ = 1 fails)")
        lines.append(f"{'mass kg':>8} {'delay ms':>8} {'ω_n rad/s':>9} {'τ·ω_n':>6} "
                     + "".join(f"{f'{f:g} Hz':>14}" for f in freq))
        for i, (m, n) in enumerate(zip(spec["masses"], result["numbers"])):
            cells = "".join(f"{result['lam_star'][i, c, r]:>7.3f} ({result['lam_star_linear'][i, c, r]:.3f})"
                            .rjust(14) for c in range(freq.size))
            lines.append(f"{m:>8g} {n['delay_s'] * 1e3:>8.0f} {n['omega_n_rad_s']:>9.2f} {n['delay_omega_n']:>6.3f} "
                         + cells)
    lines.append(f"work        {result['n_simulations']} simulations in {len(spec['masses'])} searches (tol "
                 f"{spec['tol']:g}, pre-scan {spec['prescan']}); device {result['device']}, backend "
                 f"{result['backend']}; wall {result['wall_s']:.1f} s")
    if "path" in result:
        lines.append(f"output      {result['path']}")
    return "\n".join(lines)


def summary_json(result: dict[str, Any]) -> dict[str, Any]:
    spec = result["spec"]
    nan = lambda a: [[None if math.isnan(v) else float(v) for v in row] for row in a]  # JSON has no NaN
    return {"mass_kg": list(spec["masses"]), "delay_s": [n["delay_s"] for n in result["numbers"]],
            "delay_law_s": [float(v) for v in result["delay_law_s"]],
            "omega_n_rad_s": [n["omega_n_rad_s"] for n in result["numbers"]],
            "delay_omega_n": [n["delay_omega_n"] for n in result["numbers"]],
            "freq_hz": [float(f) for f in spec["freq_hz"]], "duty": [float(d) for d in spec["duty"]],
            "lam_star": [nan(a) for a in result["lam_star"]],
            "lam_star_linear": [nan(a) for a in result["lam_star_linear"]],
            "n_simulations": result["n_simulations"], "wall_s": result["wall_s"], "path": result.get("path")}


__all__ = ["animal_delay_s", "delay_table", "format_delay_table", "make_scaling", "parse_masses", "read_scaling",
           "run_scaling", "plot_scaling_file", "summary_table"]
