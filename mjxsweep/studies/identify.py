"""Identification: which of the modelling choices that the paper leaves open do its seven quadruped outcomes imply?

An identification file (TOML; the shipped one is models/quadruped_identification.toml) names the unknowns: values
for every model option (config.MODEL_AXES: the active law's gain and velocity feedback, a one-way spring, knee
damping, floor friction and restitution, a bounded hip servo), the drop height of cases 3–6 (not stated in the
paper), the success criterion, and MJCF variants (e.g. Solo-8's knee arrangement). Every combination × the seven
cases is ONE batch through the sweep engine per model file and criterion. The result is the number of cases that
agree with the paper per combination, the size and shape of the set that reproduces all of them, what each
unknown's values allow, and whether the knee model of the best combinations still reproduces the paper's
single-leg claims on the paper grid (admissibility).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from .cases import CaseFile, check_table, load_cases
from ..analysis.claims import leg_claims
from ..core.config import MODEL_AXES, ConfigError, SweepConfig, read_toml, unknown_key_error
from ..core.grid import flat_grid, points
from ..core.metrics import STATUS_TABLE
from ..engine import run_stored, run_sweep, select, validate
from ..robots import get_robot, robot_config
from ..robots import model_path
from ..storage import BatchStore, batch_job_to_file, write_figure, write_gridded, write_labelled

FORMAT = "mjxsweep.quadruped_identification/1"
IDENT_TOML = "quadruped_identification.toml"
KNEE_OPTIONS = ("active_gain", "active_kd_nms", "spring_one_way", "knee_damping_nms")  # what the leg shares
UNSTATED_DROP_CASES = (3, 4, 5, 6)  # the cases whose drop height the paper does not state
# The leg's rules applied to the base: settled within 0.7 s in a ±2 % band (relative to the λ = 1 run of the same
# model), final base height ≥ 0.3 m; the quadruped's own rules (tilt, base contact, folded knee) off.
CRITERIA: dict[str, dict[str, Any]] = {
    "quadruped": {},
    "leg": {"settle_band_m": 0.0, "settle_band": 0.02, "max_settling_s": 0.7, "min_final_height_m": 0.3,
            "final_window_s": 0.2, "max_final_tilt_deg": 180.0, "knee_limit_margin_deg": 0.0,
            "base_contact_clearance_m": -1.0},
}
OR_MJCF = ' or "mjcf" (the MJCF\'s value)'
KEYS = ("cases", "duration_s", "criteria", "drop_3_6_m", "models", "max_leg_models", "leg_grid", "options")
LEG_GRID_KEYS = ("lam", "delay_ms", "freq_hz", "duty", "duration_s")
BLOCK_METRICS = {"viable": bool, "status": np.int8, "settling_time_s": np.float32, "final_height_m": np.float32}


@dataclasses.dataclass(frozen=True)
class IdentSpec:
    cases: CaseFile
    options: dict[str, tuple[float, ...]]  # every MODEL_AXES name -> values (NaN = the MJCF's)
    drop_3_6_m: tuple[float, ...]
    criteria: tuple[str, ...]
    models: tuple[str, ...]  # MJCF paths ("" = the case file's model)
    duration_s: float
    max_leg_models: int = 8
    leg_grid: dict[str, Any] = dataclasses.field(default_factory=dict)  # overrides of the leg's paper grid (tests)
    path: str = ""

    @property
    def shape(self) -> tuple[int, ...]:
        """(model, criterion, *MODEL_AXES, drop_3_6_m, case)."""
        return (len(self.models), len(self.criteria), *(len(self.options[k]) for k in MODEL_AXES),
                len(self.drop_3_6_m), len(self.cases.cases))

    @property
    def n_combinations(self) -> int:
        return math.prod(self.shape[:-1])

    def to_dict(self) -> dict[str, Any]:
        return {"cases": self.cases.path, "duration_s": self.duration_s, "criteria": list(self.criteria),
                "drop_3_6_m": list(self.drop_3_6_m), "models": list(self.models), "max_leg_models": self.max_leg_models,
                "leg_grid": self.leg_grid, "options": {k: [None if math.isnan(v) else v for v in vs] for k, vs in self.options.items()},
                "path": self.path}


def default_spec_path() -> Path:
    return model_path(IDENT_TOML)


def _numbers(name: str, raw: Any, allow_nan: bool = False) -> tuple[float, ...]:
    seq = raw if isinstance(raw, list) else [raw]
    out = []
    for v in seq:
        if allow_nan and isinstance(v, str) and v == "mjcf":
            out.append(math.nan)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise ConfigError(f"{name}: expected a list of numbers{OR_MJCF if allow_nan else ''}, got {v!r}")
        else:
            out.append(float(v))
    if not out:
        raise ConfigError(f"{name}: give at least one value")
    return tuple(out)


def _beside(spec_path: Path, name: str) -> str:
    """A file named in an identification file: absolute, relative to that file, else a shipped model file."""
    if not name or Path(name).is_absolute():
        return name
    near = spec_path.parent / name
    return str(near.resolve()) if near.exists() else str(model_path(name))


def load_spec(path: str | os.PathLike | None = None, *, duration_s: float | None = None,
              models: list[str] | None = None) -> IdentSpec:
    """Read and validate an identification file (default: the shipped one); every value is checked by the config
    validator, before anything compiles. `duration_s` and `models` override the file's."""
    path = Path(path) if path else default_spec_path()
    data = read_toml(path, "identify")
    if models is not None:
        data["models"] = models
    for key in data:
        if key not in KEYS:
            raise ConfigError(f"identify: {unknown_key_error(key, list(KEYS))}")
    case_file = load_cases(_beside(path, data.get("cases") or "") or None)
    base = case_file.config
    raw_opts = check_table(data.get("options", {}), "options: ", tuple(MODEL_AXES))
    options = {k: (_numbers(f"options: {k}", raw_opts[k], allow_nan=True) if k in raw_opts
                   else (getattr(base, k) or (math.nan,))) for k in MODEL_AXES}
    criteria = data.get("criteria", ["quadruped"])
    if not isinstance(criteria, list) or not criteria:
        raise ConfigError(f"criteria: give a list of at least one of {', '.join(CRITERIA)}, got {criteria!r}")
    criteria = tuple(criteria)
    for c in criteria:
        if c not in CRITERIA:
            raise ConfigError(f"criteria: {c!r} is not one of {', '.join(CRITERIA)}")
    models = []
    if not isinstance(data.get("models", [""]), list) or not data.get("models", [""]):
        raise ConfigError(f"models: give a list of at least one MJCF path (\"\" is the shipped model), got "
                          f"{data.get('models')!r}")
    for m in data.get("models", [""]):
        if not isinstance(m, str):
            raise ConfigError(f"models: expected MJCF paths (strings), got {m!r}")
        models.append(_beside(path, m))
    max_leg = data.get("max_leg_models", 8)
    if isinstance(max_leg, bool) or not isinstance(max_leg, int) or not 0 <= max_leg <= 1000:
        raise ConfigError(f"max_leg_models: {max_leg!r} is out of range; allowed: 0 .. 1000")
    leg_grid = check_table(data.get("leg_grid", {}), "leg_grid: ", tuple(LEG_GRID_KEYS))
    robot_config(leg_grid, "leg")  # validated now
    spec = IdentSpec(cases=case_file, options=options, leg_grid=dict(leg_grid),
                     drop_3_6_m=_numbers("drop_3_6_m", data.get("drop_3_6_m", [1.0])), criteria=criteria,
                     models=tuple(models), duration_s=float(duration_s or data.get("duration_s", base.duration_s)),
                     max_leg_models=max_leg, path=str(path))
    for model in spec.models:  # validate every axis with the engine's own checks (ranges, feet above the floor)
        for crit in spec.criteria:
            cfg = quad_config(spec, model, crit)
        robot = get_robot(cfg.robot)
        lowest = robot.layout(robot.load(cfg.model)).standing_height(math.radians(cfg.knee_rest_deg))
        for h in spec.drop_3_6_m:
            if not lowest <= h <= 10.0:
                raise ConfigError(f"drop_3_6_m: {h!r} is out of range; allowed: {lowest:.3f} .. 10 m (the feet must "
                                  "start above the floor)")
        validate(cfg, robot)
    return spec


