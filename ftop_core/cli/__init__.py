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

__all__ = ["EXIT_BAD_INPUT", "CommandError", "build_parser", "console", "main",
           "write_samples_csv"]


def console() -> int:
    """Entry point of the ``ftop`` console script and of ``python -m ftop_core.cli``.

    :func:`main` for a process that ends when it returns: SIGINT stays ignored from then on.
    The exit status is decided (and any output is in place); CPython would otherwise restore
    the default action during its teardown, and a Ctrl-C there would kill the process by
    SIGINT after completed work.
    """
    return main(exiting=True)


def main(argv: Sequence[str] | None = None, *, exiting: bool = False) -> int:
    """Run the ``ftop`` command (:func:`ftop_core.cli.commands.main`); the exit status.

    ``exiting``: the process ends after this (:func:`console`); otherwise the caller's SIGINT
    handler is restored.
    """
    import signal

    from .interrupt import EXIT_INTERRUPTED, install

    command = ["ftop"]
    installed = install(command, deferred=True)  # commands.main takes this handler over
    try:
        try:
            from .commands import main as run
        finally:
            if installed is not None:
                installed[0].resume()
        return run(argv)
    except KeyboardInterrupt:
        print(f"{command[0]}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    finally:
        if installed is not None:
            signal.signal(signal.SIGINT, signal.SIG_IGN if exiting else installed[1])


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import commands

        return getattr(commands, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
