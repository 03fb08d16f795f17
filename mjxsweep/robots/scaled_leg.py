"""The single leg scaled geometrically to another total mass: models/leg.xml rewritten with mujoco.MjSpec.

With μ = M / 0.6 kg the mass ratio and s = μ^(1/3) the length ratio (the same density and shape):

    lengths (body and geom positions, sizes, drop height, contact width)   × s
    masses                                                                 × μ
    link inertias (mass · length²)                                         × μ s²
    knee stiffness K_total and the motor's torque limit                    × μ s
    hinge damping (the hip's and the knee's)                               × μ s^(3/2)
    times (duration, settling limit, final window, constraint time consts) × s^(1/2)

Why these: the drop converts m g h (∝ μ s, as h ∝ s) into spring energy ½ K θ²; the same peak knee angle θ (so the
same compression fraction of the leg) needs K ∝ μ s. Standing gives the same rule (K θ = m g l ∝ μ s). A torque
limit ∝ K saturates at the same angle. With I ∝ μ s² the natural frequency ω_n = √((K + mgl) / I) ∝ s^(−1/2): every
time of the drop (fall, contact, oscillation) scales by s^(1/2), as gravity demands of similar bodies (the Froude
rule). B ∝ √(K I) ∝ μ s^(3/2) keeps the damping ratio. MuJoCo's constraints are scaled the same way: their time
constants (solref) by s^(1/2) and the contact's impedance width (a distance) by s, so the soft foot sinks by the
same fraction of the leg. Angles (the knee range, the spring's rest angle), friction and gravity stay.

The generated file holds 6 significant digits per number (MuJoCo's XML writer), so a scaled quantity is exact to
5e-6 relative; at 0.6 kg nothing is rounded and the model equals the shipped one bit for bit.

What does NOT scale: the physics step (1 ms; delays and control periods are whole steps of it), the control rates and
the delays themselves (the swept quantities). So a heavier leg is simulated with relatively more steps per
oscillation, and a lighter one with fewer; `tests/test_scaling.py` checks that the λ = 1 drop keeps its peak
compression across the masses anyway.

To the engine a scaled leg IS the leg with another MJCF: its config names robot "leg" and `model` = the generated file
(written once per mass and source, by content, to `directory`), so sweeps, boundary searches, the linearisation
(`mjxsweep.analysis.link`) and resume run it unchanged, and a file's stored config reproduces it.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
import tempfile
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from ..core.config import ConfigError, make_config
from .base import ModelError, model_path
from .leg import Leg

REFERENCE_MASS_KG = 0.6  # the shipped leg (models/leg.xml)
# Above ≈ 280 kg the scaled torque limit (2.7 Nm · μ s) passes the config's 1e4 Nm bound; below 0.01 kg the leg is
# 8 cm long and its 3 mm foot sinks into a contact the 1 ms step barely resolves.
MASS_RANGE_KG = (0.01, 250.0)
# Config fields in each scaling class (the defaults of the shipped leg are scaled; everything else is kept).
LENGTH_FIELDS = ("min_final_height_m",)
LENGTH_AXES = ("drop_height_m",)
TIME_FIELDS = ("duration_s", "max_settling_s", "final_window_s")
STIFFNESS_FIELDS = ("torque_limit_nm",)
STIFFNESS_AXES = ("k_total",)
SUBDIR = "mjxsweep-scaled-leg"


def check_mass(mass_kg: Any, field: str = "mass_kg", allowed: tuple[float, float] = MASS_RANGE_KG) -> float:
    """`mass_kg` as a float, or one ConfigError naming `field` (not a number, NaN, ≤ 0, out of `allowed`)."""
    lo, hi = allowed
    try:
        value = float(mass_kg)
    except (TypeError, ValueError):
        raise ConfigError(f"{field}: {mass_kg!r} is not a number; allowed: {lo:g} .. {hi:g} kg") from None
    if isinstance(mass_kg, bool) or not (math.isfinite(value) and value > 0 and lo <= value <= hi):
        raise ConfigError(f"{field}: {mass_kg!r} is out of range; allowed: {lo:g} .. {hi:g} kg (finite, > 0)")
    return value


@dataclasses.dataclass(frozen=True)
class Scale:
    """The ratios of a scaled leg to the shipped one (module docstring)."""

    mass_kg: float

    @property
    def mass(self) -> float:  # μ
        return self.mass_kg / REFERENCE_MASS_KG

    @property
    def length(self) -> float:  # s
        return self.mass ** (1.0 / 3.0)

    @property
    def time(self) -> float:
        return math.sqrt(self.length)

    @property
    def inertia(self) -> float:
        return self.mass * self.length**2

    @property
    def stiffness(self) -> float:  # torque per radian: K_total, the torque limit, m g l
        return self.mass * self.length

    @property
    def damping(self) -> float:  # torque per radian per second, B ∝ √(K I)
        return self.mass * self.length**1.5


def _scale_solref(solref: np.ndarray, time: float) -> np.ndarray:
    """(timeconst, dampratio) with the time constant × `time`; MuJoCo's direct form (negative values) is refused."""
    if solref[0] < 0 or solref[1] < 0:
        raise ModelError("model: a solref in the direct form (negative stiffness, damping) cannot be scaled")
    return np.array([solref[0] * time, solref[1]])


