"""Command line: `mjxsweep sweep | boundary | quadruped | identify | sensitivity | scaling | merge | plot | calibrate
| bench | compare | analyze`. Device flags and process-wide JAX settings live here only."""

from __future__ import annotations

import argparse
import io
import json
import math
import os
import signal
import sys
import tempfile
import warnings
from pathlib import Path
from typing import Any

import jax
import numpy as np

from ..analysis import pendulum as an
from ..analysis.report import PAPER_DELAY_S, PAPER_DUTY, PAPER_FREQ_HZ, PAPER_LAM, run_analysis, scalar_report
from ..engine.bench import check_bench, format_table, run_bench
from ..studies import scaling as sc
from ..studies.sensitivity import alternatives, check_sensitivity, format_table as format_sensitivity, \
    json_summary as sensitivity_json, run_sensitivity
from ..studies.boundary import DEFAULT_SPLIT, dry_run as boundary_dry_run, format_summary as boundary_summary, \
    is_boundary_file, make_search, run_boundary
from ..studies.boundary_plots import plot_boundary_file
from ..studies.calibration import calibrate_rest_angle
from ..storage.chunkstore import partial_dir
from ..studies.cases import agreement_line, format_case_table, load_cases, precision_note, run_cases
from ..studies.identify import best_combinations, check_map_axes, load_spec, run_identification, summary
from ..studies.compare import format_table as format_compare, json_report as compare_json, run_compare, source_mode
from ..core.config import JITTER_DISTS, MODEL_AXES, PRESETS, SPREADS, STOCHASTIC_KEYS, ConfigError, MjxsweepError, \
    load_toml, parse_spec
from ..core.samples import reaches
from ..core.grid import flat_grid
from ..core.metrics import STATUS_TABLE
from ..plots.maps import analytic_overlay, plot_file
from ..robots import ROBOTS, robot_config
from .signals import Stopped, install_stop_handlers
from ..storage.lock import OutputLock
from ..storage.results import (StorageError, check_writable, config_digest, merge_shards, read_results,
                               write_bytes_atomic)
from ..engine import dry_run_report, run_to_file, select, viable_share
from ..engine.plan import check_plan_memory

AXIS_FLAGS = {"lam": "--lam", "delay_ms": "--delay-ms", "freq_hz": "--freq-hz", "duty": "--duty",
              "drop_height_m": "--drop-height-m", "k_total": "--k-total",
              **{name: "--" + name.replace("_", "-") for name in MODEL_AXES}}


AXIS_HELP = {  # the axes' flags: --lam, --delay-ms, ... (a SPEC is a list 0,0.5,1 or start:stop:step)
    "lam": "passive ratio λ in [0, 1] (default 0:1:0.05)",
    "delay_ms": "sensorimotor delay in ms (default 0:70:5)",
    "freq_hz": "control frequency in Hz, at most the physics rate (default 20,50,100,250,1000)",
    "duty": "duty cycle as a fraction in (0, 1] (default 0.25,0.5,1)",
    "drop_height_m": "height at release in m (leg 0.425, quadruped 1.0); several values add a grid dimension",
    "k_total": "total knee stiffness per knee in Nm/rad (default 1.6717); several values add a grid dimension",
}


def _add_axis_flags(p: argparse.ArgumentParser, names: tuple[str, ...]) -> None:
    for name in names:
        p.add_argument(AXIS_FLAGS[name], metavar="SPEC", help=AXIS_HELP[name] + "; SPEC: a list 0,0.5,1 or "
                       "start:stop:step")


def _add_sweep_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--model", choices=tuple(ROBOTS), default=None,
                   help="the robot (default: the config file's `robot`, else the leg); its defaults (duration, rest "
                        "angle, criteria) apply before --config and the flags")
    p.add_argument("--preset", choices=("paper", "dense", "hardware"), default="paper",
                   help="named grid: the paper's 4725 configurations, 'dense' (λ 0.01 × 1 ms × 15 rates × 10 duties "
                        "= 1 075 650), or 'hardware' (the paper's hardware grid: λ 0, 0.37, 0.67, 1 × delays 0, 10, 20, "
                        "30, 50 ms × 10, 100, 1000 Hz × duty 1 = 60); --config and flags override it")
    p.add_argument("--config", metavar="FILE.toml", help="TOML file with any config keys (lam, delay_ms, freq_hz, duty, "
                   "duration_s, robot, ...); flags override it")
    _add_axis_flags(p, ("lam", "delay_ms", "freq_hz", "duty", "drop_height_m", "k_total"))
    for name, (_, _, allowed) in MODEL_AXES.items():
        p.add_argument("--" + name.replace("_", "-"), metavar="SPEC", help=f"model option ({allowed}); several values "
                       "add a grid dimension (docs/quadruped_identification.md)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time after release in s (leg 2, quadruped 10)")
    loop = "stochastic loop (docs/robustness.md; off by default)"
    p.add_argument("--delay-jitter-ms", type=float, metavar="MS", help=f"{loop}: per-sample delay jitter, the uniform "
                   "half-width or the normal σ, in ms (whole steps)")
    p.add_argument("--jitter-dist", choices=JITTER_DISTS, help=f"{loop}: the jitter's distribution (default uniform; "
                   "normal is truncated at 3σ)")
    p.add_argument("--sensor-noise-deg", type=float, metavar="DEG", help=f"{loop}: σ of the noise on the sampled knee "
                   "angle, degrees")
    p.add_argument("--encoder-resolution-deg", type=float, metavar="DEG", help=f"{loop}: round the sampled angle to "
                   "this, degrees")
    p.add_argument("--command-loss", type=float, metavar="P", help=f"{loop}: probability that a command is lost (the "
                   "last one is held)")
    p.add_argument("--seed", type=int, metavar="S", help=f"{loop}: the seed of every cell's draws (default 0)")
    what = {"mass_spread": "every body's mass and inertia", "k_total_spread": "K_total (the spring and the motor's "
            "gain; λ kept)", "knee_rest_spread": "the spring's rest angle q_d", "damping_spread": "every joint's damping"}
    for key in SPREADS:
        p.add_argument("--" + key.replace("_", "-"), type=float, metavar="SIGMA", help=f"model spread: relative σ of "
                       f"{what[key]}, drawn once per drop (normal, truncated at 3σ; 0 .. 0.3)")
    p.add_argument("--samples", type=int, metavar="N", help="independently drawn drops per cell (default 1); N > 1 adds "
                   "the outermost dimension `sample` and the per-cell p_viable, its Wilson interval and the settling "
                   "quantiles to the file")
    p.add_argument("--chunk", type=int, metavar="N", help="configurations per device call (default: automatic)")
    p.add_argument("--max-configs", type=int, metavar="N", help="refuse a grid of more configurations than this "
                   "before anything is allocated (default 1e8)")


