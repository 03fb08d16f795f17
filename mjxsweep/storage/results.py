"""HDF5 results: the finished file and shard files, each written to a temporary sibling and renamed into place
(the partial results of a running sweep are chunkstore.py's).

Finished file layout, the same for every robot (opens with `xarray.open_dataset(path, engine="h5netcdf")`):
  axis datasets `lam`, `delay_s`, `freq_hz`, `duty` (and `drop_height_m`, `k_total` when swept; HDF5 dimension
  scales); one dataset per metric of the grid's shape, with `units` and `description` attributes;
  group `reference` (the λ = 1 pre-pass, when the band is relative: one dataset per metric of shape (n_refs,),
  with `verdict_reference_m`, the final height the verdicts were scored against, `drop_height_m`, `k_total`, the
  decimated heights `hip_height_m` (n_refs, T), and the first reference's metrics as attributes) and group
  `trajectories` (decimated heights of selected configurations);
  root attributes: robot, config (JSON), versions, device, timings, start/end time, git commit.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import io
import json
import os
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from collections.abc import Iterator
from typing import Any

import h5py
import jax
import numpy as np

from ..core.config import MjxsweepError, SweepConfig
from ..core.grid import AXIS_UNITS, STORED, axis_values
from ..core.metrics import METRICS, STATUS_TABLE
from ..core.samples import SPECS as SAMPLE_SPECS, reduce_metrics
from ..robots import Robot, get_robot, make_config
from .labelled import write_labelled, write_scale
from .lock import OutputLock, StorageError

FORMAT = "mjxsweep.leg_sweep/1"
REQUIRED = ("viable", "status", "settling_time_s", "final_height_m")  # what every reader of a results file needs  # the name dates from the leg; every robot's sweep file has this layout


def config_digest(config: SweepConfig) -> str:
    """Hash of everything that determines the results (the chunk size does not change them)."""
    d = config.to_dict(execution=False)
    return hashlib.sha256(json.dumps(d, sort_keys=True).encode()).hexdigest()[:16]


def versions() -> dict[str, str]:
    out = {}
    for pkg in ("mjxsweep", "mujoco", "mujoco-mjx", "jax", "jaxlib", "numpy", "h5py"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = "not installed"
    out["python"] = platform.python_version()
    out["jax_enable_x64"] = str(bool(jax.config.jax_enable_x64))  # MJX's physics in float64 (a resume must agree)
    return out


def git_commit() -> str:
    """The source tree's commit, when mjxsweep runs from a git checkout; '' otherwise."""
    try:
        here = Path(__file__).resolve().parent
        res = subprocess.run(["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        dirty = subprocess.run(["git", "-C", str(here), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5)
        return res.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "") if res.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        return ""


def now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def check_writable(path: Path, force: bool, field: str = "out") -> None:
    """Fail early (before any compile) when `path` cannot be written or would clobber a file we did not make; the
    StorageError names `field` (the flag or key that gave the path)."""
    path = Path(path)
    parent = path.parent if str(path.parent) else Path(".")
    existing = parent
    while not existing.exists() and existing != existing.parent:  # the folders are made when the file is written
        existing = existing.parent
    if not existing.is_dir():
        raise StorageError(f"{field}: {existing} is not a directory")
    if not os.access(existing, os.W_OK):
        raise StorageError(f"{field}: directory {existing} is not writable")
    if path.is_dir():
        raise StorageError(f"{field}: {path} is a directory; give a file name such as {path / 'sweep.h5'}")
    if path.exists() and not force:
        kind = describe_file(path)
        raise StorageError(f"{field}: {path} already exists ({kind}); pass --force to overwrite it")


def describe_file(path: Path) -> str:
    """'a finished mjxsweep file', 'an mjxsweep shard file', 'a foreign HDF5 file' or 'not an HDF5 file'."""
    try:
        check_sealed(path)
    except StorageError:
        return "a damaged or edited mjxsweep file"
    return _describe_sealed(path)


def _describe_sealed(path: Path) -> str:
    """describe_file for a file whose seal (if any) is already checked: the file is read once."""
    try:
        with h5py.File(path, "r") as fh:
            fmt = fh.attrs.get("format")
    except H5_ERRORS:
        return "not an HDF5 file"
    return {FORMAT: "a finished mjxsweep file", FORMAT + "+shard": "an mjxsweep shard file"}.get(
        fmt, "a foreign HDF5 file")


def write_shard_file(path: Path, config: SweepConfig, shard: tuple[int, int], done: np.ndarray,
                     metrics: dict[str, np.ndarray], reference: dict[str, Any] | None,
                     trajectories: dict[int, np.ndarray], traj_dt_s: float, attrs: dict[str, Any]) -> Path:
    """Shard i of N of a grid, for `merge_shards`: flat metric datasets, the `done` mask of the configurations it
    holds, its kept trajectories and the reference; written atomically."""
    def fill(fh):
        provenance = {"format": FORMAT + "+shard", "config_digest": config_digest(config),
                      "config": config.to_dict(), "shard": "%d/%d" % shard, "versions": versions(),
                      "git_commit": git_commit(), "end_time": now(), "traj_dt_s": traj_dt_s, **attrs}
        for k, v in provenance.items():
            fh.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v
        fh.create_dataset("done", data=done)
        g = fh.create_group("metrics")
        for k, v in metrics.items():
            g.create_dataset(k, data=v)
        t = fh.create_group("trajectories")
        for idx, h in trajectories.items():
            t.create_dataset(str(idx), data=np.asarray(h, np.float32))
        if reference is not None:
            _write_reference(fh, reference)

    return write_atomic(Path(path), fill)


def merge_shards(paths: list[str | Path], out: str | Path, force: bool = False) -> Path:
    """Join shard files of one grid (same config, all N shards, disjoint) into one finished results file."""
    out = Path(out)
    check_writable(out, force=force)
    if not paths:
        raise StorageError("merge: no shard files given")
    with OutputLock(out):
        check_writable(out, force=force)  # again, under the lock
        return _merge(paths, out)


def _merge(paths: list[str | Path], out: Path) -> Path:
    config = None
    metrics: dict[str, np.ndarray] = {}
    covered = None
    traj: dict[int, np.ndarray] = {}
    reference = None
    seen: dict[int, str] = {}
    times: list[dict] = []
    for path in map(Path, paths):
        if not path.is_file():
            raise StorageError(f"merge: {path} does not exist")
        kind = describe_file(path)  # checks the seal
        if kind != "an mjxsweep shard file":
            raise StorageError(f"merge: {path} is {kind}, not an mjxsweep shard file")
        with reading(path, "merge"), h5py.File(path, "r") as fh:
            cfg = config_from_json(fh.attrs["config"])
            i, n = map(int, str(fh.attrs["shard"]).split("/"))
            if config is None:
                config, count = cfg, n
                covered = np.zeros(cfg.n_configs, bool)
            elif config_digest(cfg) != config_digest(config):
                raise StorageError(f"merge: {path} belongs to another grid or config than {paths[0]}")
            elif n != count:
                raise StorageError(f"merge: {path} is shard {i}/{n}, but {paths[0]} is one of {count}")
            if i in seen:
                raise StorageError(f"merge: shard {i}/{n} given twice ({seen[i]} and {path})")
            seen[i] = str(path)
            done = fh["done"][...]
            if (done & covered).any():
                raise StorageError(f"merge: {path} overlaps another shard")
            for k, ds in fh["metrics"].items():
                arr = metrics.setdefault(k, np.zeros(cfg.n_configs, ds.dtype))
                arr[done] = ds[...][done]
            covered |= done
            traj.update({int(k): v[...] for k, v in fh["trajectories"].items()})
            if reference is None:
                reference = _read_reference(fh)
            traj_dt = float(fh.attrs["traj_dt_s"])
            times.append({"shard": f"{i}/{n}", "device": fh.attrs.get("device", ""),
                          "timings": json.loads(fh.attrs.get("timings", "{}"))})
    missing = sorted(set(range(count)) - set(seen))
    if missing or not covered.all():
        raise StorageError(f"merge: shards {missing} of {count} are missing")
    return write_results(out, config, metrics, reference, traj, traj_dt, {"merged_from": times, "device": "merged"})


def write_gridded(path: Path, fmt: str, axes: dict[str, np.ndarray], axis_units: dict[str, str],
                  metrics: dict[str, np.ndarray], specs: dict[str, tuple[str, str]], status_codes: dict[int, str],
                  config: dict[str, Any], attrs: dict[str, Any], extra=None) -> Path:
    """The one HDF5 layout of mjxsweep, written atomically (see `write_atomic`).

    `axes` (in dimension order) become dimension scales with `units`; each metric in `specs` (name -> (units,
    description)) becomes a dataset of the axes' shape attached to them; `extra(fh)` may add groups; provenance
    (config JSON, versions, git commit, end time) and `attrs` go on the root.
    """
    shape = tuple(len(v) for v in axes.values())
    return write_atomic(Path(path), lambda fh: _write_gridded(fh, fmt, axes, axis_units, metrics, specs, status_codes,
                                                             config, attrs, extra, shape))


def write_atomic(path: Path, fill) -> Path:
    """An HDF5 file built by `fill(fh)` in memory, then written to a `.tmp` sibling, flushed and renamed into place.

    HDF5 itself never touches the disk (a full disk inside HDF5's writer crashed the process), so a full disk or any
    other write error is one StorageError and leaves no `.tmp` behind. The file is sealed: its first 512 bytes (an
    HDF5 userblock) hold the SHA-256 of the rest, which `open_checked` verifies before HDF5 reads anything."""
    buf = io.BytesIO()
    with h5py.File(buf, "w", userblock_size=USERBLOCK) as fh:
        fill(fh)
    return write_bytes_atomic(path, _seal(bytearray(buf.getbuffer())),  # read back through open_checked
                              full_disk_hint="; free some space and rerun with --resume (the computed chunks are kept)")


def write_bytes_atomic(path: Path, data, *, field: str = "out", full_disk_hint: str = "") -> Path:
    """`data` written to a `.tmp` sibling (its folders made), flushed and renamed into place; any write error is one
    StorageError naming `field` (plus `full_disk_hint` for a full disk) and leaves no `.tmp` behind."""
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        replace_with(path, path.with_name(path.name + ".tmp"), data)
    except OSError as err:
        hint = full_disk_hint if err.errno == 28 else ""
        raise StorageError(f"{field}: cannot write {path}: {err.strerror}{hint}") from None
    return path


def replace_with(path: Path, tmp: Path, data) -> None:
    """`data` written to `tmp` through a raw descriptor, synced to disk and renamed to `path`. Any exception, a
    signal's included, removes `tmp` and propagates. A raw descriptor, unlike a file object dropped between `open`
    and its `with`, leaves nothing behind that warns as unclosed when a signal interrupts the write."""
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            view = memoryview(data).cast("B")
            while view:
                view = view[os.write(fd, view):]
            os.fsync(fd)
        finally:
            os.close(fd)
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):  # also when a file stands where the folder should be
            tmp.unlink()
        raise


