"""The quadruped's drop cases: a case file (robot settings, success criteria and the paper's cases; TOML) validated
by the one config system, simulated as ONE batch through the sweep engine, and reported: an HDF5 file with a
`case` axis, a figure per case and offscreen-rendered snapshots.

Every check runs on the host before anything compiles; a failure is one `ConfigError` line naming the case (or
table), the field, the value and the allowed range, e.g. `case 3: lam: 1.5 is out of range; allowed: 0 <= lam <= 1`.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
from matplotlib.figure import Figure

from ..core.config import MODEL_AXES, ConfigError, SweepConfig, read_toml, unknown_key_error
from ..core.grid import points
from ..core.metrics import STATUS_TABLE
from ..robots import get_robot, model_path, robot_config
from ..engine import Machine, SaveAt, run, select
from ..storage import (OutputLock, check_writable, decoded_attrs, metric_specs, now, open_checked, write_figure,
                       write_gridded, write_labelled, write_scale)

CASES_TOML = "quadruped_cases.toml"
FORMAT_CASES = "mjxsweep.quadruped_cases/1"
SETTINGS_KEYS = ("duration_s", "timestep_s", "knee_rest_deg", "torque_limit_nm", "min_on_ms", "model", *MODEL_AXES,
                 "hip_servo_kd_nms")
CRITERIA_KEYS = ("settle_band_m", "max_settling_s", "min_final_height_m", "final_window_s",
                 *get_robot("quadruped").thresholds)
CASE_VALUES = ("k_total", "lam", "freq_hz", "delay_ms", "drop_height_m", "duty")
RECORD = ("pitch_deg", "roll_deg")  # signals kept per step for the figures


@dataclasses.dataclass(frozen=True)
class QuadCase:
    """One drop of the paper's quadruped experiment."""

    case: int
    k_total: float  # Nm/rad per knee, passive + active
    lam: float  # passive fraction λ
    freq_hz: float  # control rate
    delay_ms: float  # sensorimotor delay
    drop_height_m: float  # base height above the floor at release
    duty: float = 1.0  # motor window as a fraction of the control period
    paper_success: bool | None = None  # the paper's verdict (None: not reported)


@dataclasses.dataclass(frozen=True)
class CaseFile:
    config: SweepConfig  # the robot, its settings and criteria (the cases' own values are the axes' first values)
    cases: tuple[QuadCase, ...]
    snapshot_s: tuple[float, ...] = (0.0, 4.0, 10.0)  # times of the returned qpos snapshots (and images)
    path: str = ""

    def to_dict(self) -> dict[str, Any]:
        c = self.config.to_dict()
        return {"settings": {k: c[k] for k in SETTINGS_KEYS} | {"snapshot_s": list(self.snapshot_s)},
                "criteria": {k: c[k] for k in CRITERIA_KEYS}, "robot": self.config.robot,
                "cases": [dataclasses.asdict(x) for x in self.cases], "path": self.path}


def default_cases_path() -> Path:
    """The shipped case file (the paper's seven cases)."""
    return model_path(CASES_TOML)