def quad_config(spec: IdentSpec, model: str, criterion: str) -> SweepConfig:
    """The quadruped config of one model file and criterion, with the option values as axes (for validation)."""
    base = spec.cases.config.to_dict()
    axes = {k: [v for v in vs if not math.isnan(v)] for k, vs in spec.options.items()}
    drops = sorted({*spec.drop_3_6_m, *(c.drop_height_m for c in spec.cases.cases)})
    over = {**base, **axes, **CRITERIA[criterion], "duration_s": spec.duration_s, "drop_height_m": drops,
            "model": model or base["model"], "max_configs": 10**12}
    return robot_config(over, "quadruped")


def combination_columns(spec: IdentSpec) -> dict[str, np.ndarray]:
    """Per-row inputs of one model file's batch: C order over (*MODEL_AXES, drop_3_6_m, case)."""
    axes = [spec.options[k] for k in MODEL_AXES] + [spec.drop_3_6_m]
    combos = np.array(list(itertools.product(*axes)), float).reshape(-1, len(axes))
    cases = spec.cases.cases
    n = len(cases)
    rep = lambda x: np.repeat(x, n)
    tile = lambda name: np.tile(np.array([getattr(c, name) for c in cases], float), len(combos))
    unstated = np.tile(np.array([c.case in UNSTATED_DROP_CASES for c in cases]), len(combos))
    cols = {k: rep(combos[:, i]) for i, k in enumerate(MODEL_AXES)}
    cols |= {k: tile(k) for k in ("lam", "delay_ms", "freq_hz", "duty", "k_total")}
    cols["drop_height_m"] = np.where(unstated, rep(combos[:, -1]), tile("drop_height_m"))
    return cols