def make_dir(path: str | Path, field: str) -> Path:
    """The folder `path` (and its parents) made if missing; a file in its place or a folder that cannot be made is
    one StorageError naming `field`."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise StorageError(f"{field}: {path} (or a folder above it) is a file, not a directory") from None
    except OSError as err:
        raise StorageError(f"{field}: cannot make the folder {path}: {err.strerror}") from None
    if not os.access(path, os.W_OK):
        raise StorageError(f"{field}: directory {path} is not writable")
    return path


def write_figure(fig, path: str | Path, *, dpi: int = 110, field: str = "figure") -> Path:
    """A matplotlib Figure drawn in memory (PNG, or the format of the name's suffix: .pdf, .svg), then written like every other output (write_bytes_atomic): a full
    disk or a folder that is a file is one StorageError naming `field`, and no half-written PNG is left."""
    buf = io.BytesIO()
    fig.savefig(buf, format=Path(path).suffix[1:].lower() or "png", dpi=dpi)  # the format the name asks for
    return write_bytes_atomic(Path(path), buf.getvalue(), field=field)


def _write_gridded(fh, fmt, axes, axis_units, metrics, specs, status_codes, config, attrs, extra, shape) -> None:
    fh.attrs["format"] = fmt
    scales = [write_scale(fh, name, values, axis_units[name]) for name, values in axes.items()]
    for name, (units, desc) in specs.items():
        if name in metrics:
            write_labelled(fh, name, np.asarray(metrics[name]).reshape(shape), scales, units, desc, compress=True,
                           attrs={"codes": json.dumps(status_codes)} if name == "status" else None)
    if extra is not None:
        extra(fh)
    fh.attrs["config"] = json.dumps(config)
    fh.attrs["versions"] = json.dumps(versions())
    fh.attrs["git_commit"] = git_commit()
    fh.attrs["end_time"] = now()
    for k, v in attrs.items():
        fh.attrs[k] = json.dumps(v) if isinstance(v, (dict, list)) else v


def write_results(path: Path, config: SweepConfig, metrics: dict[str, np.ndarray], reference: dict[str, Any] | None,
                  trajectories: dict[int, np.ndarray], traj_dt_s: float, attrs: dict[str, Any],
                  robot: Robot | None = None) -> Path:
    """Write a finished leg-sweep file (layout: module docstring) atomically."""
    axes = axis_values(config)
    dims = tuple(axes)

    def groups(fh) -> None:
        if reference is not None:
            _write_reference(fh, reference)
        if trajectories:
            idx = np.array(sorted(trajectories), dtype=np.int64)
            g = fh.create_group("trajectories")
            g.attrs["dt_s"] = traj_dt_s
            g.create_dataset("flat_index", data=idx)
            for name, sub in zip(dims, np.unravel_index(idx, config.grid_shape)):
                g.create_dataset(name, data=axes[name][sub])
            g.create_dataset("hip_height_m", data=np.stack([trajectories[i] for i in idx]).astype(np.float32))
        if dims[:1] == ("sample",):  # the drops' probabilities per cell, over the cell's axes
            for name, data in reduce_metrics(metrics, config.grid_shape).items():
                write_labelled(fh, name, data, list(dims[1:]), *SAMPLE_SPECS[name], compress=True)

    specs = metric_specs(robot or get_robot(config.robot))
    return write_gridded(path, FORMAT, axes, AXIS_UNITS, metrics, specs, STATUS_TABLE,
                         config.to_dict(), {"config_digest": config_digest(config), "robot": config.robot, **attrs},
                         extra=groups)


def metric_specs(robot: Robot) -> dict[str, tuple[str, str]]:
    """name -> (units, description) of every metric of a robot: METRICS, with the robot's extras before status."""
    extra = {t.metric: (t.units, t.description) for t in robot.tracked} | {
        r.metric: ("1", r.description) for r in robot.failure_rules}
    return {k: v for k, v in METRICS.items() if k not in ("status", "viable")} | extra | {
        k: METRICS[k] for k in ("status", "viable")}


def config_from_json(text: str) -> SweepConfig:
    """The SweepConfig stored in a file's `config` attribute."""
    return make_config(json.loads(text))


def _write_reference(fh, reference: dict[str, Any]) -> None:
    g = fh.create_group("reference")
    for k, v in reference["metrics"].items():
        v = np.atleast_1d(np.asarray(v))
        g.create_dataset(k, data=v)
        g.attrs[k] = v[0]
    heights = np.asarray(reference["heights"], np.float32)
    g.create_dataset("hip_height_m", data=heights.reshape(-1, heights.shape[-1]))


def _read_reference(fh) -> dict[str, Any] | None:
    if "reference" not in fh:
        return None
    g = fh["reference"]
    heights = g["hip_height_m"][...]
    metrics = {k: g[k][...] for k in g if k != "hip_height_m"}
    if not metrics:  # a file from before the pre-pass: one reference, its metrics as attributes
        metrics = {k: np.atleast_1d(v) for k, v in g.attrs.items()}
    return {"metrics": metrics, "heights": heights.reshape(-1, heights.shape[-1])}


USERBLOCK = 512  # bytes before the HDF5 data: a magic line and the SHA-256 of every byte after the userblock
MAGIC = b"mjxsweep-sha256:"
H5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, IndexError, AttributeError)  # damaged HDF5


