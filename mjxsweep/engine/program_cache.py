"""Traced and lowered sweep programs kept on disk (`jax.export`), so that a rerun skips tracing MJX.

XLA's persistent compilation cache only skips the XLA compile: every new process still traces the rollout and
lowers it to StableHLO (≈ 2 s on the CPU, more on a GPU). This cache stores the exported program next to XLA's
cache, keyed on everything the program depends on: the source of this package, the compiled MuJoCo model (its
MJB bytes), the static RunSpec, the argument shapes, the JAX / jaxlib / mujoco versions and the device kind. Any
change gives a new key; a file that cannot be read is rebuilt, and any failure of the cache falls back to an
ordinary compile with a warning. Single-device programs only.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import tempfile
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import jax
import jaxlib
import mujoco
import numpy as np
from importlib.metadata import version

SUBDIR = "mjxsweep-programs"
TRACE_SETTINGS = ("jax_enable_x64", "jax_default_matmul_precision", "jax_numpy_rank_promotion",
                  "jax_default_prng_impl", "jax_threefry_partitionable")


def _package_digest() -> bytes:
    """SHA-256 over the package's Python sources and shipped models (sorted by path)."""
    root = Path(__file__).parent.parent  # the package root
    h = hashlib.sha256()
    for path in sorted([*root.rglob("*.py"), *root.rglob("*.xml")]):
        h.update(path.relative_to(root).as_posix().encode())
        h.update(path.read_bytes())
    return h.digest()


def model_bytes(mj_model) -> bytes:
    """The compiled model as MJB bytes (what the program was traced from)."""
    out = np.empty(mujoco.mj_sizeModel(mj_model), np.uint8)
    mujoco.mj_saveModel(mj_model, None, out)
    return out.tobytes()


def program_key(name: str, parts: Sequence[Any], args: Sequence[Any], device: jax.Device) -> str:
    h = hashlib.sha256(_package_digest())
    settings = {k: getattr(jax.config, k, None) for k in TRACE_SETTINGS}  # options that shape the traced program
    for part in (name, jax.__version__, jaxlib.__version__, mujoco.__version__, version("mujoco-mjx"),
                 device.platform, getattr(device, "device_kind", ""), settings, *parts,
                 jax.tree_util.tree_structure(args)):
        h.update(part if isinstance(part, bytes) else _stable_repr(part).encode())
        h.update(b"\0")
    for leaf in jax.tree_util.tree_leaves(args):
        h.update(f"{leaf.shape}{leaf.dtype}".encode())
    return h.hexdigest()[:32]


def _stable_repr(obj: Any) -> str:
    """repr without object addresses (a treedef's static parts print as '<... object at 0x...>'; their content is
    keyed through the model's MJB bytes)."""
    return re.sub(r" at 0x[0-9a-f]+", "", repr(obj))


def cache_dir() -> Path | None:
    """The program cache: a folder inside XLA's persistent cache when one is configured (the CLI does), else None."""
    xla = jax.config.jax_compilation_cache_dir
    return Path(xla) / SUBDIR if xla else None


def compiled_program(fn: Callable, args: Sequence[Any], *, name: str, key_parts: Sequence[Any],
                     device: jax.Device, directory: Path | None, pytrees: Sequence[type] = ()) -> Callable:
    """`fn` compiled for `args` (arrays or ShapeDtypeStructs); through an exported program in `directory` when given.
    `pytrees`: the NamedTuple types in the arguments and results (registered for jax.export's serialisation).

    Without a directory, or when export is unavailable (the `flatbuffers` package), this is `jit(fn).lower().compile()`.
    """
    shapes = jax.tree_util.tree_map(lambda x: jax.ShapeDtypeStruct(x.shape, x.dtype), tuple(args))
    plain = lambda: jax.jit(fn).lower(*shapes).compile()
    if directory is None or importlib.util.find_spec("flatbuffers") is None:  # jax.export serialization needs it
        return plain()
    _register_pytrees(pytrees)
    path = directory / f"{name}-{program_key(name, key_parts, shapes, device)}.jaxexport"
    try:
        exported = _load(path) or _store(jax.export.export(jax.jit(fn), platforms=[export_platform(device)])(*shapes),
                                         path)
        return jax.jit(exported.call).lower(*shapes).compile()
    except Exception as err:  # the cache is an optimisation: never let it stop a sweep
        warnings.warn(f"program cache: {type(err).__name__}: {err}; compiling without it", stacklevel=2)
        return plain()


def _load(path: Path) -> jax.export.Exported | None:
    """The stored program, or None when there is none or it cannot be read (a truncated or foreign file)."""
    try:
        return jax.export.deserialize(bytearray(path.read_bytes()))
    except Exception:
        return None


def _store(exported: jax.export.Exported, path: Path) -> jax.export.Exported:
    path.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.NamedTemporaryFile(dir=path.parent, delete=False, suffix=".tmp") as tmp:
        tmp.write(exported.serialize())
    os.replace(tmp.name, path)  # atomic: a concurrent reader sees the old file or the new one
    return exported


def export_platform(device: jax.Device) -> str:
    """jax.export's name for a device's platform: 'cpu', 'cuda', 'rocm' or 'tpu' (a GPU reports 'gpu')."""
    if device.platform != "gpu":
        return device.platform
    version = str(getattr(device.client, "platform_version", "")).lower()
    return "rocm" if "rocm" in version or "hip" in version else "cuda"


_REGISTERED: set[type] = set()


def _register_pytrees(types: Sequence[type]) -> None:
    """Tell jax.export how to (de)serialize NamedTuple pytrees (once per type and process)."""
    for t in types:
        if t not in _REGISTERED:
            jax.export.register_namedtuple_serialization(t, serialized_name=f"mjxsweep.{t.__name__}")
            _REGISTERED.add(t)