def identify(spec: IdentSpec, *, device: str | None = None, backend: str | None = "auto", progress: bool = True,
             leg: bool = True, store: BatchStore | None = None) -> dict[str, Any]:
    """Simulate every combination × case; score against the paper; check the best knee models on the leg.

    store: keeps each finished block (one model file × criterion) as it completes and supplies the blocks already
    there, so a killed identification loses at most the block in flight.
    """
    shape = spec.shape
    arrays = {k: np.zeros(shape, t) for k, t in BLOCK_METRICS.items()}
    cols = combination_columns(spec)
    timings: dict[str, float] = {"compile_s": 0.0, "run_s": 0.0, "reused_blocks": 0}
    t0, devices = time.perf_counter(), []
    machine = select(device, backend)

    def reduce(res):
        block = {k: np.asarray(res.metrics[k]).reshape(shape[2:]).astype(t) for k, t in BLOCK_METRICS.items()}
        return block | {k: np.float64(res.timings.get(k, 0.0)) for k in ("compile_s", "run_s")} | {
            "device": np.array(res.device)}

    for i, model in enumerate(spec.models):
        for j, crit in enumerate(spec.criteria):
            cfg = quad_config(spec, model, crit)
            block, reused = run_stored(store, f"block-{i}-{j}", cfg, points(cfg, **cols), reduce, machine=machine,
                                       progress=progress)
            timings["reused_blocks"] += int(reused)
            for k in ("compile_s", "run_s"):
                timings[k] += float(block[k])
            devices.append(str(block["device"]))
            for k in BLOCK_METRICS:
                arrays[k][i, j] = block[k]
    viable, status, settling, final = (arrays[k] for k in BLOCK_METRICS)
    devices = ", ".join(dict.fromkeys(devices))
    paper = np.array([-1 if c.paper_success is None else int(c.paper_success) for c in spec.cases.cases], np.int8)
    agrees = np.where(paper < 0, -1, viable == paper.astype(bool)).astype(np.int8)
    n_agree = (agrees == 1).sum(axis=-1).astype(np.int16)
    result = {"spec": spec, "viable": viable, "status": status, "settling_time_s": settling,
              "final_height_m": final, "paper": paper, "agrees": agrees, "n_agree": n_agree,
              "n_reported": int((paper >= 0).sum()), "timings": timings, "device": devices,
              "n_simulated_cases": int(np.prod(shape))}
    result["leg"] = leg_admissibility(spec, result, device=device, backend=backend, progress=progress) if leg else []
    timings["wall_s"] = time.perf_counter() - t0
    result["admissible"] = admissible_mask(spec, result)
    return result


def _same(a: float, b: float) -> bool:
    """Equal option values, NaN (the MJCF's value) equal to NaN."""
    return a == b or (math.isnan(a) and math.isnan(b))