def scaled_spec(mass_kg: float, source: str | Path | None = None) -> mujoco.MjSpec:
    """The MjSpec of `source` (default: the shipped leg.xml) scaled to `mass_kg` (rules: module docstring)."""
    k = Scale(check_mass(mass_kg))
    spec = mujoco.MjSpec.from_file(str(source or model_path(Leg.xml)))
    for body in spec.bodies:
        body.pos = body.pos * k.length
        if body.explicitinertial:
            body.mass = body.mass * k.mass
            body.ipos = body.ipos * k.length
            body.inertia = body.inertia * k.inertia
    for geom in spec.geoms:
        geom.pos = geom.pos * k.length
        geom.size = geom.size * k.length
        if not np.isnan(geom.fromto[0]):
            geom.fromto = geom.fromto * k.length
    for joint in spec.joints:
        hinge = joint.type == mujoco.mjtJoint.mjJNT_HINGE
        if joint.type not in (mujoco.mjtJoint.mjJNT_HINGE, mujoco.mjtJoint.mjJNT_SLIDE):
            raise ModelError(f"model: joint {joint.name!r} is neither a hinge nor a slide; the scaled leg has no rule "
                             "for it")
        # hinge: torque / (rad/s) and kg·m²; slide: force / (m/s) ∝ μ s^(-1/2) and kg
        joint.damping = joint.damping * (k.damping if hinge else k.mass / k.time)
        joint.armature = joint.armature * (k.inertia if hinge else k.mass)
        joint.frictionloss = joint.frictionloss * (k.stiffness if hinge else k.mass)
        joint.stiffness = joint.stiffness * (k.stiffness if hinge else k.mass / k.time**2)
        if not hinge:
            joint.range = joint.range * k.length
        joint.solref_limit = _scale_solref(joint.solref_limit, k.time)
        joint.solref_friction = _scale_solref(joint.solref_friction, k.time)
    for pair in spec.pairs:
        pair.solref = _scale_solref(pair.solref, k.time)
        pair.solreffriction = (_scale_solref(pair.solreffriction, k.time) if pair.solreffriction.any()
                               else pair.solreffriction)  # 0 0: the same as solref
        pair.solimp = pair.solimp * np.array([1.0, 1.0, k.length, 1.0, 1.0])  # the width is a distance
        pair.margin, pair.gap = pair.margin * k.length, pair.gap * k.length
        pair.friction = pair.friction * np.array([1.0, 1.0, k.length, k.length, k.length])  # torsion, rolling: m
    for eq in spec.equalities:
        if eq.type != mujoco.mjtEq.mjEQ_JOINT:
            raise ModelError(f"model: equality {eq.name!r} is not a joint coupling; the scaled leg has no rule for it")
        eq.solref = _scale_solref(eq.solref, k.time)  # hinge couplings: their polycoef are ratios of angles
    for light in spec.lights:
        light.pos = light.pos * k.length
    return spec


