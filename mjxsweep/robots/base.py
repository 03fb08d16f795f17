"""What a robot is to mjxsweep: an MJCF file, its static layout, and a few pure functions.

Everything here runs on the host before any tracing (names become static integer indices), except `signals`
and `failures`, which the rollout traces: they take arrays and return arrays. A robot subclasses `Robot`,
overrides what differs, and is listed in `mjxsweep.robots.ROBOTS`; the rollout, the sweep engine, storage and
the CLI stay as they are.
"""

from __future__ import annotations

import dataclasses
from importlib import resources
from pathlib import Path
from typing import Any, ClassVar, NamedTuple

import jax
import mujoco
import numpy as np

from ..core.config import MjxsweepError, SweepConfig, Threshold


class ModelError(MjxsweepError, ValueError):
    """A model file is missing, malformed, or lacks a joint or geom the robot needs."""


def model_path(name: str) -> Path:
    """Path of a model shipped in the package (works after a non-editable install)."""
    return Path(str(resources.files("mjxsweep.models") / name))


def load_mjcf(path: str | Path, *, timestep_s: float | None = None) -> mujoco.MjModel:
    """Compile an MJCF file; optionally override the physics step (s)."""
    path = Path(path)
    if not path.is_file():
        raise ModelError(f"model: file {str(path)!r} does not exist")
    try:
        mj_model = mujoco.MjModel.from_xml_path(str(path))
    except ValueError as err:  # MuJoCo reports XML and compile errors as ValueError
        raise ModelError(f"model: {path} could not be compiled: {err}") from None
    if timestep_s is not None:
        mj_model.opt.timestep = timestep_s
    return mj_model


@dataclasses.dataclass(frozen=True)
class Layout:
    """Static indices and geometry of a robot (ints, floats and tuples only: it sits in a static spec).

    The height signal is one slide coordinate: a rail (the leg) or the base's z (a free joint). Every knee is
    the hybrid joint; each hip follows its knee through an equality hip = −knee/2 in the MJCF.
    """

    height_qpos: int
    height_dof: int
    knee_qpos: tuple[int, ...]  # (K,)
    knee_dof: tuple[int, ...]  # (K,)
    hip_qpos: tuple[int, ...]  # (K,)
    hip_dof: tuple[int, ...]  # (K,)
    knee_range_rad: tuple[float, float]
    segment_length_m: float
    foot_radius_m: float
    contact_geoms: tuple[str, ...]  # geoms with a contact pair to the floor (the MuJoCo C backend's force sensors)
    floor_pairs: tuple[int, ...] = ()  # contact pairs with the floor (a plane): the floor_* model options set them
    hip_equalities: tuple[int, ...] = ()  # the equalities hip = −knee/2 (off when a hip servo holds the hips)

    @property
    def n_knees(self) -> int:
        return len(self.knee_qpos)

    @property
    def leg_length_m(self) -> float:
        """Hip-to-foot-centre distance of the straight leg (m)."""
        return 2.0 * self.segment_length_m

    def max_stiffness(self, mj_model: mujoco.MjModel, knee_rad: float) -> float:
        """The largest K_total (Nm/rad) whose knee spring the physics step integrates stably in free flight.

        The spring and the motor are explicit forces (`qfrc_applied`): semi-implicit Euler is stable only while
        ω·dt < 2, with ω² = K / I and I the knee's effective inertia, here the smallest over the knees of the robot
        with its hips following hip = −knee/2 (1 / (Tᵀ M T)⁻¹_kk in the independent coordinates). Returned with a
        margin of two, ω·dt ≤ √2: the soft hip equality made the leg's airborne knee unstable from about
        1300 Nm/rad at 1 ms where ω·dt = 2 gives 1665 (docs/physics.md)."""
        data = mujoco.MjData(mj_model)
        data.qpos[list(self.knee_qpos)] = knee_rad
        data.qpos[list(self.hip_qpos)] = -0.5 * knee_rad
        mujoco.mj_forward(mj_model, data)
        nv = mj_model.nv
        full = np.zeros((nv, nv))
        mujoco.mj_fullM(mj_model, data, full)
        keep = [i for i in range(nv) if i not in self.hip_dof]
        coupling = np.zeros((nv, len(keep)))
        coupling[keep, range(len(keep))] = 1.0
        for hip, knee in zip(self.hip_dof, self.knee_dof):
            coupling[hip, keep.index(knee)] = -0.5
        inverse = np.linalg.inv(coupling.T @ full @ coupling)
        compliance = max(inverse[keep.index(k), keep.index(k)] for k in self.knee_dof)
        return 2.0 / (compliance * mj_model.opt.timestep ** 2)

    def standing_height(self, knee_rad: float) -> float:
        """Height signal (m) at which a foot under its hip, knee at `knee_rad`, just touches the floor."""
        return self.leg_length_m * np.cos(0.5 * knee_rad) + self.foot_radius_m


