"""Trace-time substitutions that make MJX's step cheap for tiny models; the physics is unchanged.

`fast_step()` wraps the tracing of one `mjx.step` (the substitutions are baked into the traced program, and the
library functions are restored on exit):

- Cholesky. MJX factors the mass matrix and the Newton Hessian with `jax.scipy.linalg.cho_factor` / `cho_solve`.
  On a GPU these become batched cuSOLVER `potrf` and cuBLAS `trsm` calls, which for the leg's 3×3 matrices cost
  more than the rest of the step (≈ 110 µs per factorisation at batch 65 536 on an H100, measured with
  `benchmarks/gpu_knobs.py --profile`). Here matrices up to `MAX_UNROLLED` rows are factored by the same algorithm
  written out entry by entry, which XLA fuses; larger ones keep the library call. Float32 either way; only the
  rounding order differs (tests/test_physics.py checks MJX against MuJoCo C with it).
- Solver loops (optional). MJX runs the constraint solver in a `lax.while_loop`, whose condition the GPU copies
  to the host after every iteration, and each line search in a `lax.scan` of `opt.ls_iterations` masked steps.
  With `solver_iterations` set (and at most `MAX_MASKED_ITERATIONS`), the first becomes a fixed sequence of that
  many masked iterations (MJX's condition stops at `opt.iterations` anyway) and the second is unrolled: the same results, one straight-line program
  that XLA fuses into fewer kernels, and no host round trip.
- Static gathers (optional). MJX picks rows of small per-body arrays with index arrays fixed by the model
  (`scan._take`, and `x[[..], [..]]` such as the inertia's upper triangle in `com_pos`). Vmapped, each becomes an
  XLA gather whose output puts the index axis before the batch axis; at batch 262 144 on an H100 the one in
  `com_pos` alone took 0.70 ms of a 3.2 ms step. With `static_gathers`, index arrays of at most
  `MAX_STATIC_INDICES` entries that are known at trace time are written as static slices joined by a
  concatenate: the same values bit for bit, in a layout that keeps the batch axis first. Off by default: on a
  CPU the rollout got 1.2x slower with it; on an H100, 1.05x faster at batch 262 144 but 5-7 % slower at 4725 and
  at 65 536 (the sweep's GPU chunk), with 2-4 s more compile (XLA's reductions replace the gather; BENCHMARKS.md).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator

import jax
import jax.numpy as jnp
import numpy as np

MAX_UNROLLED = 16  # rows; the unrolled code grows as n³/6 multiply-adds
MAX_STATIC_INDICES = 64  # entries of a trace-time index array written as static slices (more: XLA's gather)
MAX_MASKED_ITERATIONS = 8  # a longer solver loop stays MJX's while loop (the masked form is written out in full)
SOLVER_MODULE = "mujoco.mjx._src.solver"  # the only loops the substitution touches are those of MJX's solver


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


def _static_index(idx, n: int) -> np.ndarray | None:
    """`idx` as non-negative indices when it is a 1-D integer list/array known at trace time (a Tracer is neither)
    with 1 to `MAX_STATIC_INDICES` entries in [-n, n); otherwise None (the library's gather then applies)."""
    if not isinstance(idx, (list, np.ndarray)):
        return None
    a = np.asarray(idx)
    if a.ndim != 1 or not 0 < a.size <= MAX_STATIC_INDICES or a.dtype.kind not in "iu" or (a < -n).any() \
            or (a >= n).any():
        return None
    return np.where(a < 0, a + n, a)


def static_take_rows(x: jax.Array, idx: np.ndarray) -> jax.Array | None:
    """x[idx] along axis 0 for a 1-D integer index array known at trace time, as static slices of the runs of
    consecutive indices joined by one concatenate; None where that does not apply (see `_static_index`)."""
    idx = _static_index(idx, x.shape[0])
    if idx is None:
        return None
    runs, start = [], 0
    for k in range(1, idx.size + 1):
        if k == idx.size or idx[k] != idx[k - 1] + 1:
            runs.append(x[int(idx[start]):int(idx[k - 1]) + 1])
            start = k
    return runs[0] if len(runs) == 1 else jnp.concatenate(runs, axis=0)


def _small(a: jax.Array) -> bool:
    return a.ndim == 2 and a.shape[0] == a.shape[1] and a.shape[0] <= MAX_UNROLLED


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


@contextlib.contextmanager
def fast_step(unrolled_cholesky: bool = True, solver_iterations: int | None = None,
              unroll_line_search: bool = True, static_gathers: bool = False) -> Iterator[None]:
    """While active, MJX's Cholesky calls on small 2-D matrices use the unrolled code, (with
    `solver_iterations`, the model's `opt.iterations`) its solver loop is a fixed sequence of masked iterations
    and its line search is unrolled, and (with `static_gathers`) its small trace-time gathers are static slices."""
    linalg, lax = jax.scipy.linalg, jax.lax
    library_factor, library_solve = linalg.cho_factor, linalg.cho_solve
    library_while, library_scan = lax.while_loop, lax.scan
    masked = None
    if solver_iterations and solver_iterations <= MAX_MASKED_ITERATIONS:
        masked = masked_while_loop(solver_iterations)

    def cho_factor(a, lower=False, overwrite_a=False, check_finite=True):
        a = jnp.asarray(a)
        if lower or not _small(a):
            return library_factor(a, lower=lower, overwrite_a=overwrite_a, check_finite=check_finite)
        return cholesky_upper(a), False

    def cho_solve(c_and_lower, b, overwrite_b=False, check_finite=True):
        c, lower = c_and_lower
        c, b = jnp.asarray(c), jnp.asarray(b)
        if lower or not _small(c) or b.ndim not in (1, 2) or b.shape[0] != c.shape[0]:
            return library_solve(c_and_lower, b, overwrite_b=overwrite_b, check_finite=check_finite)
        return cho_solve_upper(c, b)

    def while_loop(cond_fun, body_fun, init_val):
        if masked is not None and getattr(body_fun, "__module__", "") == SOLVER_MODULE:
            return masked(cond_fun, body_fun, init_val)
        return library_while(cond_fun, body_fun, init_val)

    def scan(f, init, xs=None, length=None, **kwargs):
        if masked is not None and unroll_line_search and getattr(f, "__module__", "") == SOLVER_MODULE:
            kwargs["unroll"] = True
        return library_scan(f, init, xs, length, **kwargs)

    patches = [(lax, "while_loop", while_loop), (lax, "scan", scan)]  # (owner, attribute, replacement)
    if unrolled_cholesky:
        patches += [(linalg, "cho_factor", cho_factor), (linalg, "cho_solve", cho_solve)]
    if static_gathers:
        patches += _static_gather_patches()
    saved = [(owner, name, getattr(owner, name)) for owner, name, _ in patches]
    for owner, name, replacement in patches:
        setattr(owner, name, replacement)
    try:
        yield
    finally:
        for owner, name, library in saved:
            setattr(owner, name, library)


def _static_gather_patches() -> list[tuple[object, str, Callable]]:
    """Replacements for MJX's `scan._take` and for Tracer indexing (`x[idx]`), with static slices where
    `_static_index` applies and the library call everywhere else."""
    from jax._src.numpy import indexing  # Tracer.__getitem__ looks `indexing.rewriting_take` up at call time
    from mujoco.mjx._src import scan as mjx_scan

    library_take, library_rewriting_take = mjx_scan._take, indexing.rewriting_take

    def take(obj, idx):  # the same pytree map as MJX's, its gather branch as static slices
        if isinstance(obj, np.ndarray):
            return library_take(obj, idx)

        def leaf(x):
            taken = static_take_rows(x, idx)
            return library_take(x, idx) if taken is None else taken

        return jax.tree_util.tree_map(leaf, obj)

    def rewriting_take(arr, idx, **kwargs):  # arr[idx] with idx one index array or a tuple of them (leading axes)
        parts = idx if isinstance(idx, tuple) else (idx,)
        arrays = [_static_index(p, d) for p, d in zip(parts, np.shape(arr))]
        if kwargs or not 0 < len(parts) <= np.ndim(arr) or any(a is None for a in arrays) \
                or len({a.size for a in arrays}) != 1:
            return library_rewriting_take(arr, idx, **kwargs)
        return jnp.stack([arr[tuple(int(a[k]) for a in arrays)] for k in range(arrays[0].size)])

    return [(mjx_scan, "_take", take), (indexing, "rewriting_take", rewriting_take)]