def check_table(raw: Any, where: str, keys: tuple[str, ...]) -> dict[str, Any]:
    """A TOML table of known keys only, as a dict (ConfigError naming `where` and the key otherwise)."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where.rstrip(': ')}: expected a table, got {raw!r}")
    for key in raw:
        if key not in keys:
            raise ConfigError(f"{where}{unknown_key_error(key, list(keys))}")
    return dict(raw)


def _prefixed(where: str, make):
    try:
        return make()
    except ConfigError as err:
        raise ConfigError(f"{where}{err}") from None


def parse_cases(data: dict[str, Any], path: str = "") -> CaseFile:
    """Validate the dict of a case file (as read from TOML) into a CaseFile, or raise one ConfigError."""
    known = ("settings", "criteria", "case")
    for key in data:
        if key not in known:
            raise ConfigError(f"case file: {unknown_key_error(key, list(known))}")
    settings = check_table(data.get("settings", {}), "settings: ", SETTINGS_KEYS + ("snapshot_s",))
    criteria = check_table(data.get("criteria", {}), "criteria: ", CRITERIA_KEYS)
    snapshot_s = settings.pop("snapshot_s", [0.0, 4.0, 10.0])
    base = _prefixed("settings: ", lambda: robot_config(settings, "quadruped"))
    base = _prefixed("criteria: ", lambda: robot_config({**base.to_dict(), **criteria}))
    for name in MODEL_AXES:
        if len(getattr(base, name)) > 1:
            raise ConfigError(f"settings: {name}: a case file takes one value, got {list(getattr(base, name))} (sweep "
                              "several with `mjxsweep identify` or `mjxsweep sweep --model quadruped`)")
    if not isinstance(snapshot_s, list):
        raise ConfigError(f"settings: snapshot_s: expected a list of numbers, got {snapshot_s!r}")
    for t in snapshot_s:
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not 0.0 <= t <= base.duration_s:
            raise ConfigError(f"settings: snapshot_s: {t!r} is out of range; allowed: 0 .. duration_s "
                              f"({base.duration_s:g} s)")
    raw_cases = data.get("case", [])
    if not isinstance(raw_cases, list) or not raw_cases:
        raise ConfigError("case file: no [[case]] tables; give at least one case")
    fields = {f.name: f for f in dataclasses.fields(QuadCase)}
    robot = get_robot(base.robot)
    layout = robot.layout(robot.load(base.model or None))
    lowest = layout.standing_height(math.radians(base.knee_rest_deg))
    cases = []
    for pos, raw in enumerate(raw_cases, start=1):
        label = raw.get("case", f"#{pos}") if isinstance(raw, dict) else f"#{pos}"
        where = f"case {label}: "
        if not isinstance(raw, dict):
            raise ConfigError(f"{where}expected a [[case]] table, got {raw!r}")
        for key in raw:
            if key not in fields:
                raise ConfigError(f"{where}{unknown_key_error(key, list(fields))}")
        required = [n for n, f in fields.items() if f.default is dataclasses.MISSING]
        missing = [n for n in required if n not in raw]
        if missing:
            raise ConfigError(f"{where}{missing[0]}: missing; every case needs {', '.join(required)}")
        number = raw["case"]
        if isinstance(number, bool) or not isinstance(number, int) or number < 0:
            raise ConfigError(f"{where}case: expected a non-negative integer, got {number!r}")
        paper = raw.get("paper_success")
        if paper is not None and not isinstance(paper, bool):
            raise ConfigError(f"{where}paper_success: expected true or false, got {paper!r}")
        values = {n: raw.get(n, 1.0 if n == "duty" else None) for n in CASE_VALUES}
        for n, v in values.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ConfigError(f"{where}{n}: expected a number, got {v!r}")
        _prefixed(where, lambda: robot_config({**base.to_dict(), **{n: [v] for n, v in values.items()}}))
        if values["drop_height_m"] < lowest:
            raise ConfigError(f"{where}drop_height_m: {values['drop_height_m']!r} is out of range; allowed: "
                              f"{lowest:.3f} .. 10 m (the feet must start above the floor)")
        cases.append(QuadCase(case=number, paper_success=paper, **{n: float(v) for n, v in values.items()}))
    numbers = [c.case for c in cases]
    dup = sorted({n for n in numbers if numbers.count(n) > 1})
    if dup:
        raise ConfigError(f"case {dup[0]}: case: the number appears more than once; case numbers must be distinct")
    return CaseFile(config=base, cases=tuple(cases), snapshot_s=tuple(float(t) for t in snapshot_s), path=path)


def load_cases(path: str | Path | None = None) -> CaseFile:
    """Read and validate a case file (default: the shipped paper cases). A bare name that is not a file here but is
    one of the shipped case files (e.g. quadruped_cases_identified.toml) means that one."""
    path = Path(path) if path else default_cases_path()
    if not path.exists() and path.name == str(path) and model_path(path.name).is_file():
        path = model_path(path.name)
    data = read_toml(path, "cases")
    settings = data.get("settings")
    if isinstance(settings, dict) and settings.get("model") and not Path(settings["model"]).is_absolute():
        data["settings"] = {**settings, "model": str((path.parent / settings["model"]).resolve())}
    return parse_cases(data, str(path))


def simulate_cases(case_file: CaseFile, *, device: str | None = None, backend: str | None = "auto",
                   machine: Machine | None = None) -> dict[str, Any]:
    """All cases as ONE batch through the sweep engine (no dedupe). Host arrays with a leading case axis."""
    cfg, c = case_file.config, case_file.cases
    col = lambda name: np.array([getattr(x, name) for x in c], float)
    grid = points(cfg, **{n: col(n) for n in CASE_VALUES})
    snaps = tuple(int(round(t / cfg.timestep_s)) for t in case_file.snapshot_s)
    res = run(cfg, machine=machine, device=device, backend=backend, progress=False, dedupe=False, grid=grid,
              save=SaveAt(outputs=True, record=RECORD, snapshot_steps=snaps))
    res.timings["config_steps_per_s"] = grid.size * cfg.n_steps / res.timings["run_s"]
    robot = get_robot(cfg.robot)
    return {"metrics": res.metrics, "grid": grid, "base_height_m": res.outputs.heights,
            "pitch_deg": res.outputs.records["pitch_deg"], "roll_deg": res.outputs.records["roll_deg"],
            "snapshot_qpos": res.outputs.snapshots, "timings": res.timings, "device": res.device,
            "simulator": res.provenance.simulator,
            "mj_model": robot.load(cfg.model or None, timestep_s=cfg.timestep_s)}


def _tri(v: bool | None) -> int:
    return -1 if v is None else int(bool(v))


def run_cases(case_file: CaseFile | str | os.PathLike | None = None,
              out_path: str | os.PathLike = "outputs/quadruped_cases.h5", images: bool = True, *,
              device: str | None = None, force: bool = True, backend: str | None = "auto") -> dict[str, Any]:
    """Simulate a case file's cases as one batch; write HDF5, figures and snapshots.

    Writes `out_path` (atomically), `NAME_case{N}.png` (base height, pitch, roll over the run) and, when
    `images`, `NAME_case{N}_t{T}.png` rendered by MuJoCo C from the rollout's qpos at each snapshot time, next to
    it; NAME is the output's name without `.h5` and a trailing `_cases` (so `quadruped_cases.h5` gives
    `quadruped_case1.png`). backend: 'auto' (the default, as for the sweep: MuJoCo C on a CPU, MJX on a GPU),
    'mjx' (JAX's float type: float32 unless jax_enable_x64) or 'native' (MuJoCo C, float64, CPU). Returns a dict:
    path, rows (one dict per case: inputs, verdict, metrics, paper verdict, agreement), metrics (arrays
    (n_cases,)), timings, device, simulator (backend and precision), figures,
    images, images_note (why images were skipped, or '').
    """
    case_file = case_file if isinstance(case_file, CaseFile) else load_cases(case_file)
    out = Path(out_path)
    check_writable(out, force=force)  # the CLI passes --force; in a notebook a rerun overwrites
    machine = select(device, backend)  # a bad device or backend fails before any work
    with OutputLock(out):  # one writer: a second run on the same output is refused while this one runs
        check_writable(out, force=force)  # again, under the lock
        started, t0 = now(), time.perf_counter()
        res = simulate_cases(case_file, machine=machine)
        metrics = res["metrics"]
        robot = get_robot(case_file.config.robot)
        res["margins"] = robot.margins(robot.layout(res["mj_model"]), metrics, case_file.config)
        numbers = np.array([c.case for c in case_file.cases], np.int64)
        paper = np.array([_tri(c.paper_success) for c in case_file.cases], np.int8)
        agrees = np.where(paper < 0, -1, (paper == metrics["viable"].astype(np.int8)).astype(np.int8)).astype(np.int8)
        name = out.stem.removesuffix("_cases")  # figures named after the output: quadruped_cases.h5 -> quadruped_case1
        figures = [plot_case(out.parent / f"{name}_case{n}.png", case_file, i, res) for i, n in enumerate(numbers)]
        image_paths, note = [], ""
        if images:
            names = [[out.parent / f"{name}_case{n}_t{t:g}.png" for t in case_file.snapshot_s] for n in numbers]
            image_paths, note = render_snapshots(res["mj_model"], res["snapshot_qpos"], names,
                                                 titles=[[f"case {n}, t = {t:g} s" for t in case_file.snapshot_s]
                                                         for n in numbers])
        res["timings"]["wall_s"] = time.perf_counter() - t0
        write_cases_file(out, case_file, res, paper, agrees, attrs={"start_time": started, "simulator": res["simulator"]})
    rows = []
    for i, c in enumerate(case_file.cases):
        row = dataclasses.asdict(c) | {k: v[i].item() for k, v in metrics.items()}
        row |= {k: float(v[i]) for k, v in res["margins"].items()}
        row["status_name"] = STATUS_TABLE[int(metrics["status"][i])]
        row["agrees_with_paper"] = None if agrees[i] < 0 else bool(agrees[i])
        rows.append(row)
    return {"path": str(out), "rows": rows, "metrics": metrics, "margins": res["margins"], "timings": res["timings"],
            "device": res["device"],
            "simulator": res["simulator"], "figures": [str(p) for p in figures],
            "images": [str(p) for p in image_paths], "images_note": note, "case_file": case_file}


def precision_note(case_file: CaseFile, simulator: str) -> str:
    """One line when a verdict may be the simulator's, not the model's: hip servos on float32 MJX, whose case 2 of
    the identified model settles past the limit where float64 and MuJoCo C land it
    (docs/quadruped_identification.md); '' otherwise."""
    if simulator != "MJX (float32)" or not any(kp > 0 for kp in case_file.config.hip_servo_kp):
        return ""
    return ("note: hip servos on float32 MJX can turn a verdict near its edge (docs/quadruped_identification.md); "
            "check with --backend native (MuJoCo C, float64) or JAX_ENABLE_X64=1")


def format_case_table(result: dict[str, Any]) -> str:
    """The verdict table of `run_cases` as Markdown (one row per case): each rule's value with its margin (> 0:
    passes by that much, < 0: fails by that much); the deflection rule's columns only when the case file sets it."""
    cfg = result["case_file"].config
    t = get_robot(cfg.robot).threshold_values(cfg)
    deflection = t.get("max_peak_knee_deg", 180.0) < 180.0 or t.get("min_base_height_m", -1.0) > -1.0  # the rule is on
    head = ("| case | λ | Hz | delay ms | drop m | ours | paper | agree | status | settle s (margin) "
            "| final h m (margin) | final tilt ° (margin) | final knee ° (margin) | base clearance m (margin) |"
            + (" peak knee ° (margin) | lowest base m (margin) |" if deflection else ""))
    lines = [head, "|" + " --- |" * (head.count("|") - 1)]
    verdict = lambda v: "success" if v else "failure"
    pair = lambda value, margin, fmt: (f"{value:{fmt}} ({margin:+{fmt}})" if np.isfinite(value) else
                                       f"never ({margin:+{fmt}})" if np.isfinite(margin) else "never")
    for r in result["rows"]:
        paper = "—" if r["paper_success"] is None else verdict(r["paper_success"])
        agree = "—" if r["agrees_with_paper"] is None else ("yes" if r["agrees_with_paper"] else "**no**")
        cells = [pair(r["settling_time_s"], r["margin_settling_s"], ".2f"),
                 pair(r["final_height_m"], r["margin_final_height_m"], ".3f")]
        if "margin_tilt_deg" in r:
            cells += [pair(r["final_tilt_deg"], r["margin_tilt_deg"], ".1f"),
                      pair(r["final_knee_deg"], r["margin_knee_deg"], ".1f"),
                      pair(r["min_base_clearance_m"], r["margin_base_clearance_m"], ".3f")]
        if deflection:
            cells += [pair(r["peak_knee_deg"], r["margin_peak_knee_deg"], ".1f"),
                      pair(r["min_height_m"], r["margin_min_base_m"], ".3f")]
        lines.append(f"| {r['case']} | {r['lam']:.2f} | {r['freq_hz']:g} | {r['delay_ms']:g} | {r['drop_height_m']:g} "
                     f"| {verdict(r['viable'])} | {paper} | {agree} | {r['status_name']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def agreement_line(rows: list[dict[str, Any]]) -> str:
    """How many reported cases agree with the paper, beside what a model ignoring the physics would score: one that
    lands every case, and one that fails every case (a count means little until it beats both)."""
    reported = [r for r in rows if r["paper_success"] is not None]
    if not reported:
        return "agreement   no case of this file has a verdict of the paper's"
    n = len(reported)
    agree = sum(bool(r["agrees_with_paper"]) for r in reported)
    lands = sum(bool(r["paper_success"]) for r in reported)
    return (f"agreement   {agree} of {n} reported cases agree with the paper (baselines: every case lands {lands} "
            f"of {n}, every case fails {n - lands} of {n})")


CASE_INPUTS = {"k_total": ("Nm/rad", "total knee stiffness per knee (passive + active)"),
               "lam": ("1", "passive fraction of the knee stiffness"),
               "freq_hz": ("Hz", "control rate after rounding the period to whole physics steps"),
               "delay_s": ("s", "sensorimotor delay after rounding to whole physics steps"),
               "duty": ("1", "motor window as a fraction of the control period"),
               "drop_height_m": ("m", "base height above the floor at release")}


def write_cases_file(path: Path, case_file: CaseFile, res: dict[str, Any], paper: np.ndarray, agrees: np.ndarray,
                     attrs: dict[str, Any]) -> Path:
    """The cases file: a `case` axis (dimension scale), inputs, metrics, paper verdicts, trajectories, snapshots."""
    dt = case_file.config.timestep_s
    numbers = np.array([c.case for c in case_file.cases], np.int64)
    g = res["grid"]
    inputs = {"k_total": g.k_total.astype(np.float64), "lam": g.lam.astype(np.float64),
              "freq_hz": 1.0 / (g.period_steps * dt), "delay_s": g.delay_steps * dt,
              "duty": np.array([c.duty for c in case_file.cases]), "drop_height_m": g.drop_height_m.astype(np.float64)}

    def extra(fh):
        case_scale = fh["case"]
        codes = json.dumps({"1": "success", "0": "failure", "-1": "not reported"})
        for name, data, units, desc in [
            *[(k, v, *CASE_INPUTS[k]) for k, v in inputs.items()],
            ("paper_success", paper, "1", "the paper's verdict: 1 success, 0 failure, -1 not reported"),
            ("agrees_with_paper", agrees, "1", "our verdict (viable) equals the paper's: 1 yes, 0 no, -1 not reported"),
            *[(k, v, *get_robot(case_file.config.robot).MARGIN_UNITS[k]) for k, v in res.get("margins", {}).items()],
        ]:
            write_labelled(fh, name, data, [case_scale], units, desc,
                           attrs={"codes": codes} if name in ("paper_success", "agrees_with_paper") else None)
        n = res["base_height_m"].shape[1]
        t = write_scale(fh, "time_s", (np.arange(n) + 1) * dt, "s")
        for name, units, desc in [("base_height_m", "m", "base height at t_j = (j+1) dt"),
                                  ("pitch_deg", "deg", "base pitch (about y)"), ("roll_deg", "deg", "base roll (about x)")]:
            write_labelled(fh, name, res[name].astype(np.float32), [case_scale, t], units, desc, compress=True)
        st = write_scale(fh, "snapshot_time_s", np.array(case_file.snapshot_s), "s")
        qi = write_scale(fh, "qpos_index", np.arange(res["snapshot_qpos"].shape[-1]), "1")
        write_labelled(fh, "snapshot_qpos", res["snapshot_qpos"], [case_scale, st, qi],
                       "m, quaternion, rad (MuJoCo qpos of models/quadruped.xml)",
                       "qpos of the rollout at the snapshot times (replayed by MuJoCo C for the images)")

    all_attrs = {"device": res["device"], "timings": res["timings"], "n_cases": len(numbers),
                 "robot": case_file.config.robot, **attrs}
    path.parent.mkdir(parents=True, exist_ok=True)
    return write_gridded(path, FORMAT_CASES, {"case": numbers}, {"case": "1"}, res["metrics"],
                         metric_specs(get_robot(case_file.config.robot)), STATUS_TABLE, case_file.to_dict(), all_attrs,
                         extra=extra)


def read_cases_file(path: str | os.PathLike) -> dict[str, Any]:
    """Load a cases file into plain NumPy: every dataset, and the attributes (config decoded)."""
    with open_checked(path, fmt=FORMAT_CASES, what="an mjxsweep quadruped cases file") as fh:
        data = {k: fh[k][...] for k in fh}
        attrs = decoded_attrs(fh)
        return {"data": data, "attrs": attrs, "config": json.loads(attrs["config"])}


# ---------------------------------------------------------------------------------------------------- figures


def plot_case(path: Path, case_file: CaseFile, i: int, res: dict[str, Any], fig: Figure | None = None) -> Path:
    """Base height and pitch/roll of case i over the run, with the verdict in the title."""
    c, crit = case_file.cases[i], case_file.config
    m = {k: v[i] for k, v in res["metrics"].items()}
    h, pitch, roll = res["base_height_m"][i], res["pitch_deg"][i], res["roll_deg"][i]
    t = (np.arange(h.shape[0]) + 1) * crit.timestep_s
    fig = fig if fig is not None else Figure(figsize=(7.5, 5.0), layout="constrained")
    ax1, ax2 = fig.subplots(2, 1, sharex=True)
    ax1.plot(t, h, color="k", lw=1.0)
    ax1.axhline(crit.min_final_height_m, color="crimson", ls="--", lw=0.8, label="min final height")
    if np.isfinite(m["final_height_m"]):
        ax1.axhspan(m["final_height_m"] - crit.settle_band_m, m["final_height_m"] + crit.settle_band_m,
                    color="tab:green", alpha=0.25, label="settling band")
    if np.isfinite(m["settling_time_s"]):
        ax1.axvline(m["settling_time_s"], color="tab:green", lw=0.8)
    ax1.set_ylabel("base height (m)")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, pitch, lw=1.0, label="pitch")
    ax2.plot(t, np.degrees(np.unwrap(np.radians(roll))), lw=1.0, label="roll")  # unwrapped: an upturned base reads 180°
    ax2.axhspan(-crit.max_final_tilt_deg, crit.max_final_tilt_deg, color="tab:green", alpha=0.15)
    ax2.set_ylabel("angle (deg)")
    ax2.set_xlabel("time since release (s)")
    ax2.legend(loc="upper right", fontsize=8)
    verdict = "success" if m["viable"] else f"failure ({STATUS_TABLE[int(m['status'])].replace('_', ' ')})"
    paper = "" if c.paper_success is None else f"; paper: {'success' if c.paper_success else 'failure'}"
    fig.suptitle(f"case {c.case}: K = {c.k_total:g} Nm/rad, λ = {c.lam:g}, {c.freq_hz:g} Hz, {c.delay_ms:g} ms, "
                 f"drop {c.drop_height_m:g} m — ours: {verdict}{paper}", fontsize=9)
    write_figure(fig, path, dpi=110)
    return path


