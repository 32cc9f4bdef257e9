"""Exceptions of the planner, each naming what failed and why."""

from __future__ import annotations

__all__ = ["PlanningError", "PlanCancelled", "PlanFormatError"]


class PlanningError(ValueError):
    """The planner could not produce a trajectory; the message says which POI and why."""


class PlanCancelled(PlanningError):
    """Planning was stopped by its caller (a newer request came, or the process shuts down).

    A progress callback raises it; nothing of the cancelled plan is returned.
    """


class PlanFormatError(ValueError):
    """A plan file that is malformed, corrupt or from an unsupported version."""
