"""Where a parameter's value comes from: set explicitly, the problem file, or the default.

The rule of planner_node, which estimator_node and synthetic_field follow for
``sampling_rate_hz``: a value comes from the problem file unless its parameter was set
explicitly (an override at start-up: ``-p``, a parameter file, a launch file's parameters; or a
set at run time, whatever the value); a parameter left at its default never overrides the file;
without a problem file, the default applies. Once set, a parameter stays explicit.

Pure functions and one small dataclass; the only contact with rclpy is reading a node's
start-up overrides (:func:`overridden_at_startup`).
"""

from __future__ import annotations

from collections.abc import Collection, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from ftop_core.planning.problem import RANGES

if TYPE_CHECKING:  # pragma: no cover - typing only
    from rclpy.node import Node

    from ftop_core.planning.problem import Problem

__all__ = [
    "DEFAULT_SAMPLING_RATE_HZ",
    "SAMPLING_RATE_RANGE_HZ",
    "SOURCE_DEFAULT",
    "SOURCE_FILE",
    "SOURCE_PARAMETER",
    "SamplingRate",
    "overridden_at_startup",
    "resolve_sampling_rate",
    "value_source",
]

SOURCE_PARAMETER, SOURCE_FILE, SOURCE_DEFAULT = "parameter", "file", "default"

#: Default of every node's ``sampling_rate_hz``, Hz: used only without a problem file.
DEFAULT_SAMPLING_RATE_HZ = 1.0
#: Range of ``sampling_rate_hz``, Hz: the problem's accepted range (the estimator and the field
#: hold a file's rate to it too).
SAMPLING_RATE_RANGE_HZ = (RANGES["rate_hz"].low, RANGES["rate_hz"].high)


def overridden_at_startup(node: Node, names: Iterable[str]) -> set[str]:
    """The names among ``names`` given a value at start-up (``-p``, ``--params-file``, launch).

    Call it before or after declaring the parameters: rclpy keeps the overrides it was started
    with (there is no public accessor; ``_parameter_overrides`` is what ``declare_parameter``
    reads them from).
    """
    overrides = node._parameter_overrides
    return {name for name in names if name in overrides}


def value_source(name: str, explicit: Collection[str], has_file: bool) -> str:
    """Where parameter ``name``'s value comes from under the rule of the module docstring.

    Returns SOURCE_PARAMETER if ``name`` is in ``explicit``, else SOURCE_FILE if a problem file
    is in force, else SOURCE_DEFAULT.
    """
    if name in explicit:
        return SOURCE_PARAMETER
    return SOURCE_FILE if has_file else SOURCE_DEFAULT


@dataclass(frozen=True)
class SamplingRate:
    """A sampling rate f_s (Hz) and its source ("parameter", "file" or "default")."""

    hz: float
    source: str

    def __str__(self) -> str:
        return f"{self.hz:g} Hz ({self.source})"


def resolve_sampling_rate(
    parameter_hz: float, explicit: Collection[str], file_problem: Problem | None
) -> SamplingRate:
    """The sampling rate: the parameter if set, else the problem file's, else the default.

    That is ``sampling_rate_hz`` if set explicitly, else the problem file's ``sampling.rate_hz``,
    else :data:`DEFAULT_SAMPLING_RATE_HZ`.

    Args:
        parameter_hz: the current value of the ``sampling_rate_hz`` parameter, Hz.
        explicit: names of the parameters set explicitly (start-up overrides, run-time sets).
        file_problem: the problem of the ``problem_file`` in force (None: no file).
    """
    source = value_source("sampling_rate_hz", explicit, file_problem is not None)
    if source == SOURCE_PARAMETER:
        return SamplingRate(float(parameter_hz), source)
    if source == SOURCE_FILE:
        assert file_problem is not None
        return SamplingRate(float(file_problem.sampling_rate), source)
    return SamplingRate(DEFAULT_SAMPLING_RATE_HZ, source)