def mjcf_value(spec: IdentSpec, name: str) -> float:
    """The value an option left at "mjcf" has in the case file's model, written as the grid writes it (a grid value
    equal to it stands for it), so that today's model is found in a grid that lists its value explicitly."""
    if name != "knee_damping_nms":
        return math.nan
    robot = get_robot(spec.cases.config.robot)
    m = robot.load(spec.cases.config.model or None)
    value = float(m.dof_damping[robot.layout(m).knee_dof[0]])
    return value if any(math.isclose(value, v, rel_tol=1e-6) for v in spec.options[name]) else math.nan


def knee_models(spec: IdentSpec, n_agree: np.ndarray, limit: int) -> list[dict[str, float]]:
    """The distinct knee models (KNEE_OPTIONS values) of the best-agreeing combinations, most frequent first; today's
    model (the case file's) always included."""
    best = n_agree == n_agree.max()
    idx = np.argwhere(best)
    names = list(MODEL_AXES)
    counts: dict[tuple, int] = {}
    for row in idx:
        key = tuple(spec.options[k][row[2 + names.index(k)]] for k in KNEE_OPTIONS)
        counts[key] = counts.get(key, 0) + 1
    today = tuple(float(getattr(spec.cases.config, k)[0]) if getattr(spec.cases.config, k) else mjcf_value(spec, k)
                  for k in KNEE_OPTIONS)
    ordered = [today] + [k for k, _ in sorted(counts.items(), key=lambda kv: -kv[1]) if k != today]
    unique = []
    for k in ordered:
        if not any(all(map(_same, k, u)) for u in unique):
            unique.append(k)
    return [dict(zip(KNEE_OPTIONS, k)) for k in unique[:max(1, limit)]]


def leg_admissibility(spec: IdentSpec, result: dict[str, Any], *, device=None, backend="auto", progress=True
                      ) -> list[dict[str, Any]]:
    """The paper grid of the single leg under each candidate knee model (one batch): the two headline claims."""
    models = knee_models(spec, result["n_agree"], spec.max_leg_models)
    axes = {k: sorted({m[k] for m in models if not math.isnan(m[k])}) for k in KNEE_OPTIONS}
    cfg = robot_config({**spec.leg_grid, **{k: v for k, v in axes.items() if v}}, "leg")
    paper = robot_config(spec.leg_grid, "leg")
    g = flat_grid(paper)
    n = g.size
    cols = {k: np.concatenate([np.full(n, m[k], np.float32) for m in models]) for k in KNEE_OPTIONS}
    tiled = dataclasses.replace(g.take(np.tile(np.arange(n), len(models))), options=cols)
    res = run_sweep(cfg, device=device, backend=backend, progress=progress, dedupe=True, grid=tiled)
    viable = np.asarray(res.metrics["viable"], bool).reshape(len(models), *paper.grid_shape)
    result["timings"]["leg_run_s"] = res.timings.get("run_s", 0.0)
    out = []
    for m, v in zip(models, viable):
        claims = leg_claims(v, np.array(paper.lam), np.array(paper.delay_ms), np.array(paper.freq_hz))
        out.append({"knee": m, **claims, "admissible": all(claims.values()), "viable_share": float(v.mean()),
                    "viable": v})
    return out


def _knee_match(spec: IdentSpec, leg: list[dict[str, Any]]) -> np.ndarray:
    """(*MODEL_AXES shape) int: index into `leg` of each combination's knee model, −1 if it was not checked."""
    opt_shape = tuple(len(spec.options[k]) for k in MODEL_AXES)
    out = np.full(opt_shape, -1, np.int32)
    names = list(MODEL_AXES)
    for idx in np.ndindex(opt_shape):
        knee = {k: spec.options[k][idx[names.index(k)]] for k in KNEE_OPTIONS}
        for i, entry in enumerate(leg):
            if all(_same(knee[k], entry["knee"][k]) for k in KNEE_OPTIONS):
                out[idx] = i
                break
    return out


def admissible_mask(spec: IdentSpec, result: dict[str, Any]) -> np.ndarray:
    """n_agree's shape: 1 where the combination's knee model passed the leg's claims, 0 failed, −1 not checked."""
    match = _knee_match(spec, result["leg"])
    ok = np.array([e["admissible"] for e in result["leg"]] + [False], bool)
    checked = np.where(match >= 0, ok[match].astype(np.int8), -1).astype(np.int8)
    n = result["n_agree"]
    return np.broadcast_to(checked[None, None, ..., None], n.shape).copy()


# ------------------------------------------------------------------------------------------------ the analysis


