"""Import MJX once, quietly: mujoco-mjx prints "Failed to import warp" to stdout when the optional Warp backend is
absent (harmless; we use the JAX backend), which would corrupt the JSON that `--json` commands print."""

import contextlib
import io

with contextlib.redirect_stdout(io.StringIO()):
    from mujoco import mjx  # noqa: F401

__all__ = ["mjx"]
