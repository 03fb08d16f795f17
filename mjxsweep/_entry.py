"""The console entry (`mjxsweep`, `python -m mjxsweep`): the signal handlers first, then the CLI.

A SIGINT that arrives while JAX is being imported is raised inside one of JAX's Python callbacks, which swallows
it ("Exception ignored in _xla_gc_callback"), and the sweep then ran to the end and exited 0. So the handlers are
installed before anything heavy is imported, and they also record the signal, so that a sweep whose raised
exception was swallowed still stops at its next chunk (cli.main, sweep_to_file's stop_requested).
"""

import sys

from .signals import Stopped, install_stop_handlers


def main() -> int:
    handlers = install_stop_handlers()
    library_hook = sys.unraisablehook

    def unraisable(info):  # a stop raised inside a callback that swallows it: recorded already, no traceback
        if not isinstance(info.exc_value, (Stopped, KeyboardInterrupt)):
            library_hook(info)

    sys.unraisablehook = unraisable
    try:
        from .cli import main as cli_main  # imported only now: see the module docstring
    except Stopped as stop:  # stopped while the libraries were loading: nothing was started
        print(f"mjxsweep: stopped by {stop} before anything ran", file=sys.stderr)
        return 128 + stop.signum
    return cli_main(handlers=handlers)


if __name__ == "__main__":
    sys.exit(main())
