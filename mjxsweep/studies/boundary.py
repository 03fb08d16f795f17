"""The stability boundary itself: per column of a grid, where along λ (or along the delay) the verdict changes.

A column is one point of every other axis (delay × rate × duty, and drop height, K_total and the model options when
they are swept). Every column is pre-scanned at N evenly spaced values of the searched axis, over the range of the
config's axis (λ: 0 … 1 by default). Every pair of neighbouring pre-scan values whose verdicts differ brackets a
transition. Then all brackets of all columns are refined together: one engine batch per round (the sweep engine,
any robot and backend), in which every bracket is split into `split` parts (split − 1 new values; 2 is bisection),
until each bracket is one lattice step wide. The lattice is the range at step `tol` (the pre-scan values lie on it),
so where the verdict changes once inside a bracket the answer is exactly what a grid at step `tol` would give, from a
few percent of its simulations. A larger split costs more simulations per round and needs fewer rounds: every round
is one batch, and a batch has a fixed cost (the horizon's sequential steps) that small batches do not amortise. For
the delay the step is at least one physics step, because delays are whole steps; a finer `timestep_s` resolves finer
delays.

Viability need not be monotone along λ, so every transition the pre-scan brackets is reported. A pre-scan of N
values cannot see an island (or a gap) narrower than its step (range / (N − 1)) that lies between two of its values
with the same verdict: such a pair brackets no transition, so none is searched. A bracket that holds three
transitions (an island inside it) is split into all the sub-brackets its round's values see change; those it does
not see are missed as the pre-scan's are.

The result, along λ: `lam_star` per column, the smallest λ such that every λ at or above it lands (the upper end of
the highest bracket, a λ that was simulated and lands; NaN where the top of the range fails, the bottom of the range
where every pre-scan value lands). Along the delay: `delay_star_s`, the largest delay such that every delay at or
below it lands (the lower end of the lowest bracket; NaN where the shortest delay fails, the longest where every
value lands).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import time
import warnings
from pathlib import Path
from typing import Any, Iterator

import h5py
import numpy as np
from tqdm import tqdm

from ..core.config import ConfigError, SweepConfig
from ..core.grid import AXIS_UNITS, FlatGrid, axis_values, delay_steps, flat_grid
from ..core.metrics import STATUS_TABLE
from ..core.samples import Z_95, reaches, wilson
from ..engine import Machine, estimate, run_stored, select, validate
from ..robots import get_robot
from ..storage import (BatchStore, H5_ERRORS, StorageError, batch_job_to_file, check_sealed, config_digest,
                       decoded_attrs, open_checked, write_gridded, write_labelled, write_scale)

FORMAT = "mjxsweep.boundary/1"
ALONG = {"lam": "lam", "delay": "delay_ms"}  # --along -> the config axis searched
MAX_PRESCAN = 1001
MAX_LATTICE = 10**6  # lattice steps over the searched range
DEFAULT_SPLIT = 5  # parts per bracket and round (BENCHMARKS.md: fewer, larger batches than bisection's)
MAX_SPLIT = 1000


@dataclasses.dataclass(frozen=True)
class Search:
    """What is searched: the config (its searched axis gives the range), the axis, the tolerance in the axis' units
    (λ, or ms for the delay), the pre-scan size and the parts each round splits a bracket into."""

    config: SweepConfig
    along: str = "lam"
    tol: float = 1e-3
    prescan: int = 11
    split: int = DEFAULT_SPLIT
    p: float = 0.95  # with samples > 1: the landing probability a value must reach (VERDICTS)

    @property
    def samples(self) -> int:
        """Drops per simulated value (config.samples); > 1 searches λ*_p, the boundary of P(viable) ≥ p."""
        return self.config.samples

    def drops(self, grid: FlatGrid) -> FlatGrid:
        """The drops that simulate the values of `grid`: each value's `samples` drops (sample-major), or the grid
        itself with one sample (no sample column, so the stored batches keep their keys)."""
        return grid.with_samples(self.samples) if self.samples > 1 else grid

    @property
    def axis(self) -> str:
        return ALONG[self.along]

    @property
    def columns(self) -> SweepConfig:
        """The config of the columns: the searched axis collapsed to its first value, one sample (a value's drops
        are added per batch, `_batch`)."""
        return self.config.replace(**{self.axis: (getattr(self.config, self.axis)[0],), "samples": 1})

    @property
    def column_dims(self) -> tuple[str, ...]:
        return tuple(a for a in self.columns.dims if a != self.axis)

    @property
    def column_shape(self) -> tuple[int, ...]:
        return tuple(len(getattr(self.config, a)) for a in self.column_dims)

    @property
    def n_columns(self) -> int:
        return math.prod(self.column_shape)

    def span(self) -> tuple[float, float]:
        """The searched range: λ, or whole physics steps of delay."""
        values = np.asarray(getattr(self.config, self.axis), float)
        lo, hi = float(values.min()), float(values.max())
        if self.along == "delay":  # whole steps, rounded as the sweep rounds them (and warned about there)
            lo_s, hi_s = delay_steps(np.array([lo, hi]) * 1e-3, self.config.timestep_s)
            return float(lo_s), float(hi_s)
        return lo, hi

    @property
    def unit(self) -> float:
        """The lattice step, in the units of `span`: tol for λ; for the delay tol in whole physics steps (≥ 1)."""
        return self.tol if self.along == "lam" else float(max(1, math.floor(self.tol / (self.config.timestep_s * 1e3)
                                                                               + 1e-9)))

    @property
    def effective_tol(self) -> float:
        """The lattice step in the axis' units as reported (λ, or ms): `tol`, or for the delay whole physics steps."""
        return self.unit if self.along == "lam" else self.unit * self.config.timestep_s * 1e3

    def lattice(self) -> np.ndarray:
        """Every value the search may simulate, lo + k·unit up to hi (the last one clipped to hi): the grid at step
        `tol` that the search answers for, without simulating it."""
        lo, hi = self.span()
        n = int(math.ceil((hi - lo) / self.unit - 1e-9))
        return np.minimum(np.round(lo + np.arange(n + 1) * self.unit, 12), hi)  # no float noise in the file

    def prescan_index(self) -> np.ndarray:
        """Lattice indices of the pre-scan: N evenly spaced, both ends included."""
        n = self.lattice().size
        return np.unique(np.round(np.linspace(0, n - 1, min(self.prescan, n))).astype(np.int64))

    def prescan_values(self) -> np.ndarray:
        return self.lattice()[self.prescan_index()]

    def _widest_path(self) -> list[int]:
        """Simulations per round for a bracket of the widest pre-scan step, following its widest part."""
        width = int(np.max(np.diff(self.prescan_index()))) if self.prescan_index().size > 1 else 1
        sims = []
        while width > 1:
            pts = split_points(0, width, self.split)
            sims.append(pts.size - 2)
            width = int(np.max(np.diff(pts)))
        return sims

    @property
    def n_rounds(self) -> int:
        """Rounds for a bracket of the widest pre-scan step."""
        return len(self._widest_path())

    @property
    def sims_per_bracket(self) -> int:
        """Simulations the rounds spend on a bracket of the widest pre-scan step (one transition inside)."""
        return sum(self._widest_path())

    @property
    def grid_equivalent(self) -> int:
        """Simulations a plain grid at step `tol` over the same range and columns (and samples) would need."""
        return self.n_columns * self.lattice().size * self.samples