def _seal(data: bytearray) -> bytes:
    """Write the digest of data[USERBLOCK:] into the userblock HDF5 left empty."""
    digest = hashlib.sha256(memoryview(data)[USERBLOCK:]).hexdigest().encode()
    data[:USERBLOCK] = (MAGIC + digest + b"\n").ljust(USERBLOCK, b"\0")
    return bytes(data)


def check_sealed(path: str | Path, field: str = "file") -> None:
    """Refuse a file of ours whose bytes changed since it was written, before HDF5 parses any of them (a damaged
    HDF5 header can crash or hang the library); files without the seal are older or not ours and pass."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            head = fh.read(USERBLOCK)
            if not head.startswith(MAGIC):
                return
            h = hashlib.sha256()
            while block := fh.read(1 << 20):
                h.update(block)
    except OSError as err:
        raise StorageError(f"{field}: cannot read {path}: {err.strerror}") from None
    want = head[len(MAGIC):len(MAGIC) + 64]
    if h.hexdigest().encode() != want:
        raise StorageError(f"{field}: {path} is damaged or was edited (its bytes do not match the digest written "
                           "with it)")


@contextlib.contextmanager
def open_checked(path: str | Path, field: str = "file", fmt: str | None = None,
                 what: str = "") -> Iterator[h5py.File]:
    """An HDF5 file we wrote, its seal checked (check_sealed), then opened for reading; damage that HDF5 itself
    reports is one StorageError naming `field` too (see `reading`). With `fmt`, a file of another format is refused
    as not being `what` (e.g. "an mjxsweep boundary file")."""
    path = Path(path)
    if not path.is_file():
        raise StorageError(f"{field}: {path} does not exist" if not path.exists() else f"{field}: {path} is not a file")
    check_sealed(path, field)
    with reading(path, field), h5py.File(path, "r") as fh:
        if fmt is not None and fh.attrs.get("format") != fmt:
            raise StorageError(f"{field}: {path} is not {what} (format {fh.attrs.get('format')!r})")
        yield fh


def decoded_attrs(obj) -> dict[str, Any]:
    """An HDF5 object's attributes, byte strings decoded."""
    return {k: (v.decode() if isinstance(v, bytes) else v) for k, v in obj.attrs.items()}