def _flag(*names: str, **kw) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(add_help=False)
    p.add_argument(*names, **kw)
    return p


def _shared_flags() -> dict[str, argparse.ArgumentParser]:
    """The flags several subcommands share, as argparse parent parsers: each means the same everywhere."""
    device = _flag("--device", choices=("cpu", "gpu"), help="JAX device (default: the GPU when JAX sees one)")
    machine = argparse.ArgumentParser(add_help=False, parents=[device])
    machine.add_argument("--backend", choices=("auto", "mjx", "native", "pybullet"), default="auto",
                         help="simulator: MJX (JAX; GPU or CPU; float32 unless JAX_ENABLE_X64=1), native MuJoCo C "
                              "(CPU, threads, float64) or pybullet (the paper's engine; CPU; the bench extra); auto = the fastest measured for the device (native on a CPU, "
                              "mjx on a GPU)")
    return {
        "device": device, "machine": machine,
        "force": _flag("--force", action="store_true", help="overwrite an existing output file (and discard an "
                       "interrupted run's OUT.partial/)"),
        "resume": _flag("--resume", action="store_true", help="continue an interrupted run from what OUT.partial/ "
                        "keeps (its finished chunks or batches)"),
        "quiet": _flag("--quiet", action="store_true", help="no progress bars"),
        "no_plots": _flag("--no-plots", action="store_true", help="skip the figures"),
        "dry_run": _flag("--dry-run", action="store_true", help="print the work (configurations, simulations, "
                         "memory) and a time estimate; run nothing"),
        "json": _flag("--json", nargs="?", const="-", metavar="PATH", help="the result as JSON: a bare --json "
                      "prints it instead of the report; --json PATH writes it to PATH as well as printing the report"),
    }


def _check_json(args: argparse.Namespace, force: bool = True) -> None:
    """A --json PATH that cannot be written fails now, before anything compiles."""
    if args.json not in (None, "-"):
        check_writable(Path(args.json), force=force, field="json")


def _print_result(args: argparse.Namespace, report: str, data: Any) -> None:
    """The report on stdout, or (bare --json) the JSON instead, on one line; --json PATH also writes the JSON there
    (indented)."""
    if args.json == "-":
        print(json.dumps(data, default=str))
        return
    text = json.dumps(data, indent=2, default=str)
    print(report)
    if args.json:
        path = write_bytes_atomic(Path(args.json), (text + "\n").encode(), field="json")
        print(f"json        {path}")


def _config_from_args(args: argparse.Namespace):
    overrides = dict(PRESETS[args.preset])
    overrides.update(load_toml(args.config) if args.config else {})
    for key in AXIS_FLAGS:
        text = getattr(args, key)
        if text is not None:
            overrides[key] = parse_spec(key, text)
    if args.duration is not None:
        overrides["duration_s"] = args.duration
    for key in STOCHASTIC_KEYS:
        if getattr(args, key, None) is not None:
            overrides[key] = getattr(args, key)
    if args.chunk is not None:
        overrides["chunk"] = args.chunk
    if args.max_configs is not None:
        overrides["max_configs"] = args.max_configs
    return robot_config(overrides, args.model)


