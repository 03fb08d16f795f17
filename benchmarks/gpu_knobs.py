"""A/B of speed knobs in ONE run on one device: each variant runs in its own process (XLA flags are read at start-up).

Usage: python benchmarks/gpu_knobs.py [variant ...]        (no argument: all variants, one after another)
       python benchmarks/gpu_knobs.py --profile            (kernel time table of the shipped setting)
Prints one line per variant and batch: compile s, run s (after a warm-up), configuration-steps/s.
Physics-changing variants (marked *) are speed probes only; adopting one needs the accuracy checks of
docs/physics.md.
"""

from __future__ import annotations

import dataclasses
import gzip
import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

COMMAND_BUFFER = ("--xla_gpu_enable_command_buffer=FUSION,CUBLAS,CUBLASLT,CUSTOM_CALL,CUDNN,CONDITIONAL,WHILE "
                  "--xla_gpu_graph_min_graph_size=1")
VARIANTS = {  # name: (XLA_FLAGS, model edits, RunSpec edits)
    "shipped": ("", {}, {}),
    "library-cholesky": ("", {}, {"unrolled_cholesky": False, "masked_solver_loop": False}),
    "command-buffer-while": (COMMAND_BUFFER, {}, {}),
    "while-solver-loop": ("", {}, {"masked_solver_loop": False}),
    "unroll2": ("", {}, {"unroll": 2}),
    "line-search-scan": ("", {}, {"unroll_line_search": False}),
    "static-gathers": ("", {}, {"static_gathers": True}),
    "no-eulerdamp*": ("", {"no_eulerdamp": True}, {}),
    "condim1*": ("", {"condim": 1}, {}),
    "no-knee-limit*": ("", {"no_limit": True}, {}),
    "cg*": ("", {"solver": "CG"}, {}),
    "line-search-4": ("", {"ls_iterations": 4}, {}),  # the model's cap before 2 (MJX: the same verdicts, docs/physics.md)
    "trims+cmdbuf*": (COMMAND_BUFFER, {"no_eulerdamp": True, "condim": 1, "no_limit": True}, {}),
    "cg+trims+cmdbuf*": (COMMAND_BUFFER, {"no_eulerdamp": True, "condim": 1, "no_limit": True, "solver": "CG"}, {}),
}


def edit_model(m, no_eulerdamp=False, condim=None, no_limit=False, solver=None, ls_iterations=None):
    import mujoco

    if ls_iterations is not None:
        m.opt.ls_iterations = ls_iterations
    if no_eulerdamp:
        m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_EULERDAMP
    if condim is not None:
        m.pair_dim[:] = condim
    if no_limit:
        m.jnt_limited[:] = 0
    if solver:
        m.opt.solver = getattr(mujoco.mjtSolver, f"mjSOL_{solver}")


def run_variant(name: str, batches: list[int], duration_s: float) -> None:
    import jax
    import mujoco
    import numpy as np

    from mjxsweep._mjx import mjx
    from mjxsweep.bench import _random_params
    from mjxsweep.config import make_config
    from mjxsweep.sweep import prepare, simulate_chunk

    _, model_edits, spec_edits = VARIANTS[name]
    cfg = make_config({"duration_s": duration_s, "final_window_s": min(0.2, duration_s / 2)})
    dev = jax.devices()[0]
    sim = prepare(cfg, 128, dev)
    edit_model(sim.mj_model, **model_edits)
    model = mjx.put_model(sim.mj_model, device=dev)
    mj_data = mujoco.MjData(sim.mj_model)  # the constraint rows depend on the edits
    mj_data.qpos[:] = np.asarray(sim.data0.qpos)
    mujoco.mj_forward(sim.mj_model, mj_data)
    data0 = mjx.put_data(sim.mj_model, mj_data, device=dev)
    spec = dataclasses.replace(sim.spec, **spec_edits)
    for b in batches:
        p = _random_params(cfg, b)
        t0 = time.perf_counter()
        exe = simulate_chunk.lower(model, data0, p, spec).compile()
        c = time.perf_counter() - t0
        jax.block_until_ready(exe(model, data0, p))  # warm-up
        t1 = time.perf_counter()
        out = jax.block_until_ready(exe(model, data0, p))
        r = time.perf_counter() - t1
        final = float(out.heights[:, -1].mean())
        print(f"{name:22s} {b:7d} {c:9.2f} {r:8.3f} {b * cfg.n_steps / r:12.3g}  mean final h {final:.5f} m", flush=True)