def scaled_xml(mass_kg: float, source: str | Path | None = None) -> str:
    """The MJCF text of the leg scaled to `mass_kg`, with a comment saying so."""
    mass = check_mass(mass_kg)
    k = Scale(mass)
    src = Path(source or model_path(Leg.xml))
    text = scaled_spec(mass, src).to_xml()
    head = (f"<!-- generated by mjxsweep.robots.scaled_leg from {src.name} (sha256 "
            f"{hashlib.sha256(src.read_bytes()).hexdigest()[:12]}): mass {mass:.6g} kg, mass ratio {k.mass:.6g}, "
            f"length ratio {k.length:.6g}, time ratio {k.time:.6g} -->\n")
    return head + text


def model_dir(directory: str | Path | None = None) -> Path:
    """Where generated MJCF files go: `directory`, else a folder in the system's temporary directory."""
    return Path(directory) if directory else Path(tempfile.gettempdir()) / SUBDIR


def write_scaled_model(mass_kg: float, directory: str | Path | None = None, source: str | Path | None = None) -> Path:
    """The scaled MJCF on disk, named by mass and content (so concurrent writers and reruns agree); written once,
    atomically."""
    text = scaled_xml(mass_kg, source)
    folder = model_dir(directory)
    path = folder / f"leg_{check_mass(mass_kg):.6g}kg_{hashlib.sha256(text.encode()).hexdigest()[:12]}.xml"
    if not (path.is_file() and path.read_text() == text):
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with tempfile.NamedTemporaryFile("w", dir=folder, delete=False, suffix=".tmp") as tmp:
                tmp.write(text)
            os.replace(tmp.name, path)
        except OSError as err:  # a file where the folder goes, no permission, a full disk
            raise ConfigError(f"model_dir: cannot write the scaled model into {folder}: {err.strerror or err}") from None
    return path


@dataclasses.dataclass(frozen=True)
class ScaledLeg(Leg):
    """The leg scaled to `mass_kg` (module docstring). `directory`: where its MJCF is written ("" = a temporary
    folder). Its `defaults` are the shipped leg's config scaled by the same rules, with `model` the generated file."""

    mass_kg: float = REFERENCE_MASS_KG
    directory: str = ""

    def __post_init__(self):
        object.__setattr__(self, "mass_kg", check_mass(self.mass_kg))

    @property
    def scale(self) -> Scale:
        return Scale(self.mass_kg)

    def mjcf_path(self, path: str | Path | None = None) -> Path:
        return Path(path) if path else write_scaled_model(self.mass_kg, self.directory or None)

    @property
    def defaults(self) -> dict[str, Any]:  # type: ignore[override]  (a property where Robot has a ClassVar)
        base = make_config(Leg.defaults)
        k = self.scale
        out: dict[str, Any] = {"model": str(self.mjcf_path())}
        out |= {f: getattr(base, f) * k.length for f in LENGTH_FIELDS}
        out |= {f: [v * k.length for v in getattr(base, f)] for f in LENGTH_AXES}
        out |= {f: getattr(base, f) * k.time for f in TIME_FIELDS}
        out |= {f: getattr(base, f) * k.stiffness for f in STIFFNESS_FIELDS}
        out |= {f: [v * k.stiffness for v in getattr(base, f)] for f in STIFFNESS_AXES}
        return out


def scaled_leg(mass_kg: float, directory: str | Path | None = None) -> ScaledLeg:
    """The leg scaled to `mass_kg` (kg); `robot_config(overrides, scaled_leg(2.0))` gives its validated config."""
    return ScaledLeg(mass_kg=mass_kg, directory=str(directory or ""))