def _summary(result, shard: tuple[int, int] | None) -> str:
    cfg, p = result.config, result.provenance
    t = p.timings
    n_run = result.metrics["status"].size
    n_sim = int(t.get("n_simulated", n_run))
    lines = [
        f"grid        {' x '.join(map(str, cfg.grid_shape))} = {cfg.n_configs} configurations, "
        f"{cfg.duration_s:g} s at {cfg.timestep_s * 1e3:g} ms ({cfg.n_steps} steps)"
        + (f"; shard {shard[0]}/{shard[1]}: {n_run} of them" if shard else ""),
        f"device      {p.device}, backend {p.backend}, chunk {p.chunk_size} x {p.n_chunks}",
        f"compile     {t.get('compile_s', 0.0):.2f} s",
        f"run         {t.get('run_s', 0.0):.2f} s  ({n_sim} simulations for {n_run} configurations: "
        f"{n_sim * cfg.n_steps / max(t.get('run_s', 1e-9), 1e-9):.3g} simulated configuration-steps/s)",
        f"output      {result.path}",
    ]
    counts = np.bincount(np.asarray(result.metrics["status"], int), minlength=4)
    status = "status      " + ", ".join(f"{STATUS_TABLE[c].replace('_', ' ')} {n}" for c, n in enumerate(counts)
                                        if n or c < 4)
    if shard:
        lines.append(status)
        return "\n".join(lines)
    if result.dims[:1] == ("sample",):
        p = result.probabilities()["p_viable"]
        lines.append(f"samples     {result.shape[0]} drops per cell: P(viable) >= 0.95 in {int(reaches(p, 0.95).sum())} of "
                     f"{p.size} cells, mean P(viable) {p.mean():.1%} (the file holds p_viable and its interval)")
    lines.append("viable share (rows: duty, columns: frequency in Hz)")
    share = viable_share(cfg, result.metrics["viable"])
    lines.append("  duty " + "".join(f"{f:>9g}" for f in cfg.freq_hz))
    for j, d in enumerate(cfg.duty):
        lines.append(f"  {d:4.0%} " + "".join(f"{share[i, j]:9.1%}" for i in range(len(cfg.freq_hz))))
    lines.append(status)
    return "\n".join(lines)


def cmd_sweep(args: argparse.Namespace) -> int:
    config = _config_from_args(args)
    args.out = args.out or f"outputs/{config.robot}_sweep.h5"
    if args.resume and Path(args.out).is_file() and not partial_dir(Path(args.out)).exists():
        theirs = None if args.shard else read_results(args.out)["attrs"].get("config_digest")  # foreign: an error
        if not args.shard and theirs != config_digest(config):
            raise StorageError(f"resume: {args.out} is a finished file of another config ({theirs} != "
                               f"{config_digest(config)}); pass --force to replace it")
        print(f"resume: {args.out} is complete; nothing to do")
        return 0
    check_plan_memory(config.n_configs)  # before the grid is expanded, even for its warnings
    flat_grid(config)  # rounding warnings (delays, periods) now, before anything compiles
    shard = _parse_shard(args.shard)
    if not args.dry_run:
        check_writable(Path(args.out), force=args.force or args.resume)  # before any compile
    _setup_jax(args.device)
    if args.dry_run:
        print(dry_run_report(config, device=args.device, backend=args.backend, n_devices=args.n_devices, shard=shard,
                             dedupe=not args.no_dedupe))
        return 0
    result = run_to_file(config, args.out, device=args.device, backend=args.backend, resume=args.resume,
                         force=args.force, progress=not args.quiet, n_devices=args.n_devices, shard=shard,
                         dedupe=not args.no_dedupe, stop_requested=args.stop_requested)
    print(_summary(result, shard))
    if not args.no_plots and shard is None:
        for p in plot_file(result.path):
            print(f"figure      {p}")
    return 0


def cmd_boundary(args: argparse.Namespace) -> int:
    config = _config_from_args(args)
    search = make_search(config, along=args.along, tol=args.tol, prescan=args.prescan,
                         split=args.split, p=args.p)  # before anything compiles
    args.out = args.out or f"outputs/{config.robot}_boundary.h5"
    flat_grid(search.columns)  # rounding warnings (delays, periods) now
    if not args.dry_run:
        check_writable(Path(args.out), force=args.force or args.resume)
    _setup_jax(args.device)
    if args.dry_run:
        print(boundary_dry_run(search, device=args.device, backend=args.backend))
        return 0
    result = run_boundary(search, args.out, device=args.device, backend=args.backend, progress=not args.quiet,
                          force=args.force, resume=args.resume)
    print(boundary_summary(result))
    if not args.no_plots:
        for p in plot_boundary_file(result["path"]):
            print(f"figure      {p}")
    return 0


def cmd_sensitivity(args: argparse.Namespace) -> int:
    config = _config_from_args(args)
    check_sensitivity(config)
    _check_json(args, force=args.force)
    _setup_jax(args.device)
    if args.dry_run:
        print(f"sensitivity {len(alternatives(config, calibrate=False)) + 1} sweeps of this grid (the baseline and each reading)\n"
              + dry_run_report(config, device=args.device, backend=args.backend))
        return 0
    result = run_sensitivity(config, device=args.device, backend=args.backend,
                             progress=not (args.quiet or args.json == "-"))
    _print_result(args, format_sensitivity(result), sensitivity_json(result))
    return 0