def check_map_axes(spec: IdentSpec, axes: tuple[str, str] | None) -> None:
    """The agreement map's two unknowns: two different axes of the identification (checked before anything runs)."""
    if axes is None:
        return
    names = axis_names(spec)[2:]
    if len(axes) != 2 or axes[0] == axes[1] or not set(axes) <= set(names):
        raise ConfigError(f"map: {','.join(axes)!r} must name two different unknowns of {', '.join(names)}")


def axis_names(spec: IdentSpec) -> list[str]:
    return ["model", "criterion", *MODEL_AXES, "drop_3_6_m"]


def axis_labels(spec: IdentSpec) -> dict[str, list[str]]:
    fmt = lambda v: "mjcf" if math.isnan(v) else f"{v:g}"
    labels = {"model": [Path(m).name if m else "shipped" for m in spec.models], "criterion": list(spec.criteria),
              "drop_3_6_m": [f"{v:g}" for v in spec.drop_3_6_m]}
    return labels | {k: [fmt(v) for v in spec.options[k]] for k in MODEL_AXES}


def summary(result: dict[str, Any]) -> dict[str, Any]:
    """What the outcomes say: the agreeing set, its robustness, and per unknown the best agreement of each value."""
    from scipy import ndimage  # here, not at the top: every command's start would pay for it

    spec, n = result["spec"], result["n_agree"]
    full = result["n_reported"]
    names, labels = axis_names(spec), axis_labels(spec)
    hist = {int(k): int((n == k).sum()) for k in range(full + 1)}
    exact = n == full
    adm = result["admissible"]
    per_axis = {}
    for ax, name in enumerate(names):
        if n.shape[ax] < 2:
            continue
        others = tuple(a for a in range(n.ndim) if a != ax)
        per_axis[name] = {"values": labels[name], "best": n.max(axis=others).tolist(),
                          "n_full": exact.sum(axis=others).tolist(),
                          "n_full_admissible": (exact & (adm == 1)).sum(axis=others).tolist()}
    # robustness: connected sets of full agreement (neighbours along any axis, criterion and model kept apart)
    components = []
    for i in range(n.shape[0]):
        for j in range(n.shape[1]):
            lab, k = ndimage.label(exact[i, j])
            for c in range(1, k + 1):
                where = np.argwhere(lab == c)
                span = {names[2 + a]: [labels[names[2 + a]][v] for v in sorted(set(where[:, a]))]
                        for a in range(where.shape[1]) if n.shape[2 + a] > 1}
                components.append({"model": labels["model"][i], "criterion": labels["criterion"][j],
                                   "size": int(where.shape[0]), "span": span})
    components.sort(key=lambda c: -c["size"])
    return {**case_pairs(result), "n_combinations": int(n.size), "n_cases": int(result["viable"].shape[-1]),
            "n_reported": full, "histogram": hist, "n_full": int(exact.sum()), "n_full_admissible": int((exact & (adm == 1)).sum()),
            "best": int(n.max()), "best_admissible": int(n[adm == 1].max()) if (adm == 1).any() else None,
            "per_axis": per_axis, "components": components[:10], "n_components": len(components)}


def case_pairs(result: dict[str, Any]) -> dict[str, Any]:
    """Which of the paper's outcomes the swept models reproduce together: `pairs[i][j]` counts the combinations that
    agree on both case i and case j (the diagonal: on case i), and `best_given[i]` is the most cases any combination
    agreeing on case i agrees in. An outcome that no combination reproduces together with another has a 0 there."""
    agree = result["agrees"].reshape(-1, result["agrees"].shape[-1]) == 1
    n = result["n_agree"].reshape(-1)
    pairs = agree.T.astype(np.int64) @ agree.astype(np.int64)
    best = [int(n[agree[:, i]].max()) if agree[:, i].any() else None for i in range(agree.shape[1])]
    return {"cases": [c.case for c in result["spec"].cases.cases], "pairs": pairs.tolist(), "best_given": best}


