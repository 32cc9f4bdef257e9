"""Trajectory limits against the autopilot's: what a trajectory uses, and whether it may fly.

An autopilot reshapes setpoints beyond its own limits (ArduCopter GUIDED shapes position +
velocity + acceleration targets with WP_SPD, WP_ACC, the lean angle and PSC_JERK_NE; PX4 limits
speed and tilt), so a trajectory planned with larger limits is not flown as planned. The
tracker compares, per quantity, the largest horizontal value the trajectory really reaches
(exactly, per polynomial piece: :func:`trajectory_usage`) with the autopilot's limit
(:class:`VehicleLimitValues`, read from its parameters), and refuses the trajectory, or flies it
with a warning, when one exceeds it (:func:`check_limits`). The lean angle bounds the
horizontal acceleration at constant altitude by ``g tan(angle)``.

Horizontal components only: the autopilot parameters above are horizontal limits (vertical
ones are separate parameters; ftop's trajectories fly at a constant altitude).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from ..planning.trajectory import Segment
from ..planning.transition import PrefixedTrajectory
from .autopilot import Autopilot, autopilot_named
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

GRAVITY = 9.80665  # m/s^2
LIMIT_CHECK_MODES = ("refuse", "warn")
#: Relative tolerance: a planner meets its limits to ~1e-9 (hull constraints), not exactly.
TOLERANCE = 1e-6


@dataclass(frozen=True)
class VehicleLimitValues:
    """The autopilot's horizontal limits (SI; None = the parameter could not be read).

    Attributes:
        autopilot: ``ardupilot`` or ``px4``.
        v_max: speed, m/s. a_max: acceleration, m/s^2. lean_angle_max: rad. j_max: m/s^3.
        parameters: parameter name -> raw value (autopilot's units) of every parameter read.
        sources: quantity -> the parameter name it came from.
    """

    autopilot: str
    v_max: float | None
    a_max: float | None
    lean_angle_max: float | None
    j_max: float | None
    parameters: Mapping[str, float] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def lean_acceleration_max(self) -> float | None:
        """Horizontal acceleration the lean angle allows at constant altitude, g tan(angle)."""
        if self.lean_angle_max is None:
            return None
        return GRAVITY * math.tan(self.lean_angle_max)


def vehicle_limits_from_parameters(
    autopilot: Autopilot, values: Mapping[str, float | None]
) -> VehicleLimitValues:
    """Limits from parameter values; per quantity the first parameter of the list that was read.

    ``values`` maps a parameter name to its raw value, or None if the autopilot did not answer.
    Non-finite or non-positive values count as not read (a limit of 0 is no limit to check).
    """
    chosen: dict[str, tuple[LimitParameter, float]] = {}
    for parameter in autopilot.limit_parameters:
        raw = values.get(parameter.name)
        if raw is None or not math.isfinite(raw) or raw <= 0 or parameter.quantity in chosen:
            continue
        chosen[parameter.quantity] = (parameter, float(raw))

    def si(quantity: str) -> float | None:
        if quantity not in chosen:
            return None
        parameter, raw = chosen[quantity]
        return raw * parameter.scale

    return VehicleLimitValues(
        autopilot=autopilot.name,
        v_max=si("speed"),
        a_max=si("acceleration"),
        lean_angle_max=si("lean_angle"),
        j_max=si("jerk"),
        parameters={k: float(v) for k, v in values.items() if v is not None},
        sources={quantity: parameter.name for quantity, (parameter, _) in chosen.items()},
    )


@dataclass(frozen=True)
class TrajectoryUsage:
    """Largest horizontal speed (m/s), acceleration (m/s^2) and jerk (m/s^3) a trajectory reaches.

    ``declared_*``: the limits it was planned with (Trajectory.msg v_max, a_max, j_max; None =
    not given).
    """

    speed: float
    acceleration: float
    jerk: float
    declared_v_max: float | None = None
    declared_a_max: float | None = None
    declared_j_max: float | None = None


def _max_norm_quadratic(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, length: float) -> float:
    """Maximum over s in [0, length] of |c0 + c1 s + c2 s^2| (2-vectors), exactly."""
    candidates = [0.0, length]
    # d/ds |f|^2 = 2 f . f' : a cubic in s.
    cubic = np.array(
        [
            2.0 * c2 @ c2,
            3.0 * c1 @ c2,
            c1 @ c1 + 2.0 * c0 @ c2,
            c0 @ c1,
        ]
    )
    if np.any(np.abs(cubic) > 0):
        for root in np.roots(np.trim_zeros(cubic, "f")):
            if abs(root.imag) <= 1e-9 * max(1.0, abs(root.real)) and 0 < root.real < length:
                candidates.append(float(root.real))
    s = np.array(candidates)
    values = c0[None, :] + c1[None, :] * s[:, None] + c2[None, :] * s[:, None] ** 2
    return float(np.linalg.norm(values, axis=1).max())


def segment_usage(segment: Segment) -> tuple[float, float, float]:
    """(speed, acceleration, jerk) maxima of one segment's horizontal motion, exactly.

    Each polynomial piece ``p(s) = c0 + c1 s + c2 s^2 + c3 s^3`` has velocity ``c1 + 2 c2 s +
    3 c3 s^2`` (its norm's maximum is at an end or at a root of a cubic), acceleration ``2 c2 +
    6 c3 s`` (linear: the maximum norm is at an end) and constant jerk ``6 c3``.
    """
    if segment.duration <= 0:
        return 0.0, 0.0, 0.0
    starts, coefficients = segment.pieces()
    ends = np.append(starts[1:], segment.start_time + segment.duration)
    speed = acceleration = jerk = 0.0
    for start, end, c in zip(starts, ends, coefficients, strict=True):
        length = float(end - start)
        if length <= 0:
            continue
        h = c[:, :2]
        speed = max(speed, _max_norm_quadratic(h[1], 2.0 * h[2], 3.0 * h[3], length))
        acceleration = max(
            acceleration,
            float(np.linalg.norm(2.0 * h[2])),
            float(np.linalg.norm(2.0 * h[2] + 6.0 * h[3] * length)),
        )
        jerk = max(jerk, float(np.linalg.norm(6.0 * h[3])))
    return speed, acceleration, jerk


def trajectory_usage(
    trajectory: PrefixedTrajectory,
    *,
    declared_v_max: float | None = None,
    declared_a_max: float | None = None,
    declared_j_max: float | None = None,
) -> TrajectoryUsage:
    """Horizontal maxima over the transition and the loop of a trajectory (exact)."""
    segments: Iterable[Segment] = (*trajectory.transition, *trajectory.loop.segments)
    maxima = np.array([segment_usage(segment) for segment in segments]).max(axis=0)
    return TrajectoryUsage(
        float(maxima[0]), float(maxima[1]), float(maxima[2]),
        declared_v_max, declared_a_max, declared_j_max,
    )


@dataclass(frozen=True)
class LimitViolation:
    """One quantity of a trajectory above the autopilot's limit.

    Attributes:
        quantity: ``speed``, ``acceleration``, ``lean`` or ``jerk``; trajectory_value and
            vehicle_limit in SI units (m/s, m/s^2, m/s^2 for the lean angle's g tan(angle),
            m/s^3); parameter: the autopilot parameter(s) behind the limit.
        unknown: the limit could not be read from the autopilot (vehicle_limit is 0).
    """

    quantity: str
    trajectory_value: float
    vehicle_limit: float
    parameter: str
    unknown: bool = False

    @property
    def excess(self) -> float:
        """How much the trajectory exceeds the limit (SI units of the quantity)."""
        return self.trajectory_value - self.vehicle_limit

    def describe(self) -> str:
        """One line: which limit, by how much."""
        unit = {"speed": "m/s", "acceleration": "m/s^2", "lean": "m/s^2", "jerk": "m/s^3"}[
            self.quantity
        ]
        if self.unknown:
            return (f"{self.quantity}: the autopilot's limit ({self.parameter}) could not be "
                    f"read; the trajectory reaches {self.trajectory_value:.3f} {unit}")
        what = "g tan(lean angle)" if self.quantity == "lean" else self.quantity
        return (
            f"{what} {self.trajectory_value:.3f} {unit} exceeds the autopilot's "
            f"{self.vehicle_limit:.3f} {unit} ({self.parameter}) by {self.excess:.3f} {unit} "
            f"({100.0 * self.excess / self.vehicle_limit:.1f} %)"
        )


def check_limits(usage: TrajectoryUsage, vehicle: VehicleLimitValues) -> list[LimitViolation]:
    """Every quantity the trajectory uses beyond the autopilot's limit (empty: it may fly).

    A limit the autopilot did not report is a violation with ``unknown=True``: the tracker
    cannot tell whether the trajectory would be reshaped.
    """
    names = {q: vehicle.sources.get(q, "/".join(_names(vehicle.autopilot, q)))
             for q in ("speed", "acceleration", "lean_angle", "jerk")}
    checks = [
        ("speed", usage.speed, vehicle.v_max, names["speed"]),
        ("acceleration", usage.acceleration, vehicle.a_max, names["acceleration"]),
        ("lean", usage.acceleration, vehicle.lean_acceleration_max, names["lean_angle"]),
        ("jerk", usage.jerk, vehicle.j_max, names["jerk"]),
    ]
    violations = []
    for quantity, value, limit, parameter in checks:
        if limit is None:
            violations.append(LimitViolation(quantity, value, 0.0, parameter, unknown=True))
        elif value > limit * (1.0 + TOLERANCE):
            violations.append(LimitViolation(quantity, value, limit, parameter))
    return violations


def _names(autopilot: str, quantity: str) -> list[str]:
    return [p.name for p in autopilot_named(autopilot).limit_parameters if p.quantity == quantity]