def cmd_quadruped(args: argparse.Namespace) -> int:
    check_writable(Path(args.out), force=args.force)
    case_file = load_cases(args.cases)  # validated before anything compiles
    _setup_jax(args.device)
    if args.dry_run:
        cfg = case_file.config
        print(f"quadruped   {len(case_file.cases)} cases of {cfg.duration_s:g} s at {cfg.timestep_s * 1e3:g} ms "
              f"({cfg.n_steps} steps each) from {case_file.path or 'the shipped cases'}\n"
              f"device      {select(args.device, args.backend).description}")
        return 0
    result = run_cases(case_file, args.out, images=not args.no_images, device=args.device, force=args.force,
                       backend=args.backend)
    print(f"{result['simulator']} on {result['device']}")
    print(format_case_table(result))
    print(agreement_line(result["rows"]))
    if note := precision_note(case_file, result["simulator"]):
        print(note)
    if result.get("images_note"):
        print(result["images_note"])
    return 0


def cmd_identify(args: argparse.Namespace) -> int:
    check_writable(Path(args.out), force=args.force or args.resume)
    models = [str(Path(m).resolve()) if Path(m).is_file() else m for m in args.models.split(",")] if args.models \
        else None  # a path from here, else a shipped name
    spec = load_spec(args.spec, duration_s=args.duration, models=models)  # validated before anything compiles
    map_axes = tuple(args.map.split(",")) if args.map else None
    check_map_axes(spec, map_axes)
    _check_json(args, force=args.force)
    if args.json != "-":
        print(f"identify: {spec.n_combinations} combinations x {len(spec.cases.cases)} cases = "
              f"{spec.n_combinations * len(spec.cases.cases)} drops of {spec.duration_s:g} s", flush=True)
    _setup_jax(args.device)
    if args.dry_run:
        return 0
    result = run_identification(spec, args.out, device=args.device, backend=args.backend,
                                progress=not (args.quiet or args.json == "-"), force=args.force, resume=args.resume,
                                map_axes=map_axes, leg=not args.no_leg)
    s = summary(result)
    data = {"path": result["path"], "figure": result["figure"], "timings": result["timings"],
            "device": result["device"], **{k: s[k] for k in ("n_combinations", "n_full", "n_full_admissible",
                                                             "histogram")},
            "best": best_combinations(result, 5, admissible_only=True)}
    _print_result(args, f"{result['report']}\nwrote {result['path']} and {result['figure']}", data)
    return 0


def cmd_scaling(args: argparse.Namespace) -> int:

    masses = sc.parse_masses(args.mass_kg) if args.mass_kg else sc.DEFAULT_MASSES_KG
    if not args.sweep:
        used = [f for f, v in (("--freq-hz", args.freq_hz), ("--duty", args.duty), ("--tol", args.tol),
                               ("--prescan", args.prescan), ("--out", args.out), ("--resume", args.resume))
                if v not in (None, False)]
        if used:
            raise ConfigError(f"sweep: {', '.join(used)} {'applies' if len(used) == 1 else 'apply'} only with --sweep")
        _check_json(args, force=args.force)
        if args.dry_run:
            print(f"scaling     the animal delay of {len(masses)} masses (no simulation; --sweep searches λ*)")
            return 0
        _print_result(args, sc.format_delay_table(masses), sc.delay_table(masses))
        return 0
    axes = {k: parse_spec(k, getattr(args, k)) for k in ("freq_hz", "duty") if getattr(args, k)}
    knobs = {k: getattr(args, k) for k in ("tol", "prescan") if getattr(args, k) is not None}
    if args.dry_run:  # the models are made and checked in a folder that is removed again: a dry run writes nothing
        if args.model_dir:
            check_writable(Path(args.model_dir) / "leg.xml", force=True, field="model_dir")
        with tempfile.TemporaryDirectory() as folder:
            spec = sc.make_scaling(masses, **axes, **knobs, model_dir=folder)
        _check_json(args, force=args.force)
        print(f"scaling     {len(spec['masses'])} masses x {len(spec['freq_hz'])} rates x {len(spec['duty'])} duties: "
              f"one boundary search per mass (tol {spec['tol']:g}, pre-scan {spec['prescan']})")
        return 0
    spec = sc.make_scaling(masses, **axes, **knobs, model_dir=args.model_dir)  # validated before anything compiles
    out = args.out or "outputs/scaling.h5"
    check_writable(Path(out), force=args.force or args.resume)
    _check_json(args, force=args.force)
    _setup_jax(args.device)
    result = sc.run_scaling(spec, out, device=args.device, backend=args.backend,
                            progress=not (args.quiet or args.json == "-"), force=args.force, resume=args.resume)
    figure = None if args.no_plots else str(sc.plot_scaling_file(result["path"]))
    _print_result(args, sc.summary_table(result) + (f"\nfigure      {figure}" if figure else ""),
                  sc.summary_json(result) | {"figure": figure})
    return 0


def _parse_shard(text: str | None) -> tuple[int, int] | None:
    if text is None:
        return None
    try:
        i, n = (int(x) for x in text.split("/"))
    except ValueError:
        raise ConfigError(f"shard: {text!r} is not of the form i/N (e.g. 0/4)") from None
    return i, n


def cmd_merge(args: argparse.Namespace) -> int:
    path = merge_shards(args.shards, args.out, force=args.force)
    print(f"merged {len(args.shards)} shards into {path}")
    if not args.no_plots:
        for p in plot_file(path):
            print(f"figure      {p}")
    return 0


