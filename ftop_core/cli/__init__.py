"""The ``ftop`` command line.

:mod:`.commands` holds scenario, validate, bound and plan; :mod:`.simulation` holds simulate and
experiment.
"""

from .commands import EXIT_BAD_INPUT, CommandError, build_parser, main, write_samples_csv

__all__ = ["EXIT_BAD_INPUT", "CommandError", "build_parser", "main", "write_samples_csv"]
