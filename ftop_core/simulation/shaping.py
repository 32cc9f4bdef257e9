"""Kinematic input shaping of position/velocity/acceleration targets, as autopilots do it.

An autopilot does not fly the setpoints it is sent: its position controller first *shapes*
them into a desired state (position p, velocity v, acceleration a) with limited corrections and
a limited jerk, and tracks that. This module is ftop's own model of ArduCopter's input shaping
(the same structure; not its code). Per step ``dt``, given the target (p_t, v_t, a_t):

1. a velocity correction from the position error e = p_t - p, by a square-root controller:
   linear (k e) near the target, ``sqrt(2 a_max (|e| - d/2))`` beyond ``d = a_max / k^2``, so
   that a far target is approached at the speed from which braking at a_max ends on it, plus
   the law's own rate of change over k (critical damping, :func:`damped_correction`);
   limited to v_max;
2. the velocity demand v_d = v_t + correction;
3. an acceleration correction k (v_d - v), limited to a_max, plus a_t: the demand a_d;
4. with ``limit_total``, v_d and a_d themselves are limited to v_max and a_max (a target
   faster than v_max is flown at v_max and falls behind); without it only the corrections
   are, and the feed-forward v_t, a_t pass through whatever their size;
5. the acceleration moves toward a_d by at most j_max dt (the jerk limit acts on the whole
   acceleration, feed-forward included), then v and p are integrated exactly for the
   piecewise-constant jerk.

ArduCopter 4.8-dev GUIDED flies position + velocity (+ acceleration) targets *without*
``limit_total`` (measured on the SITL binary: a 4 m/s, 3 m/s^2 line is flown at 4 m/s with
WP_SPD = 2 and WP_ACC = 1; the limits bound only how fast it recovers from an error), and
position-only targets with v_t = a_t = 0, where both forms agree.

The gain is ``k = j_max / a_max`` (1/s): the time constant at which a jerk-limited change of
the acceleration by a_max completes. Horizontal limits act on the norm of the (east, north)
vectors, vertical ones per sign (climb and descent speeds differ). A target within the limits,
tracked from its own state, passes through unchanged (e = 0, v_d = v_t, a_d = a_t) up to
the one-step lag of a discrete shaper (speed x dt). Frames:
ENU, SI units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = [
    "HorizontalLimits",
    "VerticalLimits",
    "ShapedState",
    "InputShaper",
    "sqrt_correction",
    "damped_correction",
]


@dataclass(frozen=True)
class HorizontalLimits:
    """Horizontal shaping limits: speed (m/s), acceleration (m/s^2), jerk (m/s^3), all > 0.

    ``flyable_acceleration`` (m/s^2, default unlimited) caps the *whole* desired acceleration,
    feed-forward included, whatever ``limit_total`` says: the acceleration the vehicle can
    actually give (its lean-angle limit). Without it a desired state the vehicle cannot follow
    runs away from it; ArduCopter gets the same effect by not advancing its desired state in a
    direction where the controller output is saturated.
    """

    speed: float
    acceleration: float
    jerk: float
    flyable_acceleration: float = math.inf

    def __post_init__(self) -> None:
        _check_positive(self, ("speed", "acceleration", "jerk", "flyable_acceleration"))

    @property
    def correction_acceleration(self) -> float:
        """The acceleration corrections may use: the limit, or less if that is not flyable."""
        return min(self.acceleration, self.flyable_acceleration)


@dataclass(frozen=True)
class VerticalLimits:
    """Vertical limits: climb and descent speed (m/s), acceleration (m/s^2), jerk (m/s^3)."""

    speed_up: float
    speed_down: float
    acceleration: float
    jerk: float

    def __post_init__(self) -> None:
        _check_positive(self, ("speed_up", "speed_down", "acceleration", "jerk"))


def _check_positive(limits: object, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(limits, name)
        if not (value > 0) or math.isnan(value) or (math.isinf(value)
                                                   and name != "flyable_acceleration"):
            raise ValueError(f"{type(limits).__name__}.{name} must be finite and > 0, got {value}")


def sqrt_correction(error: float, gain: float, accel_limit: float, dt: float) -> float:
    """Rate that closes ``error`` (signed): linear near zero, square-root law far away.

    ``gain`` (1/s) is the slope near zero; beyond ``accel_limit / gain^2`` the rate is the one
    from which braking at ``accel_limit`` stops at the target (continuous at the switch). The
    result never exceeds ``|error| / dt``, so one step cannot overshoot.
    """
    magnitude = abs(error)
    linear_range = accel_limit / (gain * gain)
    if magnitude <= linear_range:
        rate = gain * magnitude
    else:
        rate = math.sqrt(2.0 * accel_limit * (magnitude - 0.5 * linear_range))
    if dt > 0:
        rate = min(rate, magnitude / dt)
    return math.copysign(rate, error)


def damped_correction(error: float, closing_rate: float, gain: float, accel_limit: float,
                      dt: float) -> float:
    """:func:`sqrt_correction` plus its own rate of change over ``gain`` (m/s).

    ``closing_rate`` is d|error|/dt. The added term, the derivative of the square-root law
    along the motion divided by the gain, makes the loop critically damped in the linear
    range (e'' + 2 k e' + k^2 e = 0) instead of the plain law's damping ratio of 0.5, so a
    target is reached without overshoot; ArduCopter's shaping adds the same kind of term.
    """
    magnitude = abs(error)
    rate = sqrt_correction(magnitude, gain, accel_limit, dt)
    linear_range = accel_limit / (gain * gain)
    if magnitude <= linear_range:
        slope = gain
    else:
        slope = accel_limit / max(rate, 1e-9)
    corrected = max(0.0, rate + slope * closing_rate / gain)
    if dt > 0:
        corrected = min(corrected, magnitude / dt)
    return math.copysign(corrected, error)


def _limit_norm(vector: np.ndarray, limit: float) -> np.ndarray:
    norm = math.hypot(vector[0], vector[1])
    if norm > limit:
        return vector * (limit / norm)
    return vector


@dataclass
class ShapedState:
    """The desired state the position controller tracks (ENU: m, m/s, m/s^2, m/s^3)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray

    @classmethod
    def at(cls, position: np.ndarray, velocity: np.ndarray | None = None) -> ShapedState:
        """A desired state at ``position`` with ``velocity`` (default at rest), no acceleration."""
        zero = np.zeros(3)
        return cls(np.array(position, dtype=float),
                   zero.copy() if velocity is None else np.array(velocity, dtype=float),
                   zero.copy(), zero.copy())


class InputShaper:
    """Shapes targets into a desired state within horizontal and vertical limits (see module)."""

    def __init__(self, state: ShapedState, horizontal: HorizontalLimits,
                 vertical: VerticalLimits):
        self.state = state
        self.horizontal = horizontal
        self.vertical = vertical

    def step(self, dt: float, target_position: np.ndarray, target_velocity: np.ndarray,
             target_acceleration: np.ndarray, *, track_position: bool = True,
             limit_total: bool = True) -> ShapedState:
        """Advance the desired state by ``dt`` seconds toward the target; returns it.

        ``track_position=False`` shapes toward the target velocity only (no position
        correction), as for velocity/acceleration setpoints. ``limit_total`` limits the whole
        velocity and acceleration, not only the corrections (see the module docstring).
        """
        s = self.state
        h, z = self.horizontal, self.vertical
        accel = np.empty(3)
        # horizontal: norm limits
        correction_accel = h.correction_acceleration
        gain = h.jerk / correction_accel
        v_demand = np.array(target_velocity[:2], dtype=float)
        if track_position:
            error = np.asarray(target_position[:2], dtype=float) - s.position[:2]
            distance = math.hypot(error[0], error[1])
            if distance > 0:
                closing = float(error @ (np.asarray(target_velocity[:2], dtype=float)
                                         - s.velocity[:2])) / distance
                rate = min(damped_correction(distance, closing, gain, correction_accel, dt),
                           h.speed)
                v_demand = v_demand + error * (rate / distance)
        if limit_total:
            v_demand = _limit_norm(v_demand, h.speed)
        a_demand = _limit_norm((v_demand - s.velocity[:2]) * gain, correction_accel)
        a_demand = a_demand + np.asarray(target_acceleration[:2], dtype=float)
        a_demand = _limit_norm(a_demand, correction_accel if limit_total
                               else h.flyable_acceleration)
        change = _limit_norm(a_demand - s.acceleration[:2], h.jerk * dt)
        accel[:2] = s.acceleration[:2] + change
        # vertical: signed limits (climb and descent speeds differ)
        gain_z = z.jerk / z.acceleration
        vz_demand = float(target_velocity[2])
        if track_position:
            error_z = float(target_position[2]) - s.position[2]
            closing_z = math.copysign(1.0, error_z) * (float(target_velocity[2]) - s.velocity[2])
            correction = damped_correction(error_z, closing_z, gain_z, z.acceleration, dt)
            vz_demand += _clamp(correction, -z.speed_down, z.speed_up)
        if limit_total:
            vz_demand = _clamp(vz_demand, -z.speed_down, z.speed_up)
        az_demand = _clamp((vz_demand - s.velocity[2]) * gain_z, -z.acceleration,
                           z.acceleration) + float(target_acceleration[2])
        if limit_total:
            az_demand = _clamp(az_demand, -z.acceleration, z.acceleration)
        accel[2] = s.acceleration[2] + _clamp(az_demand - s.acceleration[2], -z.jerk * dt,
                                              z.jerk * dt)
        jerk = (accel - s.acceleration) / dt if dt > 0 else np.zeros(3)
        # exact integration for the constant jerk of this step
        position = s.position + dt * s.velocity + dt * dt * (s.acceleration / 2 + jerk * dt / 6)
        velocity = s.velocity + dt * (s.acceleration + accel) / 2
        self.state = ShapedState(position, velocity, accel, jerk)
        return self.state


def _clamp(value: float, low: float, high: float) -> float:
    return min(max(value, low), high)