def split_points(lo, hi, split: int) -> np.ndarray:
    """The lattice indices a round simulates in the bracket (lo, hi): split − 1 evenly spaced ones strictly inside
    (every one inside where the bracket is narrower), with both ends: (n_points + 2,)."""
    inner = np.unique(np.round(lo + np.arange(1, split) * (hi - lo) / split).astype(np.int64))
    return np.concatenate([[lo], inner[(inner > lo) & (inner < hi)], [hi]])


def make_search(config: SweepConfig, *, along: str = "lam", tol: float | None = None, prescan: int = 11,
                split: int = DEFAULT_SPLIT, p: float = 0.95) -> Search:
    """Validate the search before anything compiles (errors name the field and the allowed range)."""
    if isinstance(p, bool) or not isinstance(p, (int, float)) or not 0 < p < 1:
        raise ConfigError(f"p: {p!r} is out of range; allowed: 0 < p < 1 (the landing probability of λ*_p)")
    if along not in ALONG:
        raise ConfigError(f"along: {along!r} is not one of {', '.join(ALONG)}")
    if isinstance(prescan, bool) or not isinstance(prescan, int) or not 2 <= prescan <= MAX_PRESCAN:
        raise ConfigError(f"prescan: {prescan!r} is out of range; allowed: 2 .. {MAX_PRESCAN} values")
    if isinstance(split, bool) or not isinstance(split, int) or not 2 <= split <= MAX_SPLIT:
        raise ConfigError(f"split: {split!r} is out of range; allowed: 2 .. {MAX_SPLIT} parts per bracket and round")
    dt_ms = config.timestep_s * 1e3
    tol = (1e-3 if along == "lam" else dt_ms) if tol is None else tol
    top = 0.5 if along == "lam" else 1e3  # λ: at least a lattice of 0, 0.5, 1
    if not isinstance(tol, (int, float)) or isinstance(tol, bool) or not math.isfinite(tol) or not 0 < tol <= top:
        unit = "" if along == "lam" else " ms"
        raise ConfigError(f"tol: {tol!r} is out of range; allowed: 0 < tol <= {top:g}{unit}")
    search = Search(config=config, along=along, tol=float(tol), prescan=prescan, split=split, p=float(p))
    lo, hi = search.span()
    if not hi > lo:
        raise ConfigError(f"{search.axis}: the searched range is a single value ({lo:g}); give at least two values "
                          "(its minimum and maximum are the range)")
    if (hi - lo) / search.unit > MAX_LATTICE:
        raise ConfigError(f"tol: {tol!r} is out of range for this range; allowed: tol >= range / {MAX_LATTICE:.0e}")
    n = search.n_columns * search.prescan_values().size * search.samples
    if n > config.max_configs:
        raise ConfigError(f"max_configs: the pre-scan has {n} configurations, more than max_configs "
                          f"({config.max_configs}); raise it on purpose or search fewer columns")
    validate(search.columns)
    n = search.samples
    if n > 1 and n / (n + Z_95**2) < search.p:  # the Wilson lower end of n viable drops of n
        end = f"{star_name(along)}_{'hi' if along == 'lam' else 'lo'}"
        warnings.warn(f"samples: {n} drops per value cannot show P(viable) >= {search.p:g} at 95 % (all {n} viable "
                      f"give a Wilson lower end of {n / (n + Z_95**2):.3f}), so the interval's sure end ({end}) stays "
                      f"NaN; {math.ceil(search.p * Z_95**2 / (1 - search.p))} drops can", stacklevel=2)
    return search