class Tracked(NamedTuple):
    """An extra metric: a running reduction of one of the robot's signals, on the device."""

    metric: str  # name in the results
    signal: str  # key of Robot.signals
    reduce: str  # "max", "min" or "max_abs"
    window: str  # "run" (from release on) or "final" (the final window only)
    units: str
    description: str


class Failure(NamedTuple):
    """An extra failure rule: a boolean metric and the status it gives (metrics.Status)."""

    metric: str
    status: int
    description: str


@dataclasses.dataclass(frozen=True)
class Robot:
    """The interface: class attributes are data, methods are the few functions that differ between robots."""

    name: ClassVar[str]
    xml: ClassVar[str]  # shipped MJCF in mjxsweep/models (a config's `model` path overrides it)
    defaults: ClassVar[dict[str, Any]] = {}  # SweepConfig values that differ from the leg's (the paper's)
    tracked: ClassVar[tuple[Tracked, ...]] = ()
    failure_rules: ClassVar[tuple[Failure, ...]] = ()
    thresholds: ClassVar[dict[str, Threshold]] = {}  # the robot's own verdict limits that `failures` reads
    working_set_bytes: ClassVar[int] = 12 * 1024  # XLA memory per configuration besides the height trajectory
    cpu_chunk: ClassVar[int] = 8192  # largest chunk on a CPU
    gpu_chunk: ClassVar[int] = 65_536  # largest chunk on a GPU (device memory may cap it lower)

    def mjcf_path(self, path: str | Path | None = None) -> Path:
        """`path`, else the robot's MJCF: `xml` in mjxsweep/models, or `xml` itself when it is an absolute path."""
        return Path(path) if path else (Path(self.xml) if Path(self.xml).is_absolute() else model_path(self.xml))

    def load(self, path: str | Path | None = None, *, timestep_s: float | None = None) -> mujoco.MjModel:
        return load_mjcf(self.mjcf_path(path), timestep_s=timestep_s)

    def layout(self, mj_model: mujoco.MjModel) -> Layout:
        raise NotImplementedError

    def release_qpos(self, mj_model: mujoco.MjModel, layout: Layout, height_m: float, knee_rad: float) -> np.ndarray:
        """qpos at release: the height signal at `height_m`, every knee at `knee_rad`, every hip at −knee/2."""
        qpos = mj_model.qpos0.copy()
        qpos[layout.height_qpos] = height_m
        qpos[list(layout.knee_qpos)] = knee_rad
        qpos[list(layout.hip_qpos)] = -0.5 * knee_rad
        return qpos

    def signals(self, layout: Layout, qpos: jax.Array) -> dict[str, jax.Array]:
        """Scalar signals of one state (traced) that `tracked` reduces; none for a robot without extras."""
        return {}

    def failures(self, layout: Layout, metrics: dict[str, jax.Array], thresholds: dict[str, jax.Array]
                 ) -> dict[str, jax.Array]:
        """Boolean metrics named in `failure_rules`, from the run's metrics and the `thresholds` (traced)."""
        return {}

    def margins(self, layout: Layout, metrics: dict[str, np.ndarray], config: SweepConfig) -> dict[str, np.ndarray]:
        """How far each verdict rule passes (> 0) or fails (< 0), on the host: {`margin_*`: array}. The leg's two
        rules: settled before the limit, and high enough at the end."""
        return {"margin_settling_s": config.max_settling_s - np.asarray(metrics["settling_time_s"], np.float64),
                "margin_final_height_m": np.asarray(metrics["final_height_m"], np.float64) - config.min_final_height_m}

    MARGIN_UNITS: ClassVar[dict[str, tuple[str, str]]] = {
        "margin_settling_s": ("s", "max_settling_s minus the settling time (> 0: settled in time; -inf: never)"),
        "margin_final_height_m": ("m", "final height minus min_final_height_m (> 0: high enough)")}

    def threshold_values(self, config: SweepConfig) -> dict[str, float]:
        """The config's value of each of the robot's thresholds (its default where the config has none)."""
        given = config.thresholds
        return {k: float(given.get(k, t.default)) for k, t in self.thresholds.items()}


