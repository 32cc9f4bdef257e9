"""The vehicle's limits, once: what a trajectory may use, for the planner and the tracker alike.

An autopilot reshapes setpoints beyond its own limits (ArduCopter GUIDED shapes position +
velocity + acceleration targets with WP_SPD, WP_ACC, the lean angle and PSC_JERK_NE; PX4 limits
speed and tilt), so a trajectory planned with larger limits is not flown as planned. Both sides
of ftop use the limits of this module, computed in one place (:func:`vehicle_caps`):

- the planner (planner_node's ``use_vehicle_limits``) plans within :func:`cap_limits` of its own
  limits, i.e. the smaller of each of its limits and the vehicle's caps;
- the tracker (tracker_node's ``limits_check``) compares what a received trajectory really
  reaches (:func:`trajectory_usage`: the exact horizontal maxima of every polynomial piece of
  the transition and the loop) with the same caps (:func:`check_limits`).

So a trajectory planned within the vehicle's limits is never refused for them (a property test,
``tests/test_limit_agreement.py``, plans and replans random problems within random limit sets
and runs the tracker's check on every published trajectory).

The caps (horizontal, SI units): ``speed`` <= v_max, ``acceleration`` <= a_max, ``lean``:
acceleration <= g tan(lean_angle_max) (the lean angle bounds the horizontal acceleration at
constant altitude), ``jerk`` <= j_max. A limit the autopilot did not report is unknown: the
planner cannot plan within it, and the tracker refuses (it cannot tell whether the trajectory
would be reshaped) unless its ``limits_check`` is ``warn``.

Horizontal components only: the autopilot parameters above are horizontal limits (vertical ones
are separate parameters; ftop's trajectories fly at a constant altitude). The planner's own
constraints bound the full 3-D norms, which is never less strict.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from .trajectory import Segment
from .transition import PrefixedTrajectory

__all__ = [
    "GRAVITY",
    "QUANTITIES",
    "TOLERANCE",
    "CappedLimits",
    "LimitCap",
    "LimitViolation",
    "TrajectoryUsage",
    "VehicleLimitValues",
    "cap_limits",
    "check_limits",
    "segment_usage",
    "trajectory_usage",
    "vehicle_caps",
]

GRAVITY = 9.80665  # m/s^2
#: The limited quantities, in the order of :func:`vehicle_caps` (TrackerState.refused_quantities).
QUANTITIES = ("speed", "acceleration", "lean", "jerk")
#: Relative tolerance: a planner meets its limits to ~1e-9 (hull constraints), not exactly.
TOLERANCE = 1e-6

_UNITS = {"speed": "m/s", "acceleration": "m/s^2", "lean": "m/s^2", "jerk": "m/s^3"}
#: The field of VehicleLimitValues behind each quantity (a parameter name when none is known).
_FIELDS = {"speed": "v_max", "acceleration": "a_max", "lean": "lean_angle_max", "jerk": "j_max"}
#: The planning limit each quantity caps.
_CAPPED = {"speed": "v_max", "acceleration": "a_max", "lean": "a_max", "jerk": "j_max"}


@dataclass(frozen=True)
class VehicleLimitValues:
    """The autopilot's horizontal limits (SI; None = unknown: not reported, or not read).

    Attributes:
        autopilot: ``ardupilot``, ``px4`` or "" (not known).
        v_max: speed, m/s. a_max: acceleration, m/s^2. lean_angle_max: rad. j_max: m/s^3.
        parameters: parameter name -> raw value (autopilot's units) of every parameter read.
        sources: quantity (``speed``, ``acceleration``, ``lean_angle``, ``jerk``) -> the
            autopilot parameter(s) it comes from (for messages).
    """

    autopilot: str = ""
    v_max: float | None = None
    a_max: float | None = None
    lean_angle_max: float | None = None
    j_max: float | None = None
    parameters: Mapping[str, float] = field(default_factory=dict)
    sources: Mapping[str, str] = field(default_factory=dict)

    @property
    def lean_acceleration_max(self) -> float | None:
        """Horizontal acceleration the lean angle allows at constant altitude, g tan(angle)."""
        if self.lean_angle_max is None:
            return None
        return GRAVITY * math.tan(self.lean_angle_max)

    #: Older name of :attr:`lean_acceleration_max` (planner_node's).
    a_max_from_lean = lean_acceleration_max


@dataclass(frozen=True)
class LimitCap:
    """One limit a trajectory must stay within.

    Attributes:
        quantity: one of :data:`QUANTITIES`.
        limit: SI (m/s, m/s^2, m/s^2 for ``lean``'s g tan(angle), m/s^3); None = unknown.
        parameter: the autopilot parameter(s) behind it, for messages.
        caps: the planning limit it bounds (``v_max``, ``a_max`` or ``j_max``).
    """

    quantity: str
    limit: float | None
    parameter: str
    caps: str

    @property
    def unit(self) -> str:
        """The unit of ``limit``."""
        return _UNITS[self.quantity]

    def describe(self) -> str:
        """``WP_SPD 10 m/s``, ``g tan(ATC_ANGLE_MAX) 5.662 m/s^2``."""
        what = f"g tan({self.parameter})" if self.quantity == "lean" else self.parameter
        shown = "unknown" if self.limit is None else f"{self.limit:.4g} {self.unit}"
        return f"{what} {shown}"


def vehicle_caps(vehicle: VehicleLimitValues) -> tuple[LimitCap, ...]:
    """The caps of :data:`QUANTITIES`, in that order: the one definition both sides use."""
    quantity_source = {"speed": "speed", "acceleration": "acceleration", "lean": "lean_angle",
                       "jerk": "jerk"}
    limits = {"speed": vehicle.v_max, "acceleration": vehicle.a_max,
              "lean": vehicle.lean_acceleration_max, "jerk": vehicle.j_max}
    return tuple(
        LimitCap(quantity, None if limits[quantity] is None else float(limits[quantity]),
                 vehicle.sources.get(quantity_source[quantity], _FIELDS[quantity]),
                 _CAPPED[quantity])
        for quantity in QUANTITIES
    )


@dataclass(frozen=True)
class CappedLimits:
    """Planning limits within a vehicle's caps (m/s, m/s^2, m/s^3; j_max None = no limit).

    ``binding`` maps a planning limit (``v_max``, ``a_max``, ``j_max``) to the vehicle cap that
    lowered it (absent: the caller's own limit stands).
    """

    v_max: float
    a_max: float
    j_max: float | None
    binding: Mapping[str, LimitCap] = field(default_factory=dict)


def cap_limits(v_max: float, a_max: float, j_max: float | None,
               vehicle: VehicleLimitValues) -> CappedLimits:
    """The smaller of each planning limit and the vehicle's caps (unknown caps change nothing).

    A cap never raises a limit; ``j_max`` None (no jerk limit) takes the vehicle's jerk cap
    when it is known. This is what the planner plans with, and what :func:`check_limits`
    accepts.
    """
    values: dict[str, float | None] = {"v_max": float(v_max), "a_max": float(a_max),
                                       "j_max": None if j_max is None else float(j_max)}
    binding: dict[str, LimitCap] = {}
    for cap in vehicle_caps(vehicle):
        if cap.limit is None:
            continue
        current = values[cap.caps]
        if current is None or cap.limit < current:
            values[cap.caps] = cap.limit
            binding[cap.caps] = cap
    v, a = values["v_max"], values["a_max"]
    assert v is not None and a is not None
    return CappedLimits(v, a, values["j_max"], binding)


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

    def value(self, quantity: str) -> float:
        """What the trajectory reaches in one of :data:`QUANTITIES` (``lean``: acceleration)."""
        return {"speed": self.speed, "acceleration": self.acceleration,
                "lean": self.acceleration, "jerk": self.jerk}[quantity]


def _max_norm_quadratic(c0: np.ndarray, c1: np.ndarray, c2: np.ndarray, length: float) -> float:
    """Maximum over s in [0, length] of |c0 + c1 s + c2 s^2| (2-vectors), exactly.

    The maximum is at an end or where d/ds |f|^2 = 2 f . f' (a cubic in s) vanishes. The cubic
    is solved in u = s / length on [0, 1] with its coefficients scaled to at most 1, and
    coefficients below 1e-12 of the largest dropped (a negligible leading one only moves a root
    far outside [0, 1]), so that extreme but valid pieces give finite roots.
    """
    candidates = [0.0, 1.0]
    b1, b2 = c1 * length, c2 * length**2  # f(u) = c0 + b1 u + b2 u^2
    cubic = np.array([2.0 * b2 @ b2, 3.0 * b1 @ b2, b1 @ b1 + 2.0 * c0 @ b2, c0 @ b1])
    largest = float(np.abs(cubic).max()) if np.all(np.isfinite(cubic)) else 0.0
    if largest > 0:
        cubic = cubic / largest
        cubic[np.abs(cubic) < 1e-12] = 0.0
        trimmed = np.trim_zeros(cubic, "f")
        if trimmed.size > 1:
            for root in np.roots(trimmed):
                if abs(root.imag) <= 1e-9 * max(1.0, abs(root.real)) and 0 < root.real < 1:
                    candidates.append(float(root.real))
    u = np.array(candidates)
    values = c0[None, :] + b1[None, :] * u[:, None] + b2[None, :] * u[:, None] ** 2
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
    """One quantity of a trajectory above the vehicle's cap.

    Attributes:
        quantity: one of :data:`QUANTITIES`; trajectory_value and vehicle_limit in SI units
            (m/s, m/s^2, m/s^2 for the lean angle's g tan(angle), m/s^3); parameter: the
            autopilot parameter(s) behind the limit.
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
        unit = _UNITS[self.quantity]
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
    """Every quantity the trajectory uses beyond the vehicle's caps (empty: it may fly).

    Accepted: at most ``limit * (1 + TOLERANCE)``. A limit the autopilot did not report is a
    violation with ``unknown=True``: the tracker cannot tell whether the trajectory would be
    reshaped.
    """
    violations = []
    for cap in vehicle_caps(vehicle):
        value = usage.value(cap.quantity)
        if cap.limit is None:
            violations.append(LimitViolation(cap.quantity, value, 0.0, cap.parameter,
                                             unknown=True))
        elif value > cap.limit * (1.0 + TOLERANCE):
            violations.append(LimitViolation(cap.quantity, value, cap.limit, cap.parameter))
    return violations
