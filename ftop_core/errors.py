"""Exceptions of the planner, each naming what failed and why."""

from __future__ import annotations

__all__ = ["PlanningError", "PlanFormatError"]


class PlanningError(ValueError):
    """The planner could not produce a trajectory; the message says which POI and why."""


class PlanFormatError(ValueError):
    """A plan file that is malformed, corrupt or from an unsupported version."""