# ------------------------------------------------------------------------------------------------ the search


def _batch(search: Search, columns: FlatGrid, cols: np.ndarray, values: np.ndarray) -> FlatGrid:
    """The configurations (column cols[i], searched value values[i])."""
    g = columns.take(cols)
    if search.along == "lam":
        return dataclasses.replace(g, lam=values.astype(np.float32))
    return dataclasses.replace(g, delay_steps=values.astype(np.int32))


def prescan_grid(search: Search) -> FlatGrid:
    """The pre-scan's configurations, value-major as `rounds` simulates them (column c, value k at k·n_cols + c)."""
    values = search.prescan_values()
    cols = np.tile(np.arange(search.n_columns), values.size)
    return _batch(search, flat_grid(search.columns), cols, np.repeat(values, search.n_columns))


def _simulate(search: Search, grid: FlatGrid, label: str, *, store: BatchStore | None, machine: Machine,
              stats: dict[str, Any]) -> np.ndarray:
    """Viable drops (n,) of the n values of one batch (each value's `search.samples` drops; a bool with one), from the
    store when it was finished before."""
    drops = search.drops(grid)
    stored, reused = run_stored(store, label, search.columns, drops, lambda res: {
        "viable": np.asarray(res.metrics["viable"], bool).reshape(search.samples, grid.size).sum(axis=0)
        if search.samples > 1 else np.asarray(res.metrics["viable"], bool),
        "n_simulated": np.int64(res.timings.get("n_simulated", grid.size)),
        **{k: np.float64(res.timings.get(k, 0.0)) for k in ("compile_s", "run_s")}}, machine=machine)
    stats["reused_batches"] += int(reused)
    stats["n_simulations"] += int(stored["n_simulated"])
    stats["n_configurations"] += drops.size
    for k in ("compile_s", "run_s"):
        stats[k] += float(stored[k])
    stats["batches"].append(int(grid.size))
    stats["batch_simulations"].append(int(stored["n_simulated"]))
    stats["batch_run_s"].append(round(float(stored["run_s"]), 4))
    return stored["viable"]