def profile(batch: int = 65536, n_steps: int = 100, top: int = 30, variant: str = "shipped") -> None:
    """Kernel time by name over `n_steps` physics steps of a variant's RunSpec (jax.profiler, perfetto JSON)."""
    import jax

    from mjxsweep.bench import _random_params
    from mjxsweep.config import make_config
    from mjxsweep.sweep import prepare, simulate_chunk

    cfg = make_config({"duration_s": n_steps / 1000, "final_window_s": n_steps / 2000})
    dev = jax.devices()[0]
    sim = prepare(cfg, 128, dev)
    p = _random_params(cfg, batch)
    spec = dataclasses.replace(sim.spec, **VARIANTS[variant][2])
    exe = simulate_chunk.lower(sim.model, sim.data0, p, spec).compile()
    jax.block_until_ready(exe(sim.model, sim.data0, p))
    log = Path(f"/tmp/mjxsweep-trace-{variant}-{batch}")
    with jax.profiler.trace(str(log), create_perfetto_trace=True):
        t0 = time.perf_counter()
        jax.block_until_ready(exe(sim.model, sim.data0, p))
        wall = time.perf_counter() - t0
    trace = json.load(gzip.open(next(log.rglob("perfetto_trace.json.gz"))))
    events = trace["traceEvents"] if isinstance(trace, dict) else trace
    names = {e["pid"]: e["args"]["name"] for e in events if e.get("ph") == "M" and e.get("name") == "process_name"}
    gpu = [e for e in events if e.get("ph") == "X" and "GPU" in names.get(e.get("pid"), "").upper()
           and "dur" in e]
    by_name: dict[str, list[float]] = {}
    for e in gpu:
        by_name.setdefault(e["name"], []).append(e["dur"])
    total = sum(sum(v) for v in by_name.values())
    print(f"{variant}, batch {batch}, {n_steps} steps: wall {wall:.3f} s, {len(gpu)} device events "
          f"({len(gpu) / n_steps:.0f} per step), device busy {total / 1e6:.3f} s")
    hlo = exe.as_text()
    scopes = kernel_scopes(hlo)
    ranked = sorted(by_name.items(), key=lambda kv: -sum(kv[1]))
    for k, v in ranked[:top]:
        scope, shape = scopes.get(k, ("?", ""))
        print(f"{sum(v) / 1e3:9.1f} ms {len(v) / n_steps:6.1f}/step {sum(v) / len(v):8.1f} us  {k[:40]:40s} "
              f"{scope}  [{shape}]"[:200])
    detail = os.environ.get("PROFILE_HLO_DETAIL")  # a path: the HLO of the top kernels, for reading
    if detail:
        with open(detail, "a") as fh:
            for k, _ in ranked[:8]:
                fh.write(f"==== {variant} batch {batch}: {k}\n{hlo_of(hlo, k)}\n")
    by_scope: dict[str, list[float]] = {}
    for k, v in by_name.items():
        by_scope.setdefault(scopes.get(k, ("(library or copy)",))[0], []).extend(v)
    print("by named scope (kernels per step, device time):")
    for k, v in sorted(by_scope.items(), key=lambda kv: -sum(kv[1])):
        print(f"{sum(v) / 1e3:9.1f} ms {len(v) / n_steps:6.1f}/step  {k}")


SCOPE_NOISE = re.compile(r"^(vmap\(.*\)|while|body|cond|closed_call|jvp\(.*\)|checkpoint|remat|branch_\d+_fun|"
                         r"jit\(.*\)|pjit|scan|eval_jaxpr)$")


def kernel_scopes(hlo_text: str, depth: int = 5) -> dict[str, tuple[str, str]]:
    """Kernel name -> (named-scope path, result shape) of its HLO instruction (JAX transforms and the primitive
    dropped, `depth` levels). Kernel names are HLO names with '.' written as '_' (fusion.1 -> fusion_1)."""
    scopes = {}
    for name, shape, op_name in re.findall(
            r'^\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=\s*(\S+).*?metadata=\{op_name="([^"]*)"', hlo_text, re.M):
        parts = [p for p in op_name.split("/")[:-1] if not SCOPE_NOISE.match(p)]
        scopes[name.replace(".", "_")] = ("/".join(parts[:depth]) or "(top)", shape[:40])
    return scopes


def hlo_of(hlo_text: str, kernel: str, limit: int = 4000) -> str:
    """The HLO instruction behind a kernel name and the computation it calls (truncated), for reading."""
    lines = hlo_text.splitlines()
    for line in lines:
        m = re.match(r"\s*(?:ROOT\s+)?%?([\w.\-]+)\s*=", line)
        if m and m.group(1).replace(".", "_") == kernel:
            called = re.search(r"calls=%?([\w.\-]+)", line)
            body = ""
            if called:
                start = next((i for i, x in enumerate(lines) if re.match(rf"\s*%?{re.escape(called.group(1))}\s", x)),
                             None)
                if start is not None:
                    end = next((i for i in range(start, len(lines)) if lines[i].startswith("}")), start)
                    body = "\n".join(lines[start:end + 1])
            return (line + "\n" + body)[:limit]
    return "(not found)"


def main(argv: list[str]) -> None:
    batches = [int(b) for b in os.environ.get("KNOB_BATCHES", "4725,131072").split(",")]
    duration_s = float(os.environ.get("KNOB_DURATION_S", "2.0"))
    if argv[:1] == ["--profile"]:  # --profile [VARIANT] [BATCH ...]
        variant = argv[1] if len(argv) > 1 and argv[1] in VARIANTS else "shipped"
        for b in [a for a in argv[1:] if a.isdigit()] or ["65536"]:
            profile(batch=int(b), variant=variant)
        return
    if argv[:1] == ["--one"]:
        run_variant(argv[1], batches, duration_s)
        return
    print(f"{'variant':22s} {'batch':>7s} {'compile s':>9s} {'run s':>8s} {'cfg-steps/s':>12s}", flush=True)
    for name in argv or list(VARIANTS):
        env = dict(os.environ, XLA_FLAGS=(os.environ.get("XLA_FLAGS", "") + " " + VARIANTS[name][0]).strip())
        subprocess.run([sys.executable, __file__, "--one", name], env=env, check=False)


if __name__ == "__main__":
    main(sys.argv[1:])