def best_combinations(result: dict[str, Any], limit: int = 10, admissible_only: bool = False) -> list[dict[str, Any]]:
    """The best-agreeing combinations (most agreeing cases, then nearest to the case file's own model)."""
    spec, n = result["spec"], result["n_agree"]
    names, labels = axis_names(spec), axis_labels(spec)
    mask = result["admissible"] == 1 if admissible_only else np.ones(n.shape, bool)
    if not mask.any():
        return []
    top = n[mask].max()
    idx = np.argwhere((n == top) & mask)
    default = {k: (getattr(spec.cases.config, k) or (math.nan,))[0] for k in MODEL_AXES}
    dist = lambda row: sum(not _same(spec.options[k][row[2 + a]], default[k]) for a, k in enumerate(MODEL_AXES))
    idx = sorted(idx.tolist(), key=dist)[:limit]
    out = []
    for row in idx:
        entry = {name: labels[name][row[a]] for a, name in enumerate(names)}
        entry["values"] = {k: spec.options[k][row[2 + a]] for a, k in enumerate(MODEL_AXES)} | {
            "drop_3_6_m": spec.drop_3_6_m[row[-1]], "criterion": spec.criteria[row[1]], "model": spec.models[row[0]]}
        entry["n_agree"] = int(n[tuple(row)])
        entry["verdicts"] = result["viable"][tuple(row)].astype(int).tolist()
        entry["admissible"] = int(result["admissible"][tuple(row)])
        out.append(entry)
    return out


def format_report(result: dict[str, Any]) -> str:
    """Markdown: the swept space, the agreement histogram, the per-unknown table, the best combinations, the leg."""
    spec, s = result["spec"], summary(result)
    t = result["timings"]
    lines = [f"swept: {s['n_combinations']} combinations x {s['n_cases']} cases = {result['n_simulated_cases']} drops "
             f"({spec.duration_s:g} s each) on {result['device']}; compile {t['compile_s']:.1f} s, run {t['run_s']:.1f} s, "
             f"leg check {t.get('leg_run_s', 0.0):.1f} s, wall {t.get('wall_s', 0.0):.1f} s"
             + (f" ({t['reused_blocks']} of {len(spec.models) * len(spec.criteria)} blocks, with their compile and run "
                "times, from an interrupted run)" if t.get("reused_blocks") else ""), "",
             "cases agreeing with the paper: " + ", ".join(f"{k}: {v}" for k, v in s["histogram"].items()),
             f"all {s['n_reported']} agree: {s['n_full']} combinations ({s['n_full_admissible']} with an admissible knee "
             f"model); best {s['best']}, best admissible {s['best_admissible']}", "",
             "| unknown | value | best agreement | combinations with all agreeing | ... and admissible |",
             "| --- | --- | --- | --- | --- |"]
    for name, d in s["per_axis"].items():
        for v, b, f, fa in zip(d["values"], d["best"], d["n_full"], d["n_full_admissible"]):
            lines.append(f"| {name} | {v} | {b} | {f} | {fa} |")
    lines += ["", "combinations agreeing on both cases (row, column; the diagonal: on that case) and the most cases a "
              "combination agreeing on the row's case agrees in:", "",
              "| case | " + " | ".join(str(c) for c in s["cases"]) + " | best given it |",
              "| --- " * (len(s["cases"]) + 2) + "|"]
    for c, row, b in zip(s["cases"], s["pairs"], s["best_given"]):
        lines.append(f"| {c} | " + " | ".join(str(v) for v in row) + f" | {'-' if b is None else b} |")
    lines += ["", f"connected sets of full agreement: {s['n_components']}"]
    for c in s["components"][:5]:
        lines.append(f"- {c['model']}, {c['criterion']} criterion: {c['size']} combinations spanning "
                     + "; ".join(f"{k} {v[0]}..{v[-1]}" if len(v) > 1 else f"{k} {v[0]}" for k, v in c["span"].items()))
    lines += ["", "| knee model (gain, kd, one-way, damping) | λ = 0 fails from 30 ms at 1 kHz | λ ≥ 0.7 lands to 60 ms "
              "| admissible | viable share |", "| --- | --- | --- | --- | --- |"]
    for e in result["leg"]:
        k = e["knee"]
        lines.append(f"| {k['active_gain']:g}, {k['active_kd_nms']:g}, {k['spring_one_way']:g}, "
                     f"{'mjcf' if math.isnan(k['knee_damping_nms']) else format(k['knee_damping_nms'], 'g')} "
                     f"| {e['active_fails_from_30ms']} | {e['hybrid_lands_to_60ms']} | {e['admissible']} "
                     f"| {e['viable_share']:.3f} |")
    for title, only in (("best combinations", False), ("best admissible combinations", True)):
        best = best_combinations(result, 5, admissible_only=only)
        lines += ["", f"{title}:"]
        for b in best:
            opts = ", ".join(f"{k}={b[k]}" for k in axis_names(spec) if len(axis_labels(spec)[k]) > 1)
            lines.append(f"- {b['n_agree']}/{s['n_reported']}: {opts}; verdicts {b['verdicts']} "
                         f"(paper {result['paper'].tolist()})")
    return "\n".join(lines)