# ------------------------------------------------------------------------------------------------- rendering

GL_BACKENDS = ("egl", "osmesa")


def render_snapshots(mj_model: mujoco.MjModel, qpos: np.ndarray, paths: list[list[Path]],
                     titles: list[list[str]] | None = None, *, width: int = 640, height: int = 480,
                     timeout_s: float = 300.0) -> tuple[list[Path], str]:
    """Render qpos snapshots (cases, snapshots, nq) with MuJoCo's offscreen renderer, one PNG per entry of `paths`.

    MuJoCo picks its GL backend when it is imported, so rendering runs in a child Python with MUJOCO_GL set
    (the user's MUJOCO_GL first, then egl, then osmesa); this process's environment is left alone. Returns the
    written paths and '' — or no paths and a one-line reason when no backend works.
    """
    tried = [os.environ["MUJOCO_GL"]] if os.environ.get("MUJOCO_GL") else []
    tried += [b for b in GL_BACKENDS if b not in tried]
    reasons = []
    with tempfile.TemporaryDirectory() as tmp:
        xml = Path(tmp) / "model.mjb"
        mujoco.mj_saveModel(mj_model, str(xml), None)
        job = Path(tmp) / "job.npz"
        flat_paths = [str(p) for row in paths for p in row]
        flat_titles = [t for row in titles for t in row] if titles else [""] * len(flat_paths)
        np.savez(job, qpos=np.asarray(qpos, np.float64).reshape(-1, qpos.shape[-1]), model=str(xml),
                 paths=np.array(flat_paths), titles=np.array(flat_titles), size=np.array([width, height]))
        for backend in tried:
            env = {**os.environ, "MUJOCO_GL": backend}
            if backend in ("egl", "osmesa"):
                env["PYOPENGL_PLATFORM"] = backend
            try:
                proc = subprocess.run([sys.executable, "-c", "import sys; from mjxsweep.studies.cases import _render_job; "
                                       "_render_job(sys.argv[1])", str(job)], env=env, capture_output=True, text=True,
                                      timeout=timeout_s)
            except subprocess.TimeoutExpired:
                reasons.append(f"{backend}: timed out")
                continue
            if proc.returncode == 0 and all(Path(p).is_file() for p in flat_paths):
                return [Path(p) for p in flat_paths], ""
            last = (proc.stderr.strip().splitlines() or ["exit status %d" % proc.returncode])[-1]
            reasons.append(f"{backend}: {last[:160]}")
    return [], "images skipped: no offscreen GL backend works (" + "; ".join(reasons) + ")"


def _render_job(job_path: str) -> None:
    """Child-process entry of `render_snapshots` (MUJOCO_GL is already set in its environment)."""
    job = np.load(job_path)
    m = mujoco.MjModel.from_binary_path(str(job["model"]))
    d = mujoco.MjData(m)
    width, height = (int(x) for x in job["size"])
    renderer = mujoco.Renderer(m, height=height, width=width)
    try:
        for q, path, title in zip(job["qpos"], job["paths"], job["titles"]):
            d.qpos[:] = q
            mujoco.mj_forward(m, d)
            renderer.update_scene(d, camera="side")
            img = renderer.render()
            fig = Figure(figsize=(width / 100, height / 100 + 0.3), dpi=100)
            ax = fig.add_axes((0, 0, 1, height / (height + 30)))
            ax.imshow(img)
            ax.set_axis_off()
            fig.suptitle(str(title), fontsize=10, y=0.995)
            write_figure(fig, str(path), dpi=100)
    finally:
        renderer.close()
    sys.stdout.flush()
    os._exit(0)  # skip interpreter teardown: some EGL drivers raise while freeing the context at exit
