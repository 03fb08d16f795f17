"""The console entry (`mjxsweep`, `python -m mjxsweep`): the signal handlers first, then the CLI.

A SIGINT that arrives while JAX is being imported was raised inside one of JAX's Python callbacks, which swallows
it ("Exception ignored in _xla_gc_callback"), and the sweep then ran to the end and exited 0; raised inside a
native extension's initialisation it aborted the process (SIGABRT). So the handlers are installed before anything
heavy is imported and only record the signal during the imports; afterwards a recorded signal ends the command
with one line, and the handlers raise from then on (they still record, so that a sweep whose raised exception was
swallowed stops at its next chunk: cli.main, sweep_to_file's stop_requested).
"""

import sys

from .signals import Stopped, arm, install_stop_handlers


def main() -> int:
    handlers = install_stop_handlers(raising=False)
    library_hook = sys.unraisablehook

    def unraisable(info):  # a stop raised inside a callback that swallows it: recorded already, no traceback
        if not isinstance(info.exc_value, (Stopped, KeyboardInterrupt)):
            library_hook(info)

    sys.unraisablehook = unraisable
    from .commands import main as cli_main  # imported only now: see the module docstring
    received = handlers[1]
    arm(received)  # raise from now on; a signal recorded before this line is handled here
    if received:  # stopped while the libraries were loading: nothing was started
        print(f"mjxsweep: stopped by {Stopped(received[0])} before anything ran", file=sys.stderr)
        return 128 + received[0]
    return cli_main(handlers=handlers)


if __name__ == "__main__":
    sys.exit(main())
