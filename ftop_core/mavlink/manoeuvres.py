"""The tracker's own short manoeuvres: joining a trajectory, stopping and holding, climbing.

All are functions of time (absolute seconds on the tracker's clock, passed in), in ENU.

- :func:`plan_approach` joins a time-parametrised trajectory from the vehicle's *measured*
  state: a minimum-jerk B-spline (ftop_core's transition machinery,
  :func:`ftop_core.planning.transition.solve_transition_spline`, paper Sec. 5.1, Eq. 24-27 and
  the hull constraints of Eq. 32-33) from that state at ``start_time`` to the trajectory's state
  at ``start_time + D``, for the shortest ``D`` of a geometric scan that is feasible within the
  limits. Position, velocity and acceleration are continuous at both ends, so the setpoint
  never jumps to a far point. The vertical speed is bounded separately (autopilots climb and
  descend slower than they fly): the spline is solved in coordinates whose z axis is stretched
  by ``k = v_max / vertical_speed_max``, so the cone ``|(v_x, v_y, k v_z)| <= v_max`` bounds
  both the horizontal speed by ``v_max`` and the vertical one by ``vertical_speed_max`` (the
  same for accelerations: vertical ones by ``a_max / k``); the spline is linear in its control
  points, so un-stretching them gives the spline in ENU.
- :class:`Stop` brakes along the current velocity at a constant deceleration and then holds
  the point where it stopped.
- The PX4 climb after arming is an approach onto a fixed hover state.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..errors import PlanningError
from ..planning.region import Limits
from ..planning.trajectory import SplineSegment
from ..planning.transition import State, solve_transition_spline

__all__ = ["Approach", "ApproachError", "Stop", "plan_approach", "hover_reference"]

#: Measured states are pulled this far inside the limits before they become a spline's start.
_START_MARGIN = 0.95


class ApproachError(PlanningError):
    """No feasible approach onto the trajectory within the limits and the longest duration."""


@dataclass(frozen=True)
class Approach:
    """A B-spline from ``start_time`` to ``start_time + segment.duration`` (absolute s, ENU)."""

    start_time: float
    segment: SplineSegment
    n_solves: int = 0
    solve_time_s: float = 0.0

    @property
    def duration(self) -> float:
        """Length of the approach, s."""
        return float(self.segment.duration)

    @property
    def end_time(self) -> float:
        """When the approach reaches the trajectory, s."""
        return self.start_time + self.duration

    def state(self, t: float) -> State:
        """Position, velocity, acceleration at time ``t`` (clamped to the approach)."""
        local = np.array([min(max(t - self.start_time, 0.0), self.duration)])
        return State(*(self.segment.evaluate(local, k)[0] for k in range(3)))


def _stretch(state: State, k: float) -> State:
    scale = np.array([1.0, 1.0, k])
    return State(state.position * scale, state.velocity * scale, state.acceleration * scale)


def _inside(state: State, limits: Limits) -> State:
    """The state with velocity and acceleration scaled into a margin below the limits."""
    velocity, acceleration = state.velocity, state.acceleration
    speed, accel = float(np.linalg.norm(velocity)), float(np.linalg.norm(acceleration))
    if speed > _START_MARGIN * limits.v_max:
        velocity = velocity * (_START_MARGIN * limits.v_max / speed)
    if accel > _START_MARGIN * limits.a_max:
        acceleration = acceleration * (_START_MARGIN * limits.a_max / accel)
    return State(state.position, velocity, acceleration)


def plan_approach(
    start: State,
    start_time: float,
    reference: Callable[[float], State],
    limits: Limits,
    *,
    vertical_speed_max: float | None = None,
    min_duration: float = 1.0,
    growth: float = 1.15,
    max_duration: float = 180.0,
    knot_spacing: float = 0.2,
) -> Approach:
    """Shortest feasible approach from ``start`` at ``start_time`` onto ``reference``.

    Args:
        start: the vehicle's measured state (ENU; velocity and acceleration beyond 95 % of the
            limits are scaled down to it, the position is kept).
        start_time: when the approach begins, s (absolute).
        reference: the trajectory's state at an absolute time (the target moves with it).
        limits: speed, acceleration (and optional jerk) limits of the approach.
        vertical_speed_max: bound on the vertical speed, m/s (None: only ``limits``).
        min_duration: shortest duration tried, s.
        growth: factor between consecutive durations tried (> 1).
        max_duration: longest duration tried, s.
        knot_spacing: target knot spacing of the spline, s.

    Raises:
        ApproachError: no duration in the scan gives a feasible spline.
    """
    if not growth > 1.0:
        raise ValueError("growth must be > 1")
    k = 1.0
    if vertical_speed_max is not None:
        if not vertical_speed_max > 0:
            raise ValueError(f"vertical_speed_max must be > 0, got {vertical_speed_max}")
        k = max(1.0, limits.v_max / vertical_speed_max)
    begin = _inside(_stretch(start, k), limits)
    duration = max(float(min_duration), 0.2)
    n_solves = 0
    solve_time = 0.0
    last_reason = "no duration tried"
    while duration <= max_duration * (1.0 + 1e-9):
        target = _stretch(reference(start_time + duration), k)
        distance = float(np.linalg.norm(target.position - begin.position))
        if distance <= limits.v_max * duration:  # else it cannot be reached: skip the solve
            spline = solve_transition_spline(
                begin, target, duration, limits, knot_spacing=knot_spacing
            )
            n_solves += 1
            solve_time += spline.solve_time_s
            if spline.control_points is not None:
                points = spline.control_points / np.array([1.0, 1.0, k])
                segment = SplineSegment(0.0, duration, spline.knot_spacing, points)
                return Approach(float(start_time), segment, n_solves, solve_time)
            last_reason = spline.reason
        else:
            last_reason = f"the target is {distance:.1f} m away"
        duration *= growth
    raise ApproachError(
        f"no feasible approach onto the trajectory within v_max={limits.v_max:g} m/s, "
        f"a_max={limits.a_max:g} m/s^2 and {max_duration:g} s ({n_solves} solves; last: "
        f"{last_reason})"
    )


def hover_reference(position: np.ndarray) -> Callable[[float], State]:
    """A reference that stays at ``position`` at rest (the target of a climb)."""
    hover = State(np.asarray(position, dtype=float), np.zeros(3), np.zeros(3))
    return lambda t: hover


@dataclass(frozen=True)
class Stop:
    """Brake along the velocity at ``deceleration`` from ``start_time``, then hold (ENU)."""

    start_time: float
    position: np.ndarray
    velocity: np.ndarray
    deceleration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", np.asarray(self.position, dtype=float))
        object.__setattr__(self, "velocity", np.asarray(self.velocity, dtype=float))
        if not (math.isfinite(self.deceleration) and self.deceleration > 0):
            raise ValueError(f"deceleration must be > 0, got {self.deceleration}")

    @property
    def braking_time(self) -> float:
        """How long braking takes, s."""
        return float(np.linalg.norm(self.velocity)) / self.deceleration

    @property
    def stop_position(self) -> np.ndarray:
        """Where the vehicle comes to rest (the hold point)."""
        return self.state(self.start_time + self.braking_time).position

    def state(self, t: float) -> State:
        """Setpoint state at time ``t``: braking, then at rest at the stop position."""
        speed = float(np.linalg.norm(self.velocity))
        if speed <= 0.0:
            return State(self.position, np.zeros(3), np.zeros(3))
        direction = self.velocity / speed
        tau = min(max(t - self.start_time, 0.0), self.braking_time)
        braking = tau < self.braking_time
        braked = 0.5 * self.deceleration * tau**2
        position = self.position + self.velocity * tau - braked * direction
        velocity = self.velocity - self.deceleration * tau * direction
        acceleration = -self.deceleration * direction if braking else np.zeros(3)
        return State(position, velocity if braking else np.zeros(3), acceleration)