def plot_agreement(result: dict[str, Any], path: str | os.PathLike, axes: tuple[str, str] | None = None,
                   fig: Figure | None = None) -> Path:
    """Maps of the best agreement (max over every other unknown) over two unknowns, one panel per model file and
    criterion. Default axes: the two whose values change the best agreement the most."""
    spec, n = result["spec"], result["n_agree"]
    names, labels = axis_names(spec), axis_labels(spec)
    swept = [a for a in range(2, n.ndim) if n.shape[a] > 1]
    if axes is None:
        spread = {a: np.ptp(n.max(axis=tuple(b for b in range(n.ndim) if b != a))) for a in swept}
        ranked = sorted(swept, key=lambda a: -spread[a]) + [a for a in range(2, n.ndim) if a not in swept]
        ax_x, ax_y = ranked[0], ranked[1]
    else:
        for a in axes:
            if a not in names[2:]:
                raise ConfigError(f"map: {a!r} is not an unknown; choose from {', '.join(names[2:])}")
        ax_x, ax_y = names.index(axes[0]), names.index(axes[1])
    nm, nc = n.shape[:2]
    fig = fig if fig is not None else Figure(figsize=(4.2 * nc + 1, 3.4 * nm + 0.6), layout="constrained")
    grid = fig.subplots(nm, nc, squeeze=False)
    full = result["n_reported"]
    for i in range(nm):
        for j in range(nc):
            others = tuple(a - 2 for a in range(2, n.ndim) if a not in (ax_x, ax_y))
            sub = n[i, j].max(axis=others)  # axes left in order (min(ax), max(ax))
            img = sub if ax_y < ax_x else sub.T
            ax = grid[i, j]
            im = ax.imshow(img, origin="lower", cmap="viridis", vmin=0, vmax=full, aspect="auto")
            for (r, c), v in np.ndenumerate(img):
                ax.text(c, r, str(v), ha="center", va="center", color="w" if v < full else "k", fontsize=8)
            ax.set_xticks(range(len(labels[names[ax_x]])), labels[names[ax_x]], fontsize=7)
            ax.set_yticks(range(len(labels[names[ax_y]])), labels[names[ax_y]], fontsize=7)
            ax.set_xlabel(names[ax_x])
            ax.set_ylabel(names[ax_y])
            ax.set_title(f"{labels['model'][i]}, {labels['criterion'][j]} criterion", fontsize=9)
    fig.colorbar(im, ax=grid, label=f"cases agreeing (best over the rest, of {full})")
    path = Path(path)
    write_figure(fig, path, dpi=120)
    return path


def plot_leg_maps(result: dict[str, Any], path: str | os.PathLike, fig: Figure | None = None) -> Path:
    """The single leg's paper grid under each checked knee model: viable share over duty and rate per (λ, delay)
    (1 = lands at every rate and duty), one panel per knee model, its claims in the title."""
    spec, leg = result["spec"], result["leg"]
    paper = robot_config(spec.leg_grid, "leg")
    fig = fig if fig is not None else Figure(figsize=(3.6 * max(1, len(leg)) + 1, 3.4), layout="constrained")
    axes = fig.subplots(1, max(1, len(leg)), squeeze=False)[0]
    im = None
    for ax, e in zip(axes, leg):
        share = e["viable"].mean(axis=(2, 3))  # (lam, delay)
        im = ax.imshow(share, origin="lower", aspect="auto", cmap="RdYlGn", vmin=0, vmax=1,
                       extent=(min(paper.delay_ms) - 2.5, max(paper.delay_ms) + 2.5, -0.025, 1.025))
        k = e["knee"]
        damp = "mjcf" if math.isnan(k["knee_damping_nms"]) else f"{k['knee_damping_nms']:g}"
        ax.set_title(f"gain {k['active_gain']:g}, D {k['active_kd_nms']:g}, one-way {k['spring_one_way']:g}, "
                     f"damping {damp}\nclaims: {int(e['active_fails_from_30ms'])}{int(e['hybrid_lands_to_60ms'])}",
                     fontsize=8)
        ax.set_xlabel("delay (ms)")
        ax.set_ylabel("λ")
    if im is not None:
        fig.colorbar(im, ax=axes, label="viable share over rates and duties")
    path = Path(path)
    write_figure(fig, path, dpi=120)
    return path


