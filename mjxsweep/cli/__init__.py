"""The `mjxsweep` command: argparse front ends of the studies, device flags and the signal handlers.

`main` and `build_parser` are loaded on first use, so that `mjxsweep.cli.entry` installs its signal handlers before
JAX is imported."""


def __getattr__(name: str):
    if name in ("main", "build_parser"):
        from . import commands as _commands
        return getattr(_commands, name)
    raise AttributeError(f"module 'mjxsweep.cli' has no attribute {name!r}")