def cmd_plot(args: argparse.Namespace) -> int:
    if is_boundary_file(args.file):
        for p in plot_boundary_file(args.file, args.out_dir, over=args.over, overlay=not args.no_overlay):
            print(p)
        return 0
    if args.over:
        raise ConfigError("over: only a boundary file is drawn over a sweep's maps")
    for p in plot_file(args.file, args.out_dir, overlay=not args.no_overlay):
        print(p)
    if not args.no_overlay:
        for rep in analytic_overlay(read_results(args.file))[1]:
            print(f"analytic '{rep['criterion']}' verdict agrees with the simulation in {rep['share']:.1%} of "
                  f"{rep['cells']} cells (simulated viable but analytic not: {rep['sim_viable_analytic_unstable']}, "
                  f"analytic viable but simulated failed: {rep['analytic_viable_sim_failed']})")
    return 0


def cmd_calibrate(args: argparse.Namespace) -> int:
    res = calibrate_rest_angle(target_compression=args.target)
    print(json.dumps(res, indent=2))
    return 0


def cmd_analyze(args: argparse.Namespace) -> int:
    try:
        return _analyze(args)
    except np.linalg.LinAlgError as err:  # a plant within the ranges whose matrices still overflow at this dt
        raise ConfigError(f"params: the pendulum (--inertia, --damping, --k-total, --mgl, --length) cannot be "
                          f"discretised at dt = {args.dt:g} s ({err}); use a smaller --dt or other parameters") from None


def _analyze(args: argparse.Namespace) -> int:
    base = an.PendulumParams.paper(length_m=args.length)
    params = an.PendulumParams(inertia=args.inertia if args.inertia is not None else base.inertia,
                               damping=args.damping, k_total=args.k_total,
                               mgl=args.mgl if args.mgl is not None else base.mgl)
    at = {k: getattr(args, k + "_value") for k in AT_DEFAULTS}
    _check_json(args, force=args.force)
    lines = lambda rep: "\n".join(f"{k:32s} {v}" for k, v in rep.items())
    if args.point or any(v is not None for v in at.values()):
        at = {k: AT_DEFAULTS[k] if v is None else v for k, v in at.items()}
        rep = scalar_report(params, at["lam"], at["delay_ms"] * 1e-3, at["freq_hz"], at["duty"], dt=args.dt)
        _print_result(args, lines(rep), rep | {"params": vars(params)})
        return 0
    axes = {k: (None if getattr(args, k) is None else parse_spec(k, getattr(args, k)))
            for k in ("lam", "delay_ms", "freq_hz", "duty")}
    out = Path(args.out_dir) / "analysis.h5"
    check_writable(out, force=args.force, field="out_dir")
    if args.dry_run:
        cells = np.prod([len(v if v is not None else paper) for v, paper in zip(axes.values(), PAPER_AXES)])
        print(f"analyze     {cells} cells (λ × delay × rate × duty) into {out} and four figures beside it")
        return 0
    with OutputLock(out):  # one writer for analysis.h5 and its figures; checked again under the lock
        check_writable(out, force=args.force, field="out_dir")
        rep = run_analysis(args.out_dir, params, lam=axes["lam"],
                           delay_s=None if axes["delay_ms"] is None else tuple(d * 1e-3 for d in axes["delay_ms"]),
                           freq_hz=axes["freq_hz"], duty=axes["duty"], dt=args.dt)
        _print_result(args, lines(rep), rep)  # --json PATH too, before another analyze may start
    return 0


def _whole(field: str, values) -> list[int]:
    """Whole numbers, or one ConfigError naming `field`."""
    bad = [v for v in values if not math.isfinite(v) or v != int(v)]
    if bad:
        raise ConfigError(f"{field}: {bad[0]!r} is not a whole number")
    return [int(v) for v in values]


def cmd_bench(args: argparse.Namespace) -> int:
    _check_json(args, force=args.force)
    batches = _whole("batch", parse_spec("batch", args.batch))
    native_batches = _whole("native_batch", parse_spec("native_batch", args.native_batch)) if args.native_batch else []
    config = check_bench(batches, args.duration, args.repeats, args.native, native_batches, args.pybullet, args.chunk,
                         args.model)
    _setup_jax(args.device)
    if args.dry_run:
        print(f"bench       MJX batches {', '.join(map(str, batches))}"
              + (f", MuJoCo C batches {', '.join(map(str, native_batches))}" if native_batches else "")
              + f" of {config.duration_s:g} s ({config.n_steps} steps), {args.repeats} timed runs each; serial "
              f"baselines: MuJoCo C {args.native}, PyBullet {args.pybullet} configurations")
        return 0
    result = run_bench(batches, duration_s=args.duration, device=args.device, repeats=args.repeats,
                       native_configs=args.native, native_batches=native_batches, pybullet_configs=args.pybullet,
                       chunk=args.chunk, robot=args.model)
    _print_result(args, format_table(result), result)
    return 0


def cmd_compare(args: argparse.Namespace) -> int:

    plot = None if args.no_plot else args.plot or ("outputs/compare.png" if source_mode(args.measured) == "csv"
                                                   else "outputs/compare_map.png")
    _setup_jax(args.device)
    res = run_compare(args.measured, {"lam": args.lam, "freq_hz": args.freq_hz, "delay_ms": args.delay_ms,
                                      "duty": args.duty}, offset_s=args.offset, align=args.align, plot_path=plot,
                      json_path=None if args.json == "-" else args.json, csv_path=args.csv,
                      backend=args.backend, device=args.device, force=args.force)
    print(json.dumps(compare_json(res)) if args.json == "-" else format_compare(res))
    return 0


