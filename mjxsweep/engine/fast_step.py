"""Trace-time substitutions that make MJX's step cheap for tiny models; the physics is unchanged.

Inside `fast_step(options)`, and only in the context (thread or task) that entered it, the calls that MJX's
solver and smooth modules make through their module-global name `jax` are redirected:

- Cholesky. MJX factors the mass matrix and the Newton Hessian with `jax.scipy.linalg.cho_factor` / `cho_solve`.
  On a GPU these become batched cuSOLVER `potrf` and cuBLAS `trsm` calls, which for 3×3 matrices cost more than
  the rest of the step (BENCHMARKS.md). Matrices up to `MAX_UNROLLED` rows are factored by the same algorithm
  written out entry by entry, which XLA fuses; larger ones keep the library call.
- Solver loops (with `solver_iterations`, at most `MAX_MASKED_ITERATIONS`). The solver's `lax.while_loop`, whose
  condition a GPU copies to the host every iteration, becomes that many masked iterations (MJX's condition stops
  at `opt.iterations` anyway), and the line search's `lax.scan` is unrolled: the same results, one straight-line
  program and no host round trip.

How it is scoped: while any `fast_step` is active, MJX's two modules see a stand-in for `jax` whose
substituted functions consult a `ContextVar`; everywhere else (user code, other threads, MJX traced outside the
context) the library functions run, and the stand-in is removed when the last `fast_step` exits. It is gated on
the MJX versions it was validated with (`VALIDATED_MJX`): on any other version, or if MJX's modules no longer
call through `jax`, the step is plain MJX and one warning says so. tests/test_fast_step.py proves the effect: the
lowered fast step has no while loop and no Cholesky library call, and the plain one has both.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import functools
import importlib
import threading
import warnings
from collections.abc import Callable, Iterator
from importlib import metadata

import jax
import jax.numpy as jnp

MAX_UNROLLED = 16  # rows; the unrolled code grows as n³/6 multiply-adds
MAX_MASKED_ITERATIONS = 8  # a longer solver loop stays MJX's while loop (the masked form is written out in full)
VALIDATED_MJX = ("3.17.0",)  # mujoco-mjx versions whose solver/smooth modules this was checked against
TARGETS = {"mujoco.mjx._src.solver": ("lax", "scipy"), "mujoco.mjx._src.smooth": ("scipy",)}


@dataclasses.dataclass(frozen=True)
class FastOptions:
    """What to substitute (static: part of the traced program)."""

    unrolled_cholesky: bool = True
    solver_iterations: int | None = None  # the model's opt.iterations: masked solver loop and unrolled line search
    unroll_line_search: bool = True


def cholesky_upper(a: jax.Array) -> jax.Array:
    """Upper factor U of a symmetric positive-definite (n, n) matrix, a = Uᵀ U (zeros below the diagonal).

    A matrix that is not positive definite gives NaN, like the library routine."""
    n = a.shape[-1]
    u: dict[tuple[int, int], jax.Array] = {}
    for j in range(n):
        diag = jnp.sqrt(a[j, j] - sum((u[k, j] * u[k, j] for k in range(j)), jnp.zeros((), a.dtype)))
        u[j, j] = diag
        for i in range(j + 1, n):
            u[j, i] = (a[j, i] - sum((u[k, j] * u[k, i] for k in range(j)), jnp.zeros((), a.dtype))) / diag
    zero = jnp.zeros((), a.dtype)
    return jnp.stack([jnp.stack([u.get((r, c), zero) for c in range(n)]) for r in range(n)])


def cho_solve_upper(u: jax.Array, b: jax.Array) -> jax.Array:
    """x with (Uᵀ U) x = b, for the upper factor U (n, n) and b of shape (n,) or (n, k)."""
    n = u.shape[-1]
    y: list[jax.Array] = []
    for i in range(n):  # Uᵀ y = b
        y.append((b[i] - sum((u[k, i] * y[k] for k in range(i)), jnp.zeros_like(b[i]))) / u[i, i])
    x: list[jax.Array] = [jnp.zeros_like(b[0])] * n
    for i in reversed(range(n)):  # U x = y
        x[i] = (y[i] - sum((u[i, k] * x[k] for k in range(i + 1, n)), jnp.zeros_like(b[i]))) / u[i, i]
    return jnp.stack(x)


def masked_while_loop(max_iter: int) -> Callable:
    """A `lax.while_loop` replacement for loops known to stop within `max_iter` iterations: the body runs
    `max_iter` times in straight-line code, each update kept only where the condition still holds."""

    def while_loop(cond_fun, body_fun, init_val):
        val = init_val
        for _ in range(max_iter):
            go = cond_fun(val)
            val = jax.tree_util.tree_map(lambda new, old: jnp.where(go, new, old), body_fun(val), val)
        return val

    return while_loop


_ACTIVE: contextvars.ContextVar[FastOptions | None] = contextvars.ContextVar("mjxsweep_fast_step", default=None)


def _small(a: jax.Array) -> bool:
    return a.ndim == 2 and a.shape[0] == a.shape[1] and a.shape[0] <= MAX_UNROLLED


def _cho_factor(a, lower=False, overwrite_a=False, check_finite=True):
    opts, a = _ACTIVE.get(), jnp.asarray(a)
    if opts is None or not opts.unrolled_cholesky or lower or not _small(a):
        return jax.scipy.linalg.cho_factor(a, lower=lower, overwrite_a=overwrite_a, check_finite=check_finite)
    return cholesky_upper(a), False


def _cho_solve(c_and_lower, b, overwrite_b=False, check_finite=True):
    opts = _ACTIVE.get()
    c, lower = c_and_lower
    c, b = jnp.asarray(c), jnp.asarray(b)
    if (opts is None or not opts.unrolled_cholesky or lower or not _small(c) or b.ndim not in (1, 2)
            or b.shape[0] != c.shape[0]):
        return jax.scipy.linalg.cho_solve(c_and_lower, b, overwrite_b=overwrite_b, check_finite=check_finite)
    return cho_solve_upper(c, b)


def _masked(opts: FastOptions | None) -> bool:
    return opts is not None and bool(opts.solver_iterations) and opts.solver_iterations <= MAX_MASKED_ITERATIONS


def _while_loop(cond_fun, body_fun, init_val):
    opts = _ACTIVE.get()
    if _masked(opts):
        return masked_while_loop(opts.solver_iterations)(cond_fun, body_fun, init_val)
    return jax.lax.while_loop(cond_fun, body_fun, init_val)


def _scan(f, init, xs=None, length=None, **kwargs):
    opts = _ACTIVE.get()
    if _masked(opts) and opts.unroll_line_search:
        kwargs["unroll"] = True
    return jax.lax.scan(f, init, xs, length, **kwargs)


class _Namespace:
    """Stands in for a module inside MJX: `overrides` by name, everything else from `real`."""

    def __init__(self, real, overrides: dict):
        self._real, self._overrides = real, overrides

    def __getattr__(self, name):
        return self._overrides[name] if name in self._overrides else getattr(self._real, name)


def _stand_in(parts: tuple[str, ...]) -> _Namespace:
    over = {}
    if "lax" in parts:
        over["lax"] = _Namespace(jax.lax, {"while_loop": _while_loop, "scan": _scan})
    if "scipy" in parts:
        linalg = _Namespace(jax.scipy.linalg, {"cho_factor": _cho_factor, "cho_solve": _cho_solve})
        over["scipy"] = _Namespace(jax.scipy, {"linalg": linalg})
    return _Namespace(jax, over)


@functools.lru_cache(maxsize=None)
def supported() -> bool:
    """True when the installed MJX is one this was validated with and still calls through `jax`; else one warning."""
    version = metadata.version("mujoco-mjx")
    why = ""
    if version not in VALIDATED_MJX:
        why = f"mujoco-mjx {version} is not one of the validated versions {', '.join(VALIDATED_MJX)}"
    else:
        for name in TARGETS:
            if getattr(importlib.import_module(name), "jax", None) is not jax:
                why = f"{name} no longer refers to jax as a module global"
    if why:
        warnings.warn(f"fast_step: {why}; the physics step is plain MJX (slower on a GPU, same results)", stacklevel=3)
    return not why


class _Installer:
    """Puts the stand-ins into MJX's modules while at least one fast_step is active (thread-safe, nestable)."""

    def __init__(self):
        self._lock, self._users, self._saved = threading.Lock(), 0, {}

    def enter(self) -> None:
        with self._lock:
            if self._users == 0:
                for name, parts in TARGETS.items():
                    module = importlib.import_module(name)
                    self._saved[name] = module.jax
                    module.jax = _stand_in(parts)
            self._users += 1

    def exit(self) -> None:
        with self._lock:
            self._users -= 1
            if self._users == 0:
                for name, real in self._saved.items():
                    importlib.import_module(name).jax = real
                self._saved.clear()


_INSTALLER = _Installer()


@contextlib.contextmanager
def fast_step(options: FastOptions | None) -> Iterator[bool]:
    """Trace an `mjx.step` inside this to bake in the substitutions of `options` (None: plain MJX). Yields whether
    they apply (False on an MJX version it was not validated with)."""
    if options is None or not supported():
        yield False
        return
    _INSTALLER.enter()
    token = _ACTIVE.set(options)
    try:
        yield True
    finally:
        _ACTIVE.reset(token)
        _INSTALLER.exit()