def write_identification(path: str | os.PathLike, result: dict[str, Any], attrs: dict[str, Any]) -> Path:
    """HDF5: dims model × criterion × every model option × drop_3_6_m × case (indices for model and criterion, names
    in attributes), per-case verdicts and metrics, `n_agree`, `admissible`, and the leg check in a group."""
    spec = result["spec"]
    names = axis_names(spec)
    values = {"model": np.arange(len(spec.models)), "criterion": np.arange(len(spec.criteria)),
              **{k: np.array(spec.options[k]) for k in MODEL_AXES}, "drop_3_6_m": np.array(spec.drop_3_6_m),
              "case": np.array([c.case for c in spec.cases.cases])}
    units = {"model": "1", "criterion": "1", "drop_3_6_m": "m", "case": "1"} | {
        k: v for k, v in zip(MODEL_AXES, ("1", "Nms/rad", "1", "Nms/rad", "1", "1", "Nm/rad"))}
    metrics = {"viable": result["viable"].astype(np.int8), "status": result["status"],
               "agrees_with_paper": result["agrees"], "settling_time_s": result["settling_time_s"],
               "final_height_m": result["final_height_m"]}
    specs = {"viable": ("1", "1 = the landing succeeds under the criterion"), "status": ("1", "status code"),
             "agrees_with_paper": ("1", "1 = our verdict equals the paper's, 0 not, -1 not reported"),
             "settling_time_s": ("s", "settling time of the base height"),
             "final_height_m": ("m", "final base height")}

    def extra(fh):
        for name, data, desc in (("n_agree", result["n_agree"], "cases agreeing with the paper"),
                                 ("admissible", result["admissible"],
                                  "1 = the knee model reproduces the leg's claims, 0 not, -1 not checked")):
            write_labelled(fh, name, data, names, "1", desc, label=True)
        fh.create_dataset("paper_success", data=result["paper"])
        g = fh.create_group("leg")
        for i, e in enumerate(result["leg"]):
            sub = g.create_group(f"knee{i}")
            sub.attrs["knee"] = json.dumps({k: (None if math.isnan(v) else v) for k, v in e["knee"].items()})
            for k in ("active_fails_from_30ms", "hybrid_lands_to_60ms", "admissible"):
                sub.attrs[k] = bool(e[k])
            sub.create_dataset("viable", data=e["viable"].astype(np.int8), compression="gzip")

    all_attrs = {"device": result["device"], "timings": json.dumps(result["timings"]),
                 "models": json.dumps(list(spec.models)), "criteria": json.dumps(list(spec.criteria)), **attrs}
    return write_gridded(Path(path), FORMAT, values, units, metrics, specs, STATUS_TABLE, spec.to_dict(), all_attrs,
                         extra=extra)


def run_identification(spec: IdentSpec | str | os.PathLike | None = None,
                       out_path: str | os.PathLike = "outputs/quadruped_identification.h5", *, device=None,
                       backend="auto", progress=True, force=True, resume=False, map_axes=None, leg=True
                       ) -> dict[str, Any]:
    """Identify, write the HDF5 file and the agreement map next to it; the result dict gains path, figure, report.

    Finished blocks are kept in OUT.partial/ until the file is written (resume: reuse them; force: discard them);
    OUT.lock keeps a second process off the same output.
    """
    spec = spec if isinstance(spec, IdentSpec) else load_spec(spec)
    check_map_axes(spec, map_axes)
    out = Path(out_path)
    result = batch_job_to_file(out, resume=resume, force=force, what="identification", write=write_identification,
                               compute=lambda store: identify(spec, device=device, backend=backend,
                                                              progress=progress, leg=leg, store=store))
    result["figure"] = str(plot_agreement(result, out.with_suffix(".png"), map_axes))
    if result["leg"]:
        result["leg_figure"] = str(plot_leg_maps(result, out.with_name(out.stem + "_leg.png")))
    result["report"] = format_report(result)
    return result