def rounds(search: Search, viable_of) -> Iterator[dict[str, np.ndarray]]:
    """The search as a generator of its state after the pre-scan and after each round: `viable_of(label, cols,
    values)` simulates a batch. Brackets are pairs of lattice indices (lo < hi) with the verdict at lo; a round
    simulates `split_points` of every bracket wider than one lattice step and keeps every sub-bracket whose ends
    differ. The state: per bracket its column, its rank among the column's transitions, its ends and the verdict at
    lo; and the pre-scan's verdicts (n_cols, n_values).
    """
    lattice, idx = search.lattice(), search.prescan_index()
    n_cols = search.n_columns
    cols = np.tile(np.arange(n_cols), idx.size)  # value-major: neighbouring columns (e.g. duties) share a value
    pre = viable_of("prescan", cols, np.repeat(lattice[idx], n_cols)).reshape(idx.size, n_cols).T
    c, i = np.nonzero(pre[:, 1:] != pre[:, :-1])
    state = {"prescan": pre, "prescan_values": lattice[idx], "lattice": lattice}
    state.update(_ranked(c, idx[i], idx[i + 1], pre[c, i]))
    yield state
    r = 0
    while (open_ := state["hi"] - state["lo"] > 1).any():
        r += 1
        pts = [split_points(lo, hi, search.split) for lo, hi in zip(state["lo"][open_], state["hi"][open_])]
        n_in = np.array([p.size - 2 for p in pts])
        inner = np.concatenate([p[1:-1] for p in pts])
        owner = np.repeat(np.nonzero(open_)[0], n_in)  # the bracket each simulated value lies in
        v = viable_of(f"round-{r}", state["column"][owner], lattice[inner])
        c, lo, hi, lo_v = [state["column"][~open_]], [state["lo"][~open_]], [state["hi"][~open_]], \
            [state["lo_viable"][~open_]]
        starts = np.concatenate([[0], np.cumsum(n_in)])
        for b, p, a, z in zip(np.nonzero(open_)[0], pts, starts[:-1], starts[1:]):
            verdicts = np.concatenate([[state["lo_viable"][b]], v[a:z], [not state["lo_viable"][b]]])
            k = np.nonzero(verdicts[1:] != verdicts[:-1])[0]  # an odd number of changes: one, or an island too
            c.append(np.full(k.size, state["column"][b]))
            lo.append(p[k])
            hi.append(p[k + 1])
            lo_v.append(verdicts[k])
        state.update(_ranked(*(np.concatenate(x) for x in (c, lo, hi, lo_v))))
        yield state


