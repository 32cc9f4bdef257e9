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


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftop`` console script (:func:`ftop_core.cli.commands.main`)."""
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
            signal.signal(signal.SIGINT, installed[1])


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import commands

        return getattr(commands, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
