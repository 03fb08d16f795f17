"""Can two of the paper's quadruped outcomes hold together? Landing along the path from one case to another.

Case 7 is case 6 made harder on every delay axis: 35 ms against 27 ms at the same 100 Hz, λ 0.59 against 0.67 (a
larger delayed stiffness (1 − λ)K: 1.165 against 0.828 Nm/rad) and a drop from 1.2 m. The paper reports that case
6 fails and case 7 lands. `path_consistency` tests that as a computation. For every model of a family it drops the
robot at n points of the straight path p(s) = case A + s·(case B − case A), s ∈ [0, 1], in delay, λ and K_total,
at every drop height given (case A's unstated height is one of them). The family is:
- the options, MJCF variants and criteria of an identification file;
- the motor window `duty` (the activation window, which the paper does not state);
- the spring's rest angle q_d (`knee_rest_deg`) and the torque limit;
- whether the paper's drop heights are the base's or the feet's (`references`: "feet" adds the standing leg's
  height to every drop height);
- optionally a deflection failure rule (a peak knee flexion or a lowest base height), applied to the stored
  metrics.

From that it counts:
- the paths that are monotone at a height: landing never turns from failure to success as the delay and the
  delayed gain grow;
- the models that land case B as stated (s = 1 at its own height) and fail case A: at case A's case-file height,
  and at any height given. The duty is either shared by both cases (the model's), or free per case (any duty lands
  B, any fails A). If no model does this, "A fails, B lands" cannot hold in that family.

`candidate_cases` then runs every case of the case file under chosen models, each unstated case at every height,
for the best agreement with the paper. Every row is one drop through the engine API (`run`), on any backend.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from typing import Any

import numpy as np

from ..core.config import MODEL_AXES, ConfigError
from ..core.grid import points
from ..engine import run, select
from ..robots import get_robot, robot_config
from .cases import QuadCase
from .identify import UNSTATED_DROP_CASES, IdentSpec, quad_config

REFERENCES = ("base", "feet")
BATCH_AXES = ("model", "criterion", "knee_rest_deg", "torque_limit_nm", "reference")  # one engine batch each
KEPT = {"viable": bool, "settling_time_s": np.float32, "peak_knee_deg": np.float32, "min_height_m": np.float32}


@dataclasses.dataclass(frozen=True)
class PathSpec:
    ident: IdentSpec  # the model family's options, MJCF variants, criteria and case file
    from_case: int = 6
    to_case: int = 7
    n_points: int = 5
    heights_m: tuple[float, ...] = (1.0, 1.2)  # as the paper would state them (at the base or the feet)
    duties: tuple[float, ...] = (1.0,)
    knee_rest_deg: tuple[float, ...] = ()  # () = the case file's
    torque_limit_nm: tuple[float, ...] = ()  # () = the case file's
    references: tuple[str, ...] = ("base",)

    def case(self, number: int) -> QuadCase:
        found = [c for c in self.ident.cases.cases if c.case == number]
        if not found:
            raise ConfigError(f"case: {number} is not a case of {self.ident.cases.path or 'the case file'}; allowed: "
                              f"{', '.join(str(c.case) for c in self.ident.cases.cases)}")
        return found[0]

    @property
    def rests(self) -> tuple[float, ...]:
        return self.knee_rest_deg or (self.ident.cases.config.knee_rest_deg,)

    @property
    def limits(self) -> tuple[float, ...]:
        return self.torque_limit_nm or (self.ident.cases.config.torque_limit_nm,)

    @property
    def s(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, self.n_points)

    @property
    def axes(self) -> dict[str, tuple]:
        """Every axis of the result, in order: the batch axes, the options, duty, height, s."""
        return {"model": self.ident.models, "criterion": self.ident.criteria, "knee_rest_deg": self.rests,
                "torque_limit_nm": self.limits, "reference": self.references,
                **{k: self.ident.options[k] for k in MODEL_AXES}, "duty": self.duties, "height_m": self.heights_m,
                "s": tuple(self.s)}

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(v) for v in self.axes.values())


def check_path(spec: PathSpec) -> PathSpec:
    """Validate the path's own values (the family is validated by identify.load_spec), before anything runs."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    if a.case == b.case:
        raise ConfigError(f"to_case: {b.case} must differ from from_case")
    if not isinstance(spec.n_points, int) or not 2 <= spec.n_points <= 101:
        raise ConfigError(f"points: {spec.n_points!r} is out of range; allowed: 2 .. 101")
    if not spec.heights_m or not spec.duties or not spec.references:
        raise ConfigError("heights: give at least one drop height, one duty and one reference")
    for d in spec.duties:
        if not (math.isfinite(d) and 0.0 < d <= 1.0):
            raise ConfigError(f"duty: {d!r} is out of range; allowed: 0 < duty <= 1")
    for r in spec.references:
        if r not in REFERENCES:
            raise ConfigError(f"reference: {r!r} is not one of {', '.join(REFERENCES)}")
    if b.drop_height_m not in spec.heights_m:
        raise ConfigError(f"heights: {list(spec.heights_m)} must include case {b.case}'s drop height "
                          f"{b.drop_height_m:g} m")
    for key in itertools.product(*(range(n) for n in spec.shape[:len(BATCH_AXES)])):
        points(batch_config(spec, key), **_columns(spec, key, limit=2))  # the engine's own range checks
    return spec


