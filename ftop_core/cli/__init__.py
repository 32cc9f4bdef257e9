"""The ``ftop`` command line.

:mod:`.commands` holds scenario, validate, bound and plan; :mod:`.simulation` holds simulate and
experiment. This module stays light: :func:`main` (the console script's entry point) imports
numpy and the planner only once it runs, so that Ctrl-C during those imports is reported in
one line like any other interruption.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from typing import Any

__all__ = ["EXIT_BAD_INPUT", "CommandError", "build_parser", "main", "write_samples_csv"]

_EXIT_INTERRUPTED = 130


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``ftop`` console script (:func:`ftop_core.cli.commands.main`)."""
    try:
        from .commands import main as run
    except KeyboardInterrupt:
        print("ftop: interrupted", file=sys.stderr)
        return _EXIT_INTERRUPTED
    return run(argv)


def __getattr__(name: str) -> Any:
    if name in __all__:
        from . import commands

        return getattr(commands, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
