"""SIGINT and SIGTERM as a stop request: the one shutdown idiom of ftop's processes.

Every long-running ftop process (the nodes, ``ftop sitl-vehicle``, the demo) turns both signals
into a :class:`threading.Event` that its main loop watches, then runs its own orderly shutdown
(cancel a plan, the tracker's on_exit action, stop child processes) and exits with its status.
"""

from __future__ import annotations

import signal
import threading


def stop_on_signals() -> threading.Event:
    """Install handlers that set the returned event on SIGINT or SIGTERM (main thread only)."""
    stop = threading.Event()

    def request_stop(signum: int, frame: object) -> None:
        del signum, frame
        stop.set()

    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, request_stop)
    return stop
