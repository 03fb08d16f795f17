"""Where the start-up of a paper-grid sweep goes, phase by phase, in this process (run it twice: the second run
shows a rerun, with the persistent caches of the first).

Usage: python benchmarks/rerun_split.py        (uses the CLI's JAX settings and MJXSWEEP_CACHE_DIR)
Phases: import, JAX backend start, the first host-to-device transfer (on a GPU: the allocator), `prepare`
(model build and placement), `make_backend` (program cache or tracing, lowering, XLA compile or cache load:
what `mjxsweep sweep` reports as compile, together with prepare) and the first chunk.
"""

import time

t0 = time.perf_counter()
import jax
import numpy as np

from mjxsweep.cli import _setup_jax
from mjxsweep.config import make_config
from mjxsweep.sweep import _grid_params, make_backend, plan_for, prepare


def main() -> None:
    _setup_jax(None)
    t1 = time.perf_counter()
    dev = jax.devices()[0]
    t2 = time.perf_counter()
    jax.device_put(np.ones(3, np.float32), dev).block_until_ready()
    t3 = time.perf_counter()
    cfg = make_config({})
    plan = plan_for(cfg, [dev])
    prepare(cfg, plan.grid.history_len, dev)
    t4 = time.perf_counter()
    run, _, _ = make_backend(cfg, plan, "mjx", [dev])  # prepares again (now warm), then loads or compiles
    t5 = time.perf_counter()
    rows = np.arange(plan.chunks.chunk_size) % plan.chunks.total_rows
    jax.block_until_ready(run(_grid_params(cfg, plan.grid, rows, plan.run_starts)))
    t6 = time.perf_counter()
    print(f"device {dev.platform} ({dev.device_kind}); import {t1 - t0:.2f} s, backend start {t2 - t1:.2f} s, "
          f"first transfer {t3 - t2:.3f} s, prepare {t4 - t3:.3f} s, make_backend {t5 - t4:.2f} s, "
          f"first chunk ({plan.chunks.chunk_size} rows) {t6 - t5:.2f} s")


if __name__ == "__main__":
    main()