def batch_config(spec: PathSpec, key: tuple[int, ...]):
    """The config of one batch (indices of BATCH_AXES): model file, criterion, q_d and torque limit."""
    m, c, q, t, _ = key
    cfg = quad_config(spec.ident, spec.ident.models[m], spec.ident.criteria[c])
    return robot_config({**cfg.to_dict(), "knee_rest_deg": spec.rests[q], "torque_limit_nm": spec.limits[t]}, cfg.robot)


def base_height(spec: PathSpec, key: tuple[int, ...], stated: np.ndarray) -> np.ndarray:
    """The base's drop height for heights `stated` at the batch's reference (feet: plus the standing leg)."""
    if spec.references[key[-1]] == "base":
        return np.asarray(stated, float)
    robot = get_robot(spec.ident.cases.config.robot)
    layout = robot.layout(robot.load(spec.ident.models[key[0]] or None))
    return np.asarray(stated, float) + layout.standing_height(math.radians(spec.rests[key[2]]))


def _columns(spec: PathSpec, key: tuple[int, ...], limit: int | None = None) -> dict[str, np.ndarray]:
    """Per-row inputs of one batch, C order over (*MODEL_AXES, duty, height, s); `limit` rows only."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    axes = [spec.ident.options[k] for k in MODEL_AXES] + [spec.duties, spec.heights_m, tuple(spec.s)]
    combos = np.array(list(itertools.islice(itertools.product(*axes), limit)), float).reshape(-1, len(axes))
    s = combos[:, -1]
    along = lambda name: getattr(a, name) + s * (getattr(b, name) - getattr(a, name))
    cols = {k: combos[:, i] for i, k in enumerate(MODEL_AXES)}
    return cols | {"duty": combos[:, -3], "drop_height_m": base_height(spec, key, combos[:, -2]), "lam": along("lam"),
                   "delay_ms": along("delay_ms"), "freq_hz": along("freq_hz"), "k_total": along("k_total")}


def path_consistency(spec: PathSpec, *, device: str | None = None, backend: str | None = "auto",
                     progress: bool = True) -> dict[str, Any]:
    """Simulate the path under every model of the family; the metrics (`KEPT`) in `spec.shape` and the counts."""
    check_path(spec)
    machine = select(device, backend)
    out = {k: np.zeros(spec.shape, t) for k, t in KEPT.items()}
    t0, run_s = time.perf_counter(), 0.0
    nb = len(BATCH_AXES)
    for key in itertools.product(*(range(n) for n in spec.shape[:nb])):
        cfg = batch_config(spec, key)
        res = run(cfg, machine=machine, grid=points(cfg, **_columns(spec, key)), dedupe=False, progress=progress)
        for k, t in KEPT.items():
            out[k][key] = np.asarray(res.metrics[k]).astype(t).reshape(spec.shape[nb:])
        run_s += res.timings.get("run_s", 0.0)
    return summarize_path(spec, out["viable"]) | out | {
        "simulator": machine.simulator, "device": machine.description, "n_drops": int(out["viable"].size),
        "timings": {"run_s": run_s, "wall_s": time.perf_counter() - t0}}


def deflection_rule(metrics: dict[str, np.ndarray], max_peak_knee_deg: float = math.inf,
                    min_base_height_m: float = -math.inf) -> np.ndarray:
    """viable, with a landing that flexes a knee beyond `max_peak_knee_deg` or lowers the base below
    `min_base_height_m` at any time counted as a failure ("too much initial deflection")."""
    return (np.asarray(metrics["viable"], bool) & (np.asarray(metrics["peak_knee_deg"]) <= max_peak_knee_deg)
            & (np.asarray(metrics["min_height_m"]) >= min_base_height_m))


def summarize_path(spec: PathSpec, viable: np.ndarray) -> dict[str, Any]:
    """Counts over the models (every index but height and s; duty shared, or free per case) from `viable`."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    heights = list(spec.heights_m)
    monotone = np.all(np.diff(viable.astype(np.int8), axis=-1) <= 0, axis=-1)  # (models..., height)
    lands_b = viable[..., heights.index(b.drop_height_m), -1]  # (..., duty)
    fails_a_any = ~viable[..., :, 0].all(axis=-1)
    out = {"n_models": int(lands_b.size), "n_paths": int(monotone.size), "n_monotone": int(monotone.sum()),
           "monotone_by_height": {h: int(monotone[..., k].sum()) for k, h in enumerate(heights)},
           "n_land_b": int(lands_b.sum()), "n_fail_a_any": int(fails_a_any.sum()),
           "n_b_without_a_any": int((lands_b & fails_a_any).sum()), "from_case": a.case, "to_case": b.case,
           "from_height_m": a.drop_height_m, "to_height_m": b.drop_height_m,
           # the duty free per case: some duty lands B, some duty (at some height) fails A
           "n_models_free_duty": int(lands_b[..., 0].size),
           "n_b_without_a_free_duty": int((lands_b.any(axis=-1) & fails_a_any.any(axis=-1)).sum())}
    if a.drop_height_m in heights:
        fails_a_stated = ~viable[..., heights.index(a.drop_height_m), 0]
        out["n_fail_a_stated"] = int(fails_a_stated.sum())
        out["n_b_without_a_stated"] = int((lands_b & fails_a_stated).sum())
    out["counterexamples"] = [tuple(int(x) for x in idx) for idx in np.argwhere(lands_b & fails_a_any)]
    return out


