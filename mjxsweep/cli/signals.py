"""Stopping on SIGINT, SIGTERM and SIGHUP: a handler that records the signal and raises `Stopped` in the main thread.

Installed by the console entry (mjxsweep.cli.entry) before JAX is imported, or by cli.main for in-process callers;
never by importing the library.
"""

import signal
import warnings


class _Received(list):
    armed: bool


class Stopped(BaseException):
    """SIGINT, SIGTERM or SIGHUP, raised in the main thread."""

    def __init__(self, signum: int):
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


def install_stop_handlers(raising: bool = True) -> tuple[dict, list[int]]:
    """Handlers that record the signal and (when `raising`) raise Stopped; a signal the parent set to be ignored
    stays ignored. Returns the previous handlers and the (growing) list of signals received.

    `raising=False` only records: for the imports, where an exception raised inside a native extension's
    initialisation aborts the process (SIGABRT, seen with a SIGINT 0.5 s into JAX's import). `arm(received)`
    makes the same handlers raise from then on."""
    received = _Received()
    received.armed = raising

    def stop(signum, _frame):
        received.append(signum)
        if received.armed:
            # A file object the exception drops between its open and its `with` (a read of the standard library's
            # own, say) is closed by the collector with a ResourceWarning: noise once the process is stopping.
            warnings.filterwarnings("ignore", category=ResourceWarning)
            raise Stopped(signum)

    previous = {}
    for s in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) is not signal.SIG_IGN:
            previous[s] = signal.signal(s, stop)
    return previous, received


def arm(received: list[int]) -> None:
    """From now on the handlers that recorded into `received` raise Stopped (see install_stop_handlers)."""
    received.armed = True