# --------------------------------------------------------------------------------------------- host helpers


def find(mj_model: mujoco.MjModel, kind: mujoco.mjtObj, name: str, needs: str) -> int:
    """Id of a named object; a ModelError saying what the robot needs when it is missing."""
    i = mujoco.mj_name2id(mj_model, kind, name)
    if i < 0:
        raise ModelError(f"model: {kind.name[6:].lower()} {name!r} is missing ({needs})")
    return i


def knee_chain(mj_model: mujoco.MjModel, hips: list[int], knees: list[int], feet: list[int]) -> dict[str, Any]:
    """Layout fields of K hip-knee-foot chains: qpos/dof addresses, the shared knee range, equal segments."""
    ranges = {tuple(float(x) for x in mj_model.jnt_range[k]) for k in knees}
    if len(ranges) != 1 or not all(mj_model.jnt_limited[k] for k in knees):
        raise ModelError("model: the knees must share one limited range")
    thigh = [float(np.linalg.norm(mj_model.body_pos[mj_model.jnt_bodyid[k]][[0, 2]])) for k in knees]
    shank = [float(np.linalg.norm(mj_model.body_pos[mj_model.geom_bodyid[f]][[0, 2]])
                   + np.linalg.norm(mj_model.geom_pos[f][[0, 2]])) for f in feet]
    if not np.allclose(thigh + shank, thigh[0], rtol=1e-6):
        raise ModelError(f"model: segments differ (thighs {thigh} m, shanks {shank} m); the foot-under-hip rule "
                         "needs equal segments")
    floor_pairs = {mj_model.pair_geom1[p] for p in range(mj_model.npair)} | {mj_model.pair_geom2[p]
                                                                             for p in range(mj_model.npair)}
    plane = lambda g: mj_model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE
    hip_eqs = tuple(e for e in range(mj_model.neq) if mj_model.eq_type[e] == mujoco.mjtEq.mjEQ_JOINT
                    and mj_model.eq_obj1id[e] in hips)
    return dict(knee_qpos=tuple(int(mj_model.jnt_qposadr[j]) for j in knees),
                knee_dof=tuple(int(mj_model.jnt_dofadr[j]) for j in knees),
                hip_qpos=tuple(int(mj_model.jnt_qposadr[j]) for j in hips),
                hip_dof=tuple(int(mj_model.jnt_dofadr[j]) for j in hips),
                knee_range_rad=ranges.pop(), segment_length_m=thigh[0],
                foot_radius_m=float(mj_model.geom_size[feet[0], 0]),
                contact_geoms=tuple(mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_GEOM, int(g))
                                    for g in sorted(floor_pairs) if not plane(g)),
                floor_pairs=tuple(p for p in range(mj_model.npair)
                                  if plane(mj_model.pair_geom1[p]) or plane(mj_model.pair_geom2[p])),
                hip_equalities=hip_eqs)