def describe_model(spec: PathSpec, idx: tuple[int, ...]) -> str:
    """One model of the family (an index of `shape[:-2]`) in words."""
    values = [v[i] for v, i in zip(spec.axes.values(), idx)]
    values[0] = values[0].rsplit("/", 1)[-1] or "the case file's MJCF"
    return ", ".join(f"{n} {v:g}" if isinstance(v, float) else f"{n} {v}" for n, v in zip(spec.axes, values))


def format_path(spec: PathSpec, r: dict[str, Any], rules: dict[str, dict[str, Any]] | None = None) -> str:
    a, b = r["from_case"], r["to_case"]
    ax = spec.axes
    lines = [f"path        case {a} -> case {b} in {spec.n_points} points (delay, lambda, K_total), heights "
             f"{', '.join(f'{h:g}' for h in spec.heights_m)} m at the {' or '.join(spec.references)}, duty "
             f"{', '.join(f'{d:g}' for d in spec.duties)}, q_d {', '.join(f'{q:g}' for q in ax['knee_rest_deg'])} deg, "
             f"torque limit {', '.join(f'{t:g}' for t in ax['torque_limit_nm'])} Nm; {r['n_drops']} drops on "
             f"{r['simulator']}, {r['device']} (run {r['timings']['run_s']:.1f} s)",
             f"models      {r['n_models']} (MJCF variants x criteria x q_d x torque limit x reference x options x duty)",
             f"monotone    {r['n_monotone']} of {r['n_paths']} paths (model x height) never turn from failure to "
             "landing as the delay and the delayed gain grow (" + ", ".join(
                 f"{float(h):g} m: {n}" for h, n in r["monotone_by_height"].items()) + ")",
             f"case {b}      lands (as stated, {r['to_height_m']:g} m) under {r['n_land_b']} of {r['n_models']} models"]
    if "n_b_without_a_stated" in r:
        lines.append(f"case {a}      fails at its case-file height {r['from_height_m']:g} m under {r['n_fail_a_stated']}; "
                     f"case {b} lands while case {a} fails there under {r['n_b_without_a_stated']}")
    lines.append(f"            case {a} fails at some height of the path under {r['n_fail_a_any']}; case {b} lands while "
                 f"case {a} fails at some height under {r['n_b_without_a_any']}; with the duty free per case under "
                 f"{r['n_b_without_a_free_duty']} of {r['n_models_free_duty']}")
    for name, rr in (rules or {}).items():
        lines.append(f"rule        {name}: case {b} lands while case {a} fails at some height under "
                     f"{rr['n_b_without_a_any']} of {rr['n_models']} (duty free per case: "
                     f"{rr['n_b_without_a_free_duty']})")
    if r["n_b_without_a_any"] == 0:
        lines.append(f"result      with one duty for both cases, every model of this family that lands case {b} also "
                     f"lands case {a} at every height given: the paper's \"{a} fails, {b} lands\" does not hold in it")
        lines.append(f"            with a duty of its own per case it holds under {r['n_b_without_a_free_duty']} of "
                     f"{r['n_models_free_duty']} models" if r["n_b_without_a_free_duty"] else
                     "            nor with a duty of its own per case")
    else:
        lines.append(f"result      {r['n_b_without_a_any']} models land case {b} and fail case {a}; the first:")
        lines += [f"            {describe_model(spec, idx)}" for idx in r["counterexamples"][:5]]
    return "\n".join(lines)