@contextlib.contextmanager
def reading(path: str | Path, field: str = "file") -> Iterator[None]:
    """Around the reading of an HDF5 file: what HDF5 reports as damage (and a missing attribute or dataset) is one
    StorageError naming `field`, never a traceback; sealed files are checked before this (open_checked)."""
    try:
        yield
    except MjxsweepError:
        raise
    except H5_ERRORS as err:
        reason = (str(err).splitlines() or [""])[0]
        raise StorageError(f"{field}: {path} is damaged or was edited ({type(err).__name__}: {reason})") from None


def read_results(path: str | Path) -> dict[str, Any]:
    """Load a finished file into plain NumPy: axes, metrics (4-D), reference, trajectories, attributes."""
    path = Path(path)
    if not path.is_file():
        raise StorageError(f"file: {path} does not exist")
    check_sealed(path)  # a damaged file says so, before anything reads it (and once: the file may be large)
    kind = _describe_sealed(path)
    if kind != "a finished mjxsweep file":
        hint = "; join shards with `mjxsweep merge`" if "shard" in kind else ""
        raise StorageError(f"file: {path} is {kind}, not a finished mjxsweep sweep{hint}")
    with reading(path), h5py.File(path, "r") as fh:
        attrs = {k: (v.decode() if isinstance(v, bytes) else v) for k, v in fh.attrs.items()}
        try:
            dims = [STORED.get(a, a) for a in config_from_json(attrs["config"]).dims]
        except (KeyError, ValueError):
            raise StorageError(f"file: {path} has no readable config attribute; it is damaged") from None
        missing = [n for n in [*dims, *REQUIRED] if n not in fh]
        if missing:
            raise StorageError(f"file: {path} lacks the dataset {missing[0]!r}; it is damaged or was edited")
        shape = tuple(fh[n].shape[0] for n in dims)
        wrong = [n for n in REQUIRED if fh[n].shape[:len(shape)] != shape]
        if wrong:
            raise StorageError(f"file: {path}: the dataset {wrong[0]!r} has shape {fh[wrong[0]].shape}, not the grid's "
                               f"{shape}; it is damaged or was edited")
        out: dict[str, Any] = {"axes": {n: fh[n][...] for n in dims},
                               "metrics": {n: ds[...] for n, ds in fh.items()
                                           if isinstance(ds, h5py.Dataset) and n not in dims},
                               "attrs": attrs, "config": json.loads(attrs["config"])}
        ref = _read_reference(fh)
        if ref is not None:  # the first reference, as plots and reports use it
            out["reference"] = {"metrics": {k: v[0].item() for k, v in ref["metrics"].items()},
                                "heights": ref["heights"][0], "all": ref}
        if "trajectories" in fh:
            g = fh["trajectories"]
            out["trajectories"] = {k: g[k][...] for k in g} | {"dt_s": float(g.attrs["dt_s"])}
    return out
