"""Can two of the paper's quadruped outcomes hold together? Landing along the path from one case to another.

Case 7 is case 6 made harder on every delay axis: 35 ms against 27 ms at the same 100 Hz, λ 0.59 against 0.67 (a
larger delayed stiffness (1 − λ)K: 1.165 against 0.828 Nm/rad) and a drop from 1.2 m. The paper reports that case
6 fails and case 7 lands. `path_consistency` tests that as a computation: for every model of a family (the
options, MJCF variants and criteria of an identification file, times the motor window `duty`, which the paper does
not state and both cases share), it drops the robot at n points of the straight path p(s) = case A + s·(case B −
case A), s ∈ [0, 1], in delay, λ and K_total, at every drop height given (case A's unstated height is one of
them). From that it counts:

- the models for which landing is monotone along the path at a height (it never turns from failure to landing
  as the delay and the delayed gain grow);
- the models that land case B as stated (s = 1 at its own height) and fail case A, at case A's height in the case
  file and at any of the heights given. If there is none, "A fails, B lands" cannot hold in that family.

Every row is one drop through the engine API (`run`), on any backend.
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
from .cases import QuadCase
from .identify import IdentSpec, quad_config


@dataclasses.dataclass(frozen=True)
class PathSpec:
    ident: IdentSpec  # the model family: options, MJCF variants, criteria, the case file
    from_case: int = 6
    to_case: int = 7
    n_points: int = 5
    heights_m: tuple[float, ...] = (1.0, 1.2)
    duties: tuple[float, ...] = (1.0,)

    def case(self, number: int) -> QuadCase:
        found = [c for c in self.ident.cases.cases if c.case == number]
        if not found:
            raise ConfigError(f"case: {number} is not a case of {self.ident.cases.path or 'the case file'}; allowed: "
                              f"{', '.join(str(c.case) for c in self.ident.cases.cases)}")
        return found[0]

    @property
    def s(self) -> np.ndarray:
        return np.linspace(0.0, 1.0, self.n_points)

    @property
    def shape(self) -> tuple[int, ...]:
        """(model, criterion, *MODEL_AXES, duty, height, s)."""
        return (len(self.ident.models), len(self.ident.criteria), *(len(self.ident.options[k]) for k in MODEL_AXES),
                len(self.duties), len(self.heights_m), self.n_points)


def check_path(spec: PathSpec) -> PathSpec:
    """Validate the path's own values (the family is validated by identify.load_spec), before anything runs."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    if a.case == b.case:
        raise ConfigError(f"to_case: {b.case} must differ from from_case")
    if not isinstance(spec.n_points, int) or not 2 <= spec.n_points <= 101:
        raise ConfigError(f"points: {spec.n_points!r} is out of range; allowed: 2 .. 101")
    if not spec.heights_m or not spec.duties:
        raise ConfigError("heights: give at least one drop height and one duty")
    for d in spec.duties:
        if not (math.isfinite(d) and 0.0 < d <= 1.0):
            raise ConfigError(f"duty: {d!r} is out of range; allowed: 0 < duty <= 1")
    if b.drop_height_m not in spec.heights_m:
        raise ConfigError(f"heights: {list(spec.heights_m)} must include case {b.case}'s drop height "
                          f"{b.drop_height_m:g} m")
    for model in spec.ident.models:  # the engine's own range checks (feet above the floor, stiffness)
        for crit in spec.ident.criteria:
            cfg = quad_config(spec.ident, model, crit)
            points(cfg, **_columns(spec, 2))
    return spec