def candidate_cases(spec: PathSpec, models: list[tuple[int, ...]], *, device: str | None = None,
                    backend: str | None = "auto", progress: bool = True) -> dict[str, Any]:
    """Every case of the case file under each of `models` (indices of `shape[:-2]`), the unstated cases
    (identify.UNSTATED_DROP_CASES) at every height of the path: verdicts (model, case, height) and the best agreement
    with the paper when each unstated case may have its own height (`n_agree_free`) or when they share one
    (`n_agree_shared`)."""
    cases, heights = spec.ident.cases.cases, list(spec.heights_m)
    machine = select(device, backend)
    viable = np.zeros((len(models), len(cases), len(heights)), bool)
    nb, no = len(BATCH_AXES), len(MODEL_AXES)
    by_batch: dict[tuple[int, ...], list[int]] = {}
    for n, idx in enumerate(models):
        by_batch.setdefault(tuple(idx[:nb]), []).append(n)
    for key, rows in by_batch.items():
        cfg = batch_config(spec, key)
        cols: dict[str, list[float]] = {k: [] for k in (*MODEL_AXES, "lam", "delay_ms", "freq_hz", "k_total", "duty",
                                                        "drop_height_m")}
        for n in rows:
            idx = models[n]
            for c in cases:
                for h in heights:
                    for k, name in enumerate(MODEL_AXES):
                        cols[name].append(spec.ident.options[name][idx[nb + k]])
                    for name in ("lam", "delay_ms", "freq_hz", "k_total"):
                        cols[name].append(getattr(c, name))
                    cols["duty"].append(spec.duties[idx[nb + no]])
                    cols["drop_height_m"].append(h if c.case in UNSTATED_DROP_CASES else c.drop_height_m)
        cols["drop_height_m"] = list(base_height(spec, key, np.array(cols["drop_height_m"])))
        res = run(cfg, machine=machine, grid=points(cfg, **{k: np.array(v) for k, v in cols.items()}), dedupe=True,
                  progress=progress)
        viable[rows] = np.asarray(res.metrics["viable"], bool).reshape(len(rows), len(cases), len(heights))
    paper = np.array([-1 if c.paper_success is None else int(c.paper_success) for c in cases])
    agree = (viable == paper[None, :, None].astype(bool)) & (paper[None, :, None] >= 0)
    free = np.array([c.case in UNSTATED_DROP_CASES for c in cases])
    n_free = agree[:, ~free, 0].sum(axis=1) + agree[:, free, :].any(axis=2).sum(axis=1)
    n_shared = agree[:, ~free, 0].sum(axis=1) + agree[:, free, :].sum(axis=1).max(axis=1)
    return {"viable": viable, "agree": agree, "n_agree_free": n_free, "n_agree_shared": n_shared,
            "n_reported": int((paper >= 0).sum()), "simulator": machine.simulator}
