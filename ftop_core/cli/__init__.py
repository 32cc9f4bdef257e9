"""The ``ftop`` command line.

:mod:`.commands` holds scenario, validate, bound and plan; :mod:`.simulation` holds simulate and
experiment. This module stays light: :func:`main` (the console script's entry point) imports
numpy and the planner only once it runs, with SIGINT deferred until they are done, so that
Ctrl-C during those imports is reported in one line (exit 130) like any other interruption.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["EXIT_BAD_INPUT", "CommandError", "build_parser", "main", "write_samples_csv"]

_EXIT_INTERRUPTED = 130


class _StartUpInterrupt:
    """SIGINT handler while the commands are imported: remember it, answer it afterwards.

    A KeyboardInterrupt raised inside a C extension's import (numpy's) comes out as an
    ImportError with a long message, so during the imports SIGINT is only recorded; once they
    are done, the handler raises KeyboardInterrupt as Python's own would.
    """

    def __init__(self) -> None:
        self.importing = True
        self.received = False

    def __call__(self, signum: int, frame: object) -> None:
        if self.importing:
            self.received = True
            return
        raise KeyboardInterrupt


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftop`` console script (:func:`ftop_core.cli.commands.main`)."""
    import signal
    import threading

    handler = None
    previous: Any = None
    # only from the main thread, and an ignored SIGINT stays ignored (a background job)
    if (threading.current_thread() is threading.main_thread()
            and signal.getsignal(signal.SIGINT) is signal.default_int_handler):
        handler = _StartUpInterrupt()
        previous = signal.signal(signal.SIGINT, handler)
    try:
        try:
            from .commands import main as run
        finally:
            if handler is not None:
                handler.importing = False
        if handler is not None and handler.received:
            raise KeyboardInterrupt
        return run(argv)
    except KeyboardInterrupt:
        print("ftop: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED
    finally:
        if handler is not None:
            signal.signal(signal.SIGINT, previous)


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import commands

        return getattr(commands, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