def _columns(spec: PathSpec, limit: int | None = None) -> dict[str, np.ndarray]:
    """Per-row inputs of one model file's batch, C order over (*MODEL_AXES, duty, height, s); `limit` rows only."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    axes = [spec.ident.options[k] for k in MODEL_AXES] + [spec.duties, spec.heights_m, tuple(spec.s)]
    rows = itertools.islice(itertools.product(*axes), limit)
    combos = np.array(list(rows), float).reshape(-1, len(axes))
    s = combos[:, -1]
    along = lambda name: getattr(a, name) + s * (getattr(b, name) - getattr(a, name))
    cols = {k: combos[:, i] for i, k in enumerate(MODEL_AXES)}
    return cols | {"duty": combos[:, -3], "drop_height_m": combos[:, -2], "lam": along("lam"),
                   "delay_ms": along("delay_ms"), "freq_hz": along("freq_hz"), "k_total": along("k_total")}


def path_consistency(spec: PathSpec, *, device: str | None = None, backend: str | None = "auto",
                     progress: bool = True) -> dict[str, Any]:
    """Simulate the path under every model of the family and count monotone paths and counterexamples."""
    check_path(spec)
    machine = select(device, backend)
    cols = _columns(spec)
    viable = np.zeros(spec.shape, bool)
    settling = np.zeros(spec.shape, np.float32)
    t0, run_s = time.perf_counter(), 0.0
    for i, model in enumerate(spec.ident.models):
        for j, crit in enumerate(spec.ident.criteria):
            cfg = quad_config(spec.ident, model, crit)
            res = run(cfg, machine=machine, grid=points(cfg, **cols), dedupe=False, progress=progress)
            viable[i, j] = np.asarray(res.metrics["viable"], bool).reshape(spec.shape[2:])
            settling[i, j] = np.asarray(res.metrics["settling_time_s"], np.float32).reshape(spec.shape[2:])
            run_s += res.timings.get("run_s", 0.0)
    return summarize_path(spec, viable) | {"viable": viable, "settling_time_s": settling, "simulator": machine.simulator,
                                           "device": machine.description, "n_drops": int(viable.size),
                                           "timings": {"run_s": run_s, "wall_s": time.perf_counter() - t0}}


def summarize_path(spec: PathSpec, viable: np.ndarray) -> dict[str, Any]:
    """Counts over the models (every index but height and s) from `viable` of shape `spec.shape`."""
    a, b = spec.case(spec.from_case), spec.case(spec.to_case)
    heights = list(spec.heights_m)
    # monotone at a height: once a drop fails along s, every later (harder) point fails too
    monotone = np.all(np.diff(viable.astype(np.int8), axis=-1) <= 0, axis=-1)  # (models..., height)
    lands_b = viable[..., heights.index(b.drop_height_m), -1]
    fails_a_stated = ~viable[..., heights.index(a.drop_height_m), 0] if a.drop_height_m in heights else None
    fails_a_any = ~viable[..., :, 0].all(axis=-1)
    out = {"n_models": int(lands_b.size), "n_paths": int(monotone.size), "n_monotone": int(monotone.sum()),
           "monotone_by_height": {h: int(monotone[..., k].sum()) for k, h in enumerate(heights)},
           "n_land_b": int(lands_b.sum()), "n_fail_a_any": int(fails_a_any.sum()),
           "n_b_without_a_any": int((lands_b & fails_a_any).sum()), "from_case": a.case, "to_case": b.case,
           "from_height_m": a.drop_height_m, "to_height_m": b.drop_height_m}
    if fails_a_stated is not None:
        out["n_fail_a_stated"] = int(fails_a_stated.sum())
        out["n_b_without_a_stated"] = int((lands_b & fails_a_stated).sum())
    out["counterexamples"] = [tuple(int(x) for x in idx) for idx in np.argwhere(lands_b & fails_a_any)[:20]]
    return out


def describe_model(spec: PathSpec, idx: tuple[int, ...]) -> str:
    """One model of the family (an index of `shape[:-2]`) in words."""
    names = ["model", "criterion", *MODEL_AXES, "duty"]
    values = [spec.ident.models[idx[0]] or "the case file's MJCF", spec.ident.criteria[idx[1]],
              *(spec.ident.options[k][idx[2 + n]] for n, k in enumerate(MODEL_AXES)), spec.duties[idx[-1]]]
    return ", ".join(f"{n} {v:g}" if isinstance(v, float) else f"{n} {v}" for n, v in zip(names, values))


def format_path(spec: PathSpec, r: dict[str, Any]) -> str:
    a, b = r["from_case"], r["to_case"]
    lines = [f"path        case {a} -> case {b} in {spec.n_points} points (delay, lambda, K_total), heights "
             f"{', '.join(f'{h:g}' for h in spec.heights_m)} m, duty {', '.join(f'{d:g}' for d in spec.duties)}; "
             f"{r['n_drops']} drops on {r['simulator']}, {r['device']} (run {r['timings']['run_s']:.1f} s)",
             f"models      {r['n_models']} (MJCF variants x criteria x options x duty)",
             f"monotone    {r['n_monotone']} of {r['n_paths']} paths (model x height) never turn from failure to "
             "landing as the delay and the delayed gain grow (" + ", ".join(
                 f"{h:g} m: {n}" for h, n in r["monotone_by_height"].items()) + ")",
             f"case {b}      lands (as stated, {r['to_height_m']:g} m) under {r['n_land_b']} of {r['n_models']} models"]
    if "n_b_without_a_stated" in r:
        lines.append(f"case {a}      fails at its case-file height {r['from_height_m']:g} m under {r['n_fail_a_stated']}; "
                     f"case {b} lands while case {a} fails there under {r['n_b_without_a_stated']}")
    lines.append(f"            case {a} fails at some height of the path under {r['n_fail_a_any']}; case {b} lands while "
                 f"case {a} fails at some height under {r['n_b_without_a_any']}")
    if r["n_b_without_a_any"] == 0:
        lines.append(f"result      every model of this family that lands case {b} also lands case {a} at every height "
                     f"given: the paper's \"{a} fails, {b} lands\" does not hold in it")
    else:
        lines.append(f"result      {r['n_b_without_a_any']} models land case {b} and fail case {a}; the first:")
        lines += [f"            {describe_model(spec, idx)}" for idx in r["counterexamples"][:5]]
    return "\n".join(lines)


def candidate_cases(spec: PathSpec, models: list[tuple[int, ...]], *, device: str | None = None,
                    backend: str | None = "auto", progress: bool = True) -> dict[str, Any]:
    """Every case of the case file under each of `models` (indices of `shape[:-2]`: a model, a criterion, option
    values, a duty), the unstated cases (identify.UNSTATED_DROP_CASES) at every height of the path: verdicts
    (model, case, height) and the best agreement with the paper when each unstated case may have its own height
    (`n_agree_free`) or when they share one (`n_agree_shared`)."""
    from .identify import UNSTATED_DROP_CASES

    cases, heights = spec.ident.cases.cases, list(spec.heights_m)
    machine = select(device, backend)
    viable = np.zeros((len(models), len(cases), len(heights)), bool)
    by_file: dict[tuple[int, int], list[int]] = {}
    for n, idx in enumerate(models):
        by_file.setdefault((idx[0], idx[1]), []).append(n)
    for (i, j), rows in by_file.items():
        cfg = quad_config(spec.ident, spec.ident.models[i], spec.ident.criteria[j])
        cols: dict[str, list[float]] = {k: [] for k in (*MODEL_AXES, "lam", "delay_ms", "freq_hz", "k_total", "duty",
                                                        "drop_height_m")}
        for n in rows:
            idx = models[n]
            for c in cases:
                for h in heights:
                    for k, name in enumerate(MODEL_AXES):
                        cols[name].append(spec.ident.options[name][idx[2 + k]])
                    for name in ("lam", "delay_ms", "freq_hz", "k_total"):
                        cols[name].append(getattr(c, name))
                    cols["duty"].append(spec.duties[idx[-1]])
                    cols["drop_height_m"].append(h if c.case in UNSTATED_DROP_CASES else c.drop_height_m)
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
