"""The autopilot's limits from its parameters, and the tracker's verdict on a trajectory.

What a trajectory may use under a vehicle's limits is defined once, in
:mod:`ftop_core.planning.vehicle_limits` (the planner plans within the same caps that the
tracker checks here); this module adds what is MAVLink-specific: which autopilot parameters
hold the limits (:func:`vehicle_limits_from_parameters`) and the tracker's ``limits_check``
modes. The tracker compares, per quantity, the largest horizontal value the trajectory really
reaches (exactly, per polynomial piece: :func:`trajectory_usage`) with the autopilot's limit
(:class:`VehicleLimitValues`, read from its parameters), and refuses the trajectory, or flies it
with a warning, when one exceeds it (:func:`check_limits`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping

from ..planning.vehicle_limits import (
    GRAVITY,
    TOLERANCE,
    LimitViolation,
    TrajectoryUsage,
    VehicleLimitValues,
    check_limits,
    segment_usage,
    trajectory_usage,
)
from .autopilot import Autopilot
from .protocol import LimitParameter

__all__ = [
    "GRAVITY",
    "LIMIT_CHECK_MODES",
    "TOLERANCE",
    "LimitViolation",
    "TrajectoryUsage",
    "VehicleLimitValues",
    "check_limits",
    "segment_usage",
    "trajectory_usage",
    "vehicle_limits_from_parameters",
]

LIMIT_CHECK_MODES = ("refuse", "warn")


def vehicle_limits_from_parameters(
    autopilot: Autopilot, values: Mapping[str, float | None]
) -> VehicleLimitValues:
    """Limits from parameter values; per quantity the first parameter of the list that was read.

    ``values`` maps a parameter name to its raw value, or None if the autopilot did not answer.
    Non-finite or non-positive values count as not read (a limit of 0 is no limit to check).
    ``sources`` names, per quantity, the parameter it came from, or every alternative (``WP_SPD/
    WPNAV_SPEED``) when none was read.
    """
    chosen: dict[str, tuple[LimitParameter, float]] = {}
    alternatives: dict[str, list[str]] = {}
    for parameter in autopilot.limit_parameters:
        alternatives.setdefault(parameter.quantity, []).append(parameter.name)
        raw = values.get(parameter.name)
        if raw is None or not math.isfinite(raw) or raw <= 0 or parameter.quantity in chosen:
            continue
        chosen[parameter.quantity] = (parameter, float(raw))

    def si(quantity: str) -> float | None:
        if quantity not in chosen:
            return None
        parameter, raw = chosen[quantity]
        return raw * parameter.scale

    sources = {quantity: "/".join(names) for quantity, names in alternatives.items()}
    sources.update({quantity: parameter.name for quantity, (parameter, _) in chosen.items()})
    return VehicleLimitValues(
        autopilot=autopilot.name,
        v_max=si("speed"),
        a_max=si("acceleration"),
        lean_angle_max=si("lean_angle"),
        j_max=si("jerk"),
        parameters={k: float(v) for k, v in values.items() if v is not None},
        sources=sources,
    )