def _check_environment() -> None:
    """Settings read from the environment by the libraries the CLI drives fail here, with one line, rather than in
    the middle of a run (tqdm reads TQDM_* as its defaults: TQDM_MININTERVAL=x broke the first progress bar)."""
    names = sorted(k for k in os.environ if k.startswith("TQDM_"))
    if names:
        from tqdm import tqdm

        try:
            for _ in tqdm(range(2), file=io.StringIO()):
                pass
        except (TypeError, ValueError) as err:
            raise ConfigError(f"environment: {', '.join(f'{k}={os.environ[k]!r}' for k in names)} is not what tqdm "
                              f"accepts ({err})") from None


def _setup_jax(device: str | None) -> None:
    """Process-wide JAX settings belong to the CLI: platform choice, GPU memory preallocation and the persistent
    compilation cache (read when the backend starts, so this runs before the first JAX call)."""
    if device == "cpu" and "JAX_PLATFORMS" not in os.environ:
        jax.config.update("jax_platforms", "cpu")
    # A GPU allocates on demand instead of reserving 75 % of its memory at the first transfer, which took 0.9 s on
    # an H100 (a paper-grid rerun's compile 2.35 -> 1.46 s; run times unchanged; BENCHMARKS.md). The allocator's
    # limit, which the chunk size is planned from, stays the same. An explicit setting wins.
    os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")  # read when the GPU client starts

    cache = os.environ.get("MJXSWEEP_CACHE_DIR", str(Path.home() / ".cache" / "mjxsweep" / "jax"))
    if cache and cache.lower() != "off":
        jax.config.update("jax_compilation_cache_dir", cache)
        # every program, however quick to compile: a rerun then compiles nothing (the sweep's summary program
        # compiles in < 1 s, JAX's default threshold; caching it took a CPU rerun from 0.78 s to 0.60 s)
        jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)
        jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Shows a flag's default only when it has one (no "(default: None)" or "(default: False)")."""

    def _get_help_string(self, action):
        if action.default in (None, False) or action.default is argparse.SUPPRESS or "%(default)" in (action.help or ""):
            return action.help
        return super()._get_help_string(action)


PAPER_AXES = (PAPER_LAM, PAPER_DELAY_S, PAPER_FREQ_HZ, PAPER_DUTY)  # analyze's default grid
AT_DEFAULTS = {"lam": 0.0, "delay_ms": 20.0, "freq_hz": 1000.0, "duty": 1.0}  # analyze --point