def _ranked(column, lo, hi, lo_viable) -> dict[str, np.ndarray]:
    """Brackets ordered rank-major (neighbouring columns neighbour in a batch, so the engine's dedupe merges
    identical ones), with `index`, the rank of each among its column's transitions in the order of the axis."""
    order = np.lexsort((lo, column))
    column, lo, hi, lo_viable = column[order], lo[order], hi[order], lo_viable[order]
    rank = np.arange(column.size) - np.searchsorted(column, column)
    order = np.lexsort((column, rank))
    return {"column": column[order], "index": rank[order], "lo": lo[order].astype(np.int64),
            "hi": hi[order].astype(np.int64), "lo_viable": lo_viable[order].astype(bool)}


def boundary_of(search: Search, state: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Per column (flat): the boundary value (lam_star or delay_star, in the units of `span`), the number of
    transitions, and the brackets (n_cols, max_transitions) of lo, hi and the direction (1: fails below, lands above;
    0: the reverse; −1: no such transition)."""
    n_cols = search.n_columns
    pre, values, lattice = state["prescan"], state["prescan_values"], state["lattice"]
    n_tr = np.bincount(state["column"], minlength=n_cols).astype(np.int32)
    width = max(1, int(n_tr.max()) if n_cols else 1)
    lo = np.full((n_cols, width), np.nan)
    hi = np.full((n_cols, width), np.nan)
    up = np.full((n_cols, width), -1, np.int8)
    c, k = state["column"], state["index"]
    lo[c, k], hi[c, k], up[c, k] = lattice[state["lo"]], lattice[state["hi"]], (~state["lo_viable"]).astype(np.int8)
    if search.along == "lam":  # the smallest λ from which every λ lands: above the highest transition
        last = np.maximum(n_tr - 1, 0)
        star = np.where(n_tr > 0, hi[np.arange(n_cols), last], values[0])
        star = np.where(pre[:, -1], star, np.nan)
    else:  # the largest delay up to which every delay lands: below the lowest transition
        star = np.where(n_tr > 0, lo[:, 0], values[-1])
        star = np.where(pre[:, 0], star, np.nan)
    return {"star": star, "n_transitions": n_tr, "lo": lo, "hi": hi, "up": up}


def search_boundary(search: Search, *, device: str | None = None, backend: str | None = "auto",
                    progress: bool = True, store: BatchStore | None = None) -> dict[str, Any]:
    """Run the search; returns the boundary (column-shaped arrays) and the statistics of the work."""
    machine = select(device, backend)
    columns = flat_grid(search.columns)
    stats: dict[str, Any] = {"n_simulations": 0, "n_configurations": 0, "compile_s": 0.0, "run_s": 0.0,
                             "reused_batches": 0, "batches": [], "batch_simulations": [],
                             "batch_run_s": [], "device": machine.description}
    t0 = time.perf_counter()

    def viable_of(label, cols, values):
        return _simulate(search, _batch(search, columns, cols, values), label, store=store, machine=machine,
                         stats=stats)

    passes = {"point": viable_of} if search.samples == 1 else _probability_passes(search, viable_of)
    states = {}
    n_bars = (1 + search.n_rounds) * len(passes)
    with tqdm(total=n_bars, unit="round", disable=not progress,
              desc=f"boundary [{search.config.robot}, {search.along}, {machine.description}, {machine.backend}]") as bar:
        for name, verdict in passes.items():
            for state in rounds(search, verdict):
                bar.set_postfix(brackets=int(state["column"].size), simulations=stats["n_simulations"])
                bar.update(1)
            states[name] = state
    state = states["point"]
    stats["wall_s"] = time.perf_counter() - t0
    stats["n_rounds"] = len(stats["batches"]) - 1
    found = boundary_of(search, state)
    shape = search.column_shape
    scale = 1.0 if search.along == "lam" else search.config.timestep_s  # delay: steps -> s
    out = {}
    if search.samples > 1:  # the interval's ends: from the passes whose verdicts use the Wilson interval
        sure, possible = (boundary_of(search, states[k])["star"] * scale for k in ("sure", "possible"))
        lo, hi = (possible, sure) if search.along == "lam" else (sure, possible)
        out = {"star_lo": lo.reshape(shape), "star_hi": hi.reshape(shape)}
    return out | {"search": search, "backend": machine.backend, "device": stats["device"], "stats": stats, "shape": shape,
            "star": (found["star"] * scale).reshape(shape), "n_transitions": found["n_transitions"].reshape(shape),
            "lo": (found["lo"] * scale).reshape(*shape, -1), "hi": (found["hi"] * scale).reshape(*shape, -1),
            "up": found["up"].reshape(*shape, -1), "prescan": state["prescan"].reshape(*shape, -1),
            "prescan_values": state["prescan_values"] * scale}


def _probability_passes(search: Search, viable_of) -> dict[str, Any]:
    """With samples: the three verdicts of a value from its k viable drops of N, each searched in its own pass:
    'point' (k/N ≥ p), 'sure' (the Wilson interval's lower end ≥ p: lands with probability ≥ p at 95 %) and
    'possible' (its upper end ≥ p: not surely below p). A value is simulated once, in the first pass that asks for
    it; the later passes reuse its count (their pre-scans cost nothing)."""
    memo: dict[tuple[int, float], int] = {}
    n = search.samples

    def counts(label, cols, values):
        keys = list(zip(cols.tolist(), values.tolist()))
        missing = list(dict.fromkeys(k for k in keys if k not in memo))
        if missing:
            c, v = (np.array(x) for x in zip(*missing))
            memo.update(zip(missing, viable_of(label, c, v).tolist()))
        return np.array([memo[k] for k in keys])

    def verdict(name, test):
        def of(label, cols, values):
            tag = label if name == "point" else label.replace("round", name)  # a stored batch's label
            return test(counts(tag, cols, values))
        return of

    lo_hi = lambda k: wilson(k, n, xp=np)
    return {"point": verdict("point", lambda k: reaches(k / n, search.p)),
            "sure": verdict("sure", lambda k: reaches(lo_hi(k)[0], search.p)),
            "possible": verdict("possible", lambda k: reaches(lo_hi(k)[1], search.p))}


# ------------------------------------------------------------------------------------------------ the file


def star_name(along: str) -> str:
    return "lam_star" if along == "lam" else "delay_star_s"


def write_boundary(path: str | os.PathLike, result: dict[str, Any], attrs: dict[str, Any]) -> Path:
    """HDF5 in the sweep file's conventions: the columns' axes as dimension scales (delays in s), `lam_star` (or
    `delay_star_s`) and `n_transitions` over them, the brackets over them × `transition`, the pre-scan's verdicts
    over them × `prescan_value`; attributes n_simulations, tol, prescan, along."""
    search = result["search"]
    dims = search.column_dims
    all_axes = axis_values(search.columns)
    stored = {"delay_ms": "delay_s"}
    axes = {stored.get(a, a): all_axes[stored.get(a, a)] for a in dims}
    unit = "1" if search.along == "lam" else "s"
    star = star_name(search.along)
    desc = ("the smallest λ such that every λ at or above it lands (NaN: the top of the range fails)"
            if search.along == "lam" else
            "the largest delay such that every delay at or below it lands (NaN: the shortest delay fails)")
    metrics = {star: result["star"], "n_transitions": result["n_transitions"]}
    found = "verdict changes found: bracketed by the pre-scan, or seen inside a bracket by a round"
    specs = {star: (unit, desc), "n_transitions": ("1", found)}
    if search.samples > 1:
        metrics |= {f"{star}_lo": result["star_lo"], f"{star}_hi": result["star_hi"]}
        specs[star] = (unit, f"{desc}, with probability >= p: P(viable), the share of the drops, at least p")
        for end, which in (("lo", "lower"), ("hi", "upper")):
            specs[f"{star}_{end}"] = (unit, f"the {which} end of the boundary's 95 % interval: the boundary of the "
                                      "values that land with probability >= p at 95 % (Wilson lower end >= p) or "
                                      "that do not surely fall below it (upper end >= p)")
    s = result["stats"]

    def extra(fh):
        tr = write_scale(fh, "transition", np.arange(result["lo"].shape[-1]), "1")
        pv = write_scale(fh, "prescan_value", result["prescan_values"], unit)
        for name, data, u, d, last in (
                ("bracket_lo", result["lo"], unit, "lower end of each transition's bracket (NaN: none)", tr),
                ("bracket_hi", result["hi"], unit, "upper end of each transition's bracket (NaN: none)", tr),
                ("bracket_up", result["up"], "1", "1: fails below the bracket and lands above it; 0: the reverse; "
                 "-1: no such transition", tr),
                ("prescan_viable", result["prescan"].astype(np.int8), "1", "verdicts of the pre-scan", pv)):
            write_labelled(fh, name, data, [*axes, last], u, d, label=True)

    all_attrs = {"along": search.along, "column_dims": list(axes), "tol": search.effective_tol,
                 "tol_requested": search.tol, "prescan": search.prescan, "split": search.split,
                 "n_simulations": s["n_simulations"], "n_configurations": s["n_configurations"],
                 "n_rounds": s["n_rounds"], "grid_equivalent": search.grid_equivalent, "device": result["device"],
                 "backend": result["backend"], "robot": search.config.robot,
                 "config_digest": config_digest(search.config),
                 "timings": {k: s[k] for k in ("compile_s", "run_s", "wall_s")}, "batches": s["batches"],
                 "batch_simulations": s["batch_simulations"], "batch_run_s": s["batch_run_s"],
                 "reused_batches": s["reused_batches"], "samples": search.samples, "p": search.p, **attrs}
    return write_gridded(Path(path), FORMAT, axes, AXIS_UNITS, metrics, specs, STATUS_TABLE, search.config.to_dict(),
                         all_attrs, extra=extra)


def run_boundary(search: Search, out_path: str | os.PathLike, *, device=None, backend="auto", progress=True,
                 force=False, resume=False) -> dict[str, Any]:
    """Search and write the file; finished batches are kept in OUT.partial/ until then (--resume reuses them)."""
    return batch_job_to_file(Path(out_path), resume=resume, force=force, what="boundary search", write=write_boundary,
                             compute=lambda store: search_boundary(search, device=device, backend=backend,
                                                                   progress=progress, store=store))


def dry_run(search: Search, *, device: str | None = None, backend: str = "auto") -> str:
    """What a search would simulate: the pre-scan exactly (after dedupe), the rounds for one transition per
    column, and the time at the leg's measured rate."""
    cfg = search.columns
    robot = get_robot(cfg.robot)
    machine = select(device, backend)
    values = search.prescan_values()
    pre = search.drops(prescan_grid(search))
    plan = estimate(cfg, machine, robot=robot, grid=pre)
    n_pre = plan.n_simulations
    per_round = search.n_columns * search.samples * plan.n_runs / max(1, pre.size) + plan.n_references
    passes = 1 if search.samples == 1 else 3  # with samples: the point estimate and the interval's two ends
    n_bis = int(round(passes * search.sims_per_bracket * per_round))
    rate = machine.throughput()
    total = n_pre + n_bis
    unit = "" if search.along == "lam" else " ms"
    return "\n".join([
        f"robot       {robot.name}; along {search.along} over {search.span()[0]:g} .. {search.span()[1]:g}"
        + (" physics steps" if search.along == "delay" else "") + f", tol {search.effective_tol:g}{unit}",
        f"columns     {' x '.join(map(str, search.column_shape))} ({', '.join(search.column_dims)}) = "
        f"{search.n_columns}",
        f"pre-scan    {values.size} values x {search.n_columns} columns"
        + (f" x {search.samples} samples" if search.samples > 1 else "") + f" = {pre.size} configurations, {n_pre} "
        f"simulations (after dedupe, with {plan.n_references} λ = 1 references)",
        f"rounds      {search.n_rounds}" + (f" per pass, 3 passes (P(viable) >= {search.p:g}: the point estimate "
                                            "and the Wilson interval's two ends)" if passes > 1 else "")
        + f", each splitting every bracket into {search.split}; ≈ {n_bis} simulations at most "
        "if every column has one transition",
        f"total       ≈ {total} simulations; a grid at step {search.effective_tol:g}{unit} would need "
        f"{search.grid_equivalent} (≈ {search.grid_equivalent / max(total, 1):.0f}x more)",
        f"device      {machine.description}, backend {machine.backend}",
        f"estimate    ≈ {total * cfg.n_steps / rate:.1f} s of simulation at {rate:.3g} configuration-steps/s (the "
        "leg's rate)" + (" (+ compile ≈ 10 s per batch size)" if machine.backend == "mjx" else ""),
    ])


def format_summary(result: dict[str, Any]) -> str:
    search, s = result["search"], result["stats"]
    star = result["star"]
    unit, scale = ("", 1.0) if search.along == "lam" else (" ms", 1e3)
    finite = star[np.isfinite(star)] * scale
    lines = [
        f"columns     {' x '.join(map(str, search.column_shape))} ({', '.join(search.column_dims)}) = {search.n_columns}",
        f"device      {result['device']}, backend {result['backend']}",
        f"work        {s['n_simulations']} simulations ({s['n_configurations']} configurations) in 1 pre-scan + "
        f"{s['n_rounds']} rounds" + (" (over its three passes)" if search.samples > 1 else "")
        + f"; a grid at step {search.effective_tol:g}{unit} needs {search.grid_equivalent} "
        f"({search.grid_equivalent / max(s['n_simulations'], 1):.0f}x more)"
        + (f"; {s['reused_batches']} batches reused" if s["reused_batches"] else ""),
        f"time        compile {s['compile_s']:.2f} s, run {s['run_s']:.2f} s, wall {s['wall_s']:.2f} s",
        f"{star_name(search.along):<11} {finite.size} columns with a boundary"
        + (f" ({finite.min():g} .. {finite.max():g}{unit})" if finite.size else "")
        + f", {int(np.isnan(star).sum())} NaN; {int((result['n_transitions'] > 1).sum())} columns with more than "
        "one transition",
    ]
    if "star_lo" in result:
        width = (result["star_hi"] - result["star_lo"]) * scale
        lines.append(f"interval    P(viable) >= {search.p:g} from {search.samples} drops per value: the 95 % interval "
                     f"of {star_name(search.along)} is {np.nanmedian(width) if np.isfinite(width).any() else np.nan:g}"
                     f"{unit} wide (median over the columns where both ends are found)")
    if "path" in result:
        lines.append(f"output      {result['path']}")
    return "\n".join(lines)


def is_boundary_file(path: str | os.PathLike) -> bool:
    try:
        check_sealed(path)  # before HDF5 parses a damaged file
        with h5py.File(path, "r") as fh:
            return fh.attrs.get("format") == FORMAT
    except (StorageError, *H5_ERRORS):  # not HDF5, or damaged: read_results says which
        return False


def read_boundary(path: str | os.PathLike) -> dict[str, Any]:
    """A boundary file as plain NumPy: axes (the columns'), the boundary, the brackets, the attributes."""
    path = Path(path)
    with open_checked(path, fmt=FORMAT, what="an mjxsweep boundary file") as fh:
        attrs = decoded_attrs(fh)
        along = attrs["along"]
        config = json.loads(attrs["config"])
        dims = json.loads(attrs["column_dims"])
        ends = {f"star_{e}": fh[f"{star_name(along)}_{e}"][...] for e in ("lo", "hi")
                if f"{star_name(along)}_{e}" in fh}
        return ends | {"axes": {d: fh[d][...] for d in dims}, "star": fh[star_name(along)][...],
                "n_transitions": fh["n_transitions"][...], "lo": fh["bracket_lo"][...], "hi": fh["bracket_hi"][...],
                "up": fh["bracket_up"][...], "along": along, "config": config, "attrs": attrs}
