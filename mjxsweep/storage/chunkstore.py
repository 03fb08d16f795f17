"""The results of a running sweep, safe against a kill at any instant: `OUT.partial/`, one file per finished chunk.

Layout of `OUT.partial/`:
  meta.json                          what the sweep is (config digest and JSON, shard, robot, model digest, backend,
                                     versions)
  reference.<sha>.npz                the λ = 1 pre-pass (when the band is relative)
  chunk-<start>-<stop>.<sha>.npz     metrics of flat configurations [start, stop) and their kept trajectories

Every file is written whole to a temporary name in the folder, flushed to disk and renamed into place, so it is
either absent or complete; `<sha>` is the first 16 hex digits of the SHA-256 of the file's bytes, checked on every
read, so a damaged chunk (a disk error, a copy that was cut short) is found, set aside and computed again. A kill
therefore loses at most the chunks in flight. The finished file is assembled from the chunks
(storage.write_results) and renamed into place; the folder is removed afterwards.

One writer per output: `OUT.lock` is held with `fcntl.flock` for as long as a sweep writes OUT; a second sweep on
the same output is refused at once with the first one's process id.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import hashlib
import io
import json
import os
import re
import shutil
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from ..core.config import SweepConfig
from ..core.grid import FlatGrid, shard_range
from ..robots import Robot, get_robot
from .lock import OutputLock, StorageError
from .results import check_writable, config_digest, now, replace_with, versions, write_results, write_shard_file

META = "meta.json"
JOB = "job.json"  # which kind of batch job (identify, boundary search, scaling) made a partial folder
CHUNK = re.compile(r"^chunk-(\d+)-(\d+)\.([0-9a-f]{16})\.npz$")
REFERENCE = re.compile(r"^reference\.([0-9a-f]{16})\.npz$")
MATCHED = ("config_digest", "shard", "robot", "model_sha256", "backend", "versions")  # what a resume must agree with


def partial_dir(out: Path) -> Path:
    return Path(out).with_name(Path(out).name + ".partial")


def atomic_write(folder: Path, name: str, data: bytes) -> Path:
    """Write `data` to folder/name through a temporary file, flushed and renamed; ENOSPC is a StorageError."""
    try:
        replace_with(folder / name, folder / f".{name}.tmp{os.getpid()}", data)
    except OSError as err:
        if err.errno == errno.ENOSPC:
            raise StorageError(f"out: No space left on device while writing {folder / name}; the finished chunks "
                               "are kept: free some space and rerun with --resume") from None
        raise StorageError(f"out: cannot write {folder / name}: {err.strerror}") from None
    return folder / name


def new_folder(folder: Path, name: str, data: bytes) -> Path:
    """`folder` made with its one file `name` in it, appearing whole: built as a hidden sibling and renamed into
    place (a kill in between leaves only the hidden folder, never a folder without its description)."""
    fresh = folder.with_name(f".{folder.name}.new{os.getpid()}")
    shutil.rmtree(fresh, ignore_errors=True)
    try:
        fresh.mkdir(parents=True)
        atomic_write(fresh, name, data)
        os.rename(fresh, folder)
    except BaseException:  # a write error or a signal: the hidden folder goes too
        shutil.rmtree(fresh, ignore_errors=True)
        raise
    return folder


def npz_bytes(arrays: dict[str, np.ndarray]) -> tuple[bytes, str]:
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    return data, hashlib.sha256(data).hexdigest()[:16]


def load_checked(path: Path, sha: str) -> dict[str, np.ndarray] | None:
    """The arrays of a stored file, or None when its bytes do not match the hash in its name."""
    data = path.read_bytes()
    if hashlib.sha256(data).hexdigest()[:16] != sha:
        return None
    with np.load(io.BytesIO(data)) as z:
        return {k: z[k] for k in z.files}


class ChunkStore:
    """The partial results of one sweep of `config` (or of shard i of N of it) into `out`."""

    def __init__(self, out: Path, config: SweepConfig, *, resume: bool, force: bool, backend: str,
                 robot: Robot, shard: tuple[int, int] | None = None):
        self.out, self.config, self.shard, self.robot = Path(out), config, shard, robot
        self.dir = partial_dir(self.out)
        self.lock = OutputLock(self.out)
        try:
            check_writable(self.out, force=force or resume)  # again, now that no other writer can make it
            self._open(resume, force, backend)
        except BaseException:
            self.lock.release()
            raise
        self.damaged = 0  # chunk files found damaged (and set aside) when the store was opened

    def _open(self, resume: bool, force: bool, backend: str) -> None:
        meta = {"format": "mjxsweep.chunks/1", "config_digest": config_digest(self.config),
                "config": self.config.to_dict(), "shard": "" if self.shard is None else "%d/%d" % self.shard,
                "robot": self.robot.name, "model_sha256": model_digest(self.config, self.robot), "backend": backend,
                "versions": versions(), "start_time": now()}
        if self.dir.is_file():  # a partial HDF5 file of an mjxsweep before 2026-12-15
            if not force:
                raise StorageError(f"out: {self.dir} is a partial file of an older mjxsweep; it cannot be resumed, "
                                   "pass --force to start over")
            self.dir.unlink()
        if self.dir.is_dir() and not resume:
            if not force:
                raise StorageError(f"out: {self.dir} holds an interrupted sweep; pass --resume to continue it or "
                                   "--force to start over")
            shutil.rmtree(self.dir)
        if resume and self.dir.is_dir():
            try:
                theirs = json.loads((self.dir / META).read_text())
                if not isinstance(theirs, dict):
                    raise ValueError("not a JSON object")
            except (OSError, ValueError):
                raise StorageError(f"resume: {self.dir / META} is missing or damaged; pass --force to start over") \
                    from None
            if "model_sha256" not in theirs:
                raise StorageError(f"resume: {self.dir} was made by an older mjxsweep (its meta.json lacks the model's "
                                   "content digest); pass --force to start over")
            for key in MATCHED:
                if theirs.get(key) != meta[key]:
                    what = {"config_digest": "config (another grid or settings)", "versions": "package versions",
                            "model_sha256": "model (the MJCF's content changed)"}
                    raise StorageError(f"resume: {self.dir} was made with another {what.get(key, key)} "
                                       f"({theirs.get(key)!r} != {meta[key]!r}); rerun with the same flags and "
                                       "versions, or pass --force to start over")
            self.meta = theirs
            return
        if resume:
            raise StorageError(f"resume: no partial results {self.dir} to resume from")
        new_folder(self.dir, META, json.dumps(meta).encode())
        self.meta = meta

    # ------------------------------------------------------------------------------------------- reading

    def _files(self) -> tuple[list[tuple[int, int, Path, str]], list[tuple[Path, str]]]:
        chunks, refs = [], []
        for p in self.dir.iterdir():
            if m := CHUNK.match(p.name):
                chunks.append((int(m.group(1)), int(m.group(2)), p, m.group(3)))
            elif m := REFERENCE.match(p.name):
                refs.append((p, m.group(1)))
        return sorted(chunks), refs

    def _set_aside(self, path: Path) -> None:
        self.damaged += 1
        path.rename(path.with_name(path.name + ".damaged"))

    def chunks(self) -> list[tuple[int, int, dict[str, np.ndarray]]]:
        """The stored chunks that pass their checksum: (start, stop, arrays); damaged ones are set aside."""
        out = []
        for start, stop, path, sha in self._files()[0]:
            arrays = load_checked(path, sha)
            if arrays is None:
                self._set_aside(path)
            else:
                out.append((start, stop, arrays))
        return out

    @property
    def done(self) -> np.ndarray:
        """(n_configs,) bool: which configurations have a stored, intact chunk."""
        mask = np.zeros(self.config.n_configs, bool)
        for start, stop, _ in self.chunks():
            mask[start:stop] = True
        return mask

    @property
    def reference(self) -> dict[str, Any] | None:
        """The λ = 1 pre-pass: {"metrics": name -> (n_refs,), "heights": (n_refs, T)}, or None."""
        for path, sha in self._files()[1]:
            arrays = load_checked(path, sha)
            if arrays is None:
                self._set_aside(path)
                continue
            heights = arrays.pop("__heights__")
            return {"metrics": arrays, "heights": heights}
        return None

    # ------------------------------------------------------------------------------------------- writing

    def write_references(self, metrics: dict[str, np.ndarray], heights: np.ndarray) -> None:
        data, sha = npz_bytes({**{k: np.asarray(v) for k, v in metrics.items()},
                                "__heights__": np.asarray(heights, np.float32)})
        atomic_write(self.dir, f"reference.{sha}.npz", data)

    def write_chunk(self, start: int, stop: int, metrics: dict[str, np.ndarray], trajectories: dict[int, np.ndarray]
                    ) -> None:
        """Store the metrics of flat configurations [start, stop) and their kept trajectories, atomically."""
        idx = np.array(sorted(trajectories), np.int64)
        traj = np.stack([np.asarray(trajectories[i], np.float32) for i in idx]) if idx.size else np.zeros((0, 0),
                                                                                                        np.float32)
        data, sha = npz_bytes({**{f"m_{k}": np.asarray(v) for k, v in metrics.items()}, "traj_index": idx,
                                "traj": traj})
        atomic_write(self.dir, f"chunk-{start:012d}-{stop:012d}.{sha}.npz", data)

    def read_all(self) -> tuple[dict[str, np.ndarray], dict[int, np.ndarray]]:
        """Flat (n_configs,) metric arrays (uncomputed rows zero) and every kept trajectory."""
        n = self.config.n_configs
        metrics: dict[str, np.ndarray] = {}
        traj: dict[int, np.ndarray] = {}
        for start, stop, arrays in self.chunks():
            for key, v in arrays.items():
                if key.startswith("m_"):
                    metrics.setdefault(key[2:], np.zeros(n, v.dtype))[start:stop] = v
            traj.update({int(i): h for i, h in zip(arrays["traj_index"], arrays["traj"])})
        return metrics, traj

    def finalize(self, attrs: dict[str, Any], traj_dt_s: float, contents: tuple[dict, dict] | None = None) -> Path:
        """Assemble the finished file (or the shard file), rename it into place, remove the partial folder."""
        lo, hi = shard_range(self.config.n_configs, self.shard)
        metrics, traj = contents or self.read_all()  # verified as they were read: the names say what is done
        done = np.zeros(self.config.n_configs, bool)
        for start, stop, _, _ in self._files()[0]:
            done[start:stop] = True
        if not done[lo:hi].all():
            raise StorageError(f"{self.dir}: {int((~done[lo:hi]).sum())} configurations are not computed yet")
        attrs = {"start_time": self.meta["start_time"], **attrs}
        if self.shard is None:
            write_results(self.out, self.config, metrics, self.reference, traj, traj_dt_s, attrs, robot=self.robot)
        else:
            write_shard_file(self.out, self.config, self.shard, done, metrics, self.reference, traj, traj_dt_s, attrs)
        shutil.rmtree(self.dir)
        return self.out

    def close(self) -> None:
        """Release the output (the partial folder stays for --resume)."""
        self.lock.release()


# ------------------------------------------------------------------------------------------------ batch jobs

BATCH = re.compile(r"^([a-z]+(?:-\d+)*)\.([0-9a-f]{16})\.([0-9a-f]{16})\.npz$")  # label, key, sha


def model_digest(config: SweepConfig, robot: Robot) -> str:
    """sha256 of the MJCF a config simulates: its content, not its path (an edited model is another model)."""
    return hashlib.sha256(robot.mjcf_path(config.model or None).read_bytes()).hexdigest()


def batch_key(config: SweepConfig, grid: FlatGrid, backend: str) -> str:
    """What decides a batch's results: the config (its model file by content, not by path), every row of `grid`,
    the backend and the package versions."""
    d = config.to_dict(execution=False)
    d["model"] = model_digest(config, get_robot(config.robot))
    h = hashlib.sha256(json.dumps({"config": d, "backend": backend, "versions": versions()}, sort_keys=True).encode())
    for f in dataclasses.fields(grid):
        value = getattr(grid, f.name)
        if f.name != "options" and value is not None:  # no sample column: the key of the grids before it existed
            h.update(f.name.encode() + np.ascontiguousarray(value).tobytes())
    for k in sorted(grid.options):
        h.update(k.encode() + np.ascontiguousarray(grid.options[k]).tobytes())
    return h.hexdigest()[:16]


class BatchStore:
    """The finished batches of a job of several engine batches (identify's blocks, boundary's rounds) in
    OUT.partial/: each is stored whole as it finishes (`label.key.sha.npz`) and found again by its label and the key
    of what it simulated, so a rerun after a kill redoes only the batch that was in flight."""

    def __init__(self, folder: Path):
        self.dir = Path(folder)
        self.reused = 0

    def get(self, label: str, key: str) -> dict[str, np.ndarray] | None:
        for p in sorted(self.dir.iterdir()):
            m = BATCH.match(p.name)
            if m and (m.group(1), m.group(2)) == (label, key):
                arrays = load_checked(p, m.group(3))
                if arrays is not None:
                    self.reused += 1
                    return arrays
                p.rename(p.with_name(p.name + ".damaged"))
        return None

    def put(self, label: str, key: str, arrays: dict[str, np.ndarray]) -> None:
        if not BATCH.match(f"{label}.{key}.{'0' * 16}.npz"):
            raise ValueError(f"batch label {label!r} or key {key!r} would not be found again")
        data, sha = npz_bytes(arrays)
        atomic_write(self.dir, f"{label}.{key}.{sha}.npz", data)


@contextlib.contextmanager
def batch_job(out: Path, *, resume: bool, force: bool, what: str) -> Iterator[BatchStore]:
    """Hold OUT.lock and open OUT.partial/ for a batch job (`what` names it in errors): with `resume` its stored
    batches are offered, else an existing one is refused unless `force` discards it. The folder is removed when the
    block exits normally (after the caller wrote OUT), and kept for --resume when it raises."""
    out = Path(out)
    lock = OutputLock(out)  # makes the output's folder (and removes it again if the job is refused)
    try:
        check_writable(out, force=force or resume)  # again, under the lock
        folder = partial_dir(out)
        if folder.is_file() or (folder.exists() and not resume):
            if not force:
                raise StorageError(f"out: {folder} holds an interrupted {what}; pass --resume to continue it or "
                                   "--force to start over")
            shutil.rmtree(folder) if folder.is_dir() else folder.unlink()
        elif resume and not folder.is_dir():
            raise StorageError(f"resume: no partial results {folder} to resume from")
        owner = {"format": "mjxsweep.batches/1", "job": what}
        if folder.is_dir():  # resumed: only a folder this kind of job made (its batches are keyed by content)
            try:
                theirs = json.loads((folder / JOB).read_text())
            except (OSError, ValueError):
                theirs = None
            if theirs != owner:
                made = (theirs.get("job") if isinstance(theirs, dict) and theirs.get("job") else
                        "a sweep" if (folder / META).exists() else "an older mjxsweep or another program")
                raise StorageError(f"resume: {folder} holds the partial results of {made}, not of this {what}; "
                                   "resume it with the command that made it, or pass --force to start over")
        else:
            new_folder(folder, JOB, json.dumps(owner).encode())
        yield BatchStore(folder)
        shutil.rmtree(folder)
    finally:
        lock.release()


def batch_job_to_file(out: Path, *, resume: bool, force: bool, what: str, compute, write) -> dict[str, Any]:
    """A batch job that ends in one file: `compute(store)` -> result dict, then `write(out, result, attrs)` inside
    the job (so a failed write keeps the batches for --resume); the result gains `path`."""
    out = Path(out)
    check_writable(out, force=force or resume)
    with batch_job(out, resume=resume, force=force, what=what) as store:
        started = now()
        result = compute(store)
        result["path"] = str(write(out, result, {"start_time": started}))
    return result