class _Parser(argparse.ArgumentParser):
    """A usage error is one line, like every other refused input (argparse prints the usage first)."""

    def error(self, message: str):
        self.exit(2, f"mjxsweep: error: {message} (see `{self.prog} --help`)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="mjxsweep", description="Drop-landing sweeps of hybrid-compliant legs on MuJoCo MJX.")
    sub = parser.add_subparsers(dest="command", required=True)
    f = _shared_flags()

    def add(name: str, help: str, *shared: str, out: tuple[str | None, str] | None = None, **kw):
        """A subcommand with the shared flags named, and --out: (its default, the rest of its help)."""
        parents = [f[k] for k in shared]
        if out is not None:
            parents.append(_flag("--out", default=out[0], metavar="FILE.h5", help="HDF5 output path" + out[1]))
        return sub.add_parser(name, help=help, parents=parents, formatter_class=_Help, **kw)

    p = add("sweep", "run the λ × delay × frequency × duty (× drop height × K_total) grid of a robot", "machine",
            "force", "resume", "no_plots", "quiet", "dry_run", out=(None, " (default outputs/ROBOT_sweep.h5)"))
    _add_sweep_args(p)
    p.add_argument("--no-dedupe", action="store_true", help="simulate every configuration, also those identical to "
                   "their neighbour (same λ and whole-step delay, period and motor window; any of them at λ = 1)")
    p.add_argument("--shard", metavar="i/N", help="compute only shard i of N of the grid (0-based) into OUT; join the "
                   "shard files with `mjxsweep merge`")
    p.add_argument("--n-devices", type=int, metavar="N", help="shard each chunk over the first N devices of the "
                   "platform (default: all visible)")
    p.set_defaults(func=cmd_sweep)
    p = add("boundary", "find the stability boundary per column: the smallest λ from which the robot lands (or the "
            "largest delay up to which it lands), by pre-scan and batched refinement", "machine", "force", "resume",
            "no_plots", "quiet", "dry_run", out=(None, " (default outputs/ROBOT_boundary.h5)"))
    _add_sweep_args(p)
    p.add_argument("--along", choices=("lam", "delay"), default="lam", help="the axis searched; its config values "
                   "give the range (their min .. max), the other axes the columns")
    p.add_argument("--tol", type=float, default=None, help="bracket width at which the search stops: λ (default "
                   "0.001), or ms for --along delay (default and minimum: one physics step)")
    p.add_argument("--prescan", type=int, default=11, help="evenly spaced values per column before the rounds; a "
                   "pre-scan cannot see an island narrower than its step (docs)")
    p.add_argument("--split", type=int, default=DEFAULT_SPLIT, help="parts each round splits every bracket into "
                   "(split - 1 simulations per bracket and round; 2: bisection); larger: fewer, larger batches")
    p.add_argument("--p", type=float, default=0.95, help="with --samples N > 1: the boundary of P(viable) >= P "
                   "(λ*_p), with its 95 %% interval from the bracket decisions of the Wilson interval's ends "
                   "(default 0.95)")
    p.set_defaults(func=cmd_boundary)
    p = add("sensitivity", "rerun the leg's grid under each reading of what the paper leaves unstated (settling band "
            "and origin, calibration, torque bound, one-way spring): changed cells, claims", "machine", "json", "quiet",
            "force", "dry_run")
    _add_sweep_args(p)
    p.set_defaults(func=cmd_sensitivity)
    p = add("quadruped", "the paper's seven quadruped drop cases (verdicts vs the paper, figures, snapshots)",
            "machine", "force", "dry_run", out=("outputs/quadruped_cases.h5", "; figures go next to it"),
            epilog="float32 MJX can misjudge a hip-servo case near its edge "
            "(docs/quadruped_identification.md); auto runs MuJoCo C (float64) on a CPU.")
    p.add_argument("--cases", metavar="FILE", help="case file (TOML; default: the shipped quadruped_cases.toml; "
                   "the shipped quadruped_cases_identified.toml is the identified model, "
                   "docs/quadruped_identification.md)")
    p.add_argument("--no-images", action="store_true", help="skip the offscreen-rendered snapshots")
    p.set_defaults(func=cmd_quadruped)
    p = add("identify", "sweep the quadruped's open modelling choices over the paper's seven cases and report which "
            "reproduce its outcomes (docs/quadruped_identification.md)", "machine", "force", "resume", "json", "quiet",
            "dry_run",
            out=("outputs/quadruped_identification.h5", "; the agreement map goes next to it (.png)"))
    p.add_argument("--spec", metavar="FILE", help="identification file (TOML; default: the shipped "
                   "quadruped_identification.toml)")
    p.add_argument("--duration", type=float, metavar="S", help="simulated time per drop (default: the file's; a short "
                   "horizon is a quick first pass, not the paper's criterion)")
    p.add_argument("--models", metavar="A.xml,B.xml", help="MJCF variants to use instead of the file's (a path, or a "
                   "shipped name such as quadruped.xml)")
    p.add_argument("--map", metavar="A,B", help="the two unknowns of the agreement map (default: the two that matter "
                   "most)")
    p.add_argument("--no-leg", action="store_true", help="skip the single-leg admissibility check")
    p.set_defaults(func=cmd_identify)
    p = add("scaling", "the animal delay 0.031·M^0.21 s per mass; with --sweep, the smallest λ a geometrically scaled "
            "leg of each mass needs to land with it, per control rate (docs/scaling.md)", "machine", "force", "resume",
            "no_plots", "quiet", "json", "dry_run", out=(None, " (default outputs/scaling.h5); the figure goes next to it"))
    p.add_argument("--mass-kg", metavar="SPEC", help="masses in kg: a list 0.1,0.6,2, start:stop:step, or "
                   "log:START:STOP:N (N log-spaced values, ends included; default 0.1,0.6,2,10,100)")
    p.add_argument("--sweep", action="store_true", help="search λ* per mass and rate (the scaled leg, 0.01 .. 250 kg)")
    p.add_argument("--freq-hz", metavar="SPEC", help="control rates in Hz (default 20,50,100,250,1000)")
    p.add_argument("--duty", metavar="SPEC", help="duty cycles, fractions (default 1)")
    p.add_argument("--tol", type=float, help="λ step of the search's lattice (default 0.02)")
    p.add_argument("--prescan", type=int, help="pre-scan values per column (default 26: one bisection round at tol "
                   "0.02)")
    p.add_argument("--model-dir", metavar="DIR", help="where the generated MJCF of each mass go (default: a folder "
                   "in the system's temporary directory; the file keeps a copy of each)")
    p.set_defaults(func=cmd_scaling)
    p = add("merge", "join the shard files of one grid (from `sweep --shard i/N`) into one file", "force", "no_plots",
            out=("outputs/leg_sweep.h5", ""))
    p.add_argument("shards", nargs="+", help="shard files")
    p.set_defaults(func=cmd_merge)
    p = add("plot", "redraw the figures of a results file")
    p.add_argument("file", help="a finished mjxsweep HDF5 file")
    p.add_argument("--out-dir", help="where to write the PNGs (default: next to the file)")
    p.add_argument("--no-overlay", action="store_true", help="do not draw or score the analytic stability boundary")
    p.add_argument("--over", metavar="SWEEP.h5", help="a boundary file's panels drawn over this sweep's maps (same "
                   "rates and duties)")
    p.set_defaults(func=cmd_plot)
    p = add("calibrate", "find the knee spring rest angle that gives the target peak compression (λ = 1)")
    p.add_argument("--target", type=float, default=0.10, help="peak compression as a fraction of leg length")
    p.set_defaults(func=cmd_calibrate)
    p = add("bench", "throughput of the MJX rollout at several batch sizes and the MuJoCo C baseline", "device",
            "force", "json", "dry_run")
    p.add_argument("--batch", default="1024,4725", help="batch sizes (comma list)")
    p.add_argument("--duration", type=float, default=2.0, help="simulated seconds per configuration")
    p.add_argument("--repeats", type=int, default=2, help="timed runs per batch (the best is reported)")
    p.add_argument("--chunk", type=int, default=0, help="MJX rows per chunk (0: the sweep's automatic chunk for the "
                   "device, at most the batch)")
    p.add_argument("--native", type=int, default=8, help="configurations for the serial MuJoCo C + Python baseline "
                   "(0: skip)")
    p.add_argument("--native-batch", default="", help="batch sizes for the threaded MuJoCo C sweep backend (CPU)")
    p.add_argument("--pybullet", type=int, default=4, help="configurations for the serial PyBullet + Python baseline "
                   "(0: skip; skipped when pybullet is not installed: pip install -e '.[bench]')")
    p.add_argument("--model", choices=tuple(ROBOTS), default="leg", help="the robot")
    p.set_defaults(func=cmd_bench)
    p = add("compare", "sim-to-real: measured hip trajectories (a CSV, a folder of CSVs or a manifest) against ONE "
            "simulation batch; e_sim2real = RMSE / leg length in %%", "machine", "json", "force")
    p.add_argument("measured", help="a measured CSV ('# key = value' header lines, columns time_s,hip_height_m), a "
                   "folder of them, or a manifest (.csv with a file column, or .toml with [[drop]] tables) listing "
                   "each drop's lam, freq_hz, delay_ms, duty (docs/compare.md)")
    p.add_argument("--lam", type=float, help="passive ratio (one CSV only: overrides its header)")
    p.add_argument("--freq-hz", type=float, help="control frequency in Hz (one CSV only: overrides the header)")
    p.add_argument("--delay-ms", type=float, help="delay in ms (one CSV only: overrides the header)")
    p.add_argument("--duty", type=float, help="duty cycle as a fraction (one CSV only: overrides the header)")
    p.add_argument("--offset", type=float, metavar="S", help="seconds added to every measured time (default 0)")
    p.add_argument("--align", action="store_true", help="shift each drop's measured times by the offset within ±0.1 s "
                   "(1 ms steps) that minimises its e_sim2real, and report it (off: no shift)")
    p.add_argument("--plot", help="figure: both trajectories for one CSV (default outputs/compare.png), the map over "
                   "the grid for several (default outputs/compare_map.png)")
    p.add_argument("--no-plot", action="store_true", help="draw no figure")
    p.add_argument("--csv", metavar="PATH", help="also write the table as CSV")
    p.set_defaults(func=cmd_compare)
    p = add("analyze", "reduced-order pendulum: Padé poles, exact critical delay, sampled-data map", "force", "json",
            "dry_run")
    p.add_argument("--out-dir", default="outputs", help="where analysis.h5 and the figures go")
    p.add_argument("--inertia", type=float, help="I in kg m^2 (default: point mass m l^2 with the paper's m = 0.5 kg)")
    p.add_argument("--length", type=float, default=0.16, help="l in m, for the default I and mgl")
    p.add_argument("--damping", type=float, default=0.14, help="B in Nms/rad")
    p.add_argument("--k-total", type=float, default=1.15, help="K_total in Nm/rad")
    p.add_argument("--mgl", type=float, help="gravity stiffness m g l in Nm/rad (may be 0 or negative; "
                   "default: m g l of the hanging pendulum)")
    p.add_argument("--dt", type=float, default=5e-4, help="discretisation step of the sampled-data model in s")
    _add_axis_flags(p, ("lam", "delay_ms", "freq_hz", "duty"))
    p.add_argument("--point", action="store_true", help="the scalar results of ONE configuration instead of the grid "
                   "(any --at-* flag implies it)")
    for key, default in AT_DEFAULTS.items():
        p.add_argument("--at-" + key.replace("_", "-"), dest=key + "_value", type=float, default=None,
                       help=f"the configuration of --point (default {default:g})")
    p.set_defaults(func=cmd_analyze)
    return parser


def main(argv: list[str] | None = None, handlers: tuple[dict, list[int]] | None = None) -> int:
    """The CLI. `handlers`: the signal handlers mjxsweep.cli.entry installed before JAX was imported (else they are
    installed here, for in-process callers)."""
    previous, received = handlers or install_stop_handlers()
    args = build_parser().parse_args(argv)
    warnings.simplefilter("default")
    warnings.formatwarning = lambda msg, cat, *a, **k: f"warning: {msg}\n"
    args.stop_requested = lambda: Stopped(received[0]) if received else None
    kept = ("; the finished chunks are kept in OUT.partial/: rerun the same command with --resume"
            if args.command == "sweep" else "")
    try:
        _check_environment()
        return args.func(args)
    except MjxsweepError as err:  # one line, also for a library's multi-line message (MuJoCo's XML errors)
        text = "; ".join(line.strip() for line in str(err).splitlines() if line.strip())
        print(f"mjxsweep: error: {text}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # a SIGINT that reached Python's own handler first
        print(f"mjxsweep: stopped by SIGINT{kept}", file=sys.stderr)
        return 130
    except Stopped as stop:
        print(f"mjxsweep: stopped by {stop}{kept}", file=sys.stderr)
        return 128 + stop.signum
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


if __name__ == "__main__":
    sys.exit(main())
