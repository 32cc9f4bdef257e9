"""Acceleration feed-forward that the autopilot's position controller really applies.

Why PX4 lags a time-parametrised trajectory by ~0.45 s when it is sent position, velocity and
acceleration (PX4 v1.16, read in its source):

- mavlink_receiver turns SET_POSITION_TARGET_LOCAL_NED (MAV_FRAME_LOCAL_NED) into a
  TrajectorySetpoint field by field: an ignore bit of type_mask makes that one axis NaN,
  nothing else is dropped. With ftop's type mask (3072: yaw and yaw rate ignored, or 2048)
  position, velocity and acceleration all reach the multicopter position controller, which in
  OFFBOARD uses the setpoint as it is (no smoothing, no flight task in between).
- The position controller: ``v_sp = v_ff + MPC_XY_P (p_sp - p)``, then the velocity PID
  ``a_sp = a_ff + MPC_XY_VEL_P_ACC (v_sp - v) + I - MPC_XY_VEL_D_ACC * dv/dt`` whose D term
  acts on the *measured* acceleration (``dv/dt`` filtered at MPC_VELD_LP). A vehicle that
  follows ``a_ff`` exactly measures ``dv/dt = a_ff``, so it is commanded
  ``(1 - MPC_XY_VEL_D_ACC) a_ff``: the feed-forward is 20 % short (default 0.2) and the
  vehicle falls behind until the position and velocity errors make up the rest.
- SIH's airframe has linear aerodynamic drag (``F = -SIH_KDV v``, 1 N/(m/s) on 1 kg: 1 m/s^2
  per m/s), which no feed-forward term compensates: at 5 m/s, 5 m/s^2 that the P and I terms
  must provide, from an error. A real airframe has drag too.

The correction (``px4``): send ``(1 + K_d) a + c v`` horizontally (``K_d``: MPC_XY_VEL_D_ACC,
read from the vehicle; ``c``: the drag coefficient, 1/s, estimated in flight by
:class:`DragEstimator` from the autopilot's own telemetry). With it, the controller's output at
perfect tracking is ``(1 + K_d) a + c v - K_d a = a + c v``: what the airframe needs. ``plain``
sends the trajectory's acceleration as it is (ArduCopter's GUIDED feeds its shaped
acceleration forward without such a term).

:class:`DragEstimator` fits ``c`` by least squares on ``r = a_thrust - a_measured = c v``
(horizontal): ``a_thrust`` is the thrust's horizontal acceleration implied by the attitude
(thrust along body -z, its vertical part balancing gravity and the measured vertical
acceleration), ``a_measured`` the derivative of the reported velocity, both at the time the
autopilot stamped them. Sums fade with a time constant (a changing airframe or payload is
followed); samples with implausible accelerations are dropped; ``c`` is 0 until the sums hold
enough evidence (speed^2 * time), shrunk towards 0 while young, and bounded to ``[0, c_max]``.
"""

from __future__ import annotations

import collections
import math
from dataclasses import dataclass

import numpy as np

from .frames import rotation_ned_frd

__all__ = [
    "FEEDFORWARD_MODES",
    "GRAVITY",
    "DragEstimator",
    "Feedforward",
    "TelemetryDrag",
    "compensated_acceleration",
    "thrust_acceleration",
]

FEEDFORWARD_MODES = ("auto", "plain", "compensated")
GRAVITY = 9.80665


def compensated_acceleration(acceleration: np.ndarray, velocity: np.ndarray, *,
                             derivative_gain: float, drag: float) -> np.ndarray:
    """The acceleration to send (3,) so the controller applies ``acceleration``.

    Horizontal components (x, y; NED or ENU alike): ``(1 + derivative_gain) a + drag v``;
    the vertical one is left as it is.
    """
    result = np.array(acceleration, dtype=float)
    velocity = np.asarray(velocity, dtype=float)
    result[:2] = (1.0 + derivative_gain) * result[:2] + drag * velocity[:2]
    return result


def thrust_acceleration(roll: float, pitch: float, yaw: float,
                        vertical_acceleration: float = 0.0) -> np.ndarray | None:
    """Horizontal acceleration (north, east; m/s^2) of the thrust at this attitude (NED).

    The thrust points along body -z; its magnitude is whatever holds the measured vertical
    acceleration (down positive) against gravity. None when the vehicle is tilted beyond
    80 degrees (no meaningful vertical balance).
    """
    direction = -rotation_ned_frd(roll, pitch, yaw)[:, 2]
    if direction[2] > -math.cos(math.radians(80.0)):
        return None
    specific = (vertical_acceleration - GRAVITY) / direction[2]  # thrust / mass, > 0
    return specific * direction[:2]


@dataclass
class DragEstimator:
    """Online least squares of ``r = c v`` (horizontal, see the module docstring).

    Args:
        time_constant: the sums fade by ``exp(-dt / time_constant)``, s.
        evidence: ``c`` stays 0 until the faded sum of ``|v|^2 dt`` reaches this, m^2/s (at
            5 m/s: 0.4 s of flight).
        shrinkage: ridge term added to that sum, m^2/s: ``c = sum(r.v dt) / (sum(|v|^2 dt) +
            shrinkage)``, so a young estimate leans towards 0 (no correction) rather than
            towards its noise.
        c_max: upper bound of ``c``, 1/s.
        max_acceleration: samples whose measured or thrust acceleration exceeds this (m/s^2)
            are dropped (a glitch, a landing, a collision).
    """

    time_constant: float = 60.0
    evidence: float = 10.0
    shrinkage: float = 5.0
    c_max: float = 2.0
    max_acceleration: float = 15.0
    _vv: float = 0.0
    _rv: float = 0.0
    samples: int = 0
    dropped: int = 0

    def update(self, dt: float, velocity: np.ndarray, thrust: np.ndarray,
               measured: np.ndarray) -> None:
        """One sample of ``dt`` s.

        Horizontal velocity (m/s), thrust and measured acceleration (m/s^2), all (2,) in one
        horizontal frame.
        """
        velocity = np.asarray(velocity, dtype=float)[:2]
        thrust = np.asarray(thrust, dtype=float)[:2]
        measured = np.asarray(measured, dtype=float)[:2]
        if not (math.isfinite(dt) and 0.0 < dt <= 1.0) or not (
            np.all(np.isfinite(velocity)) and np.all(np.isfinite(thrust))
            and np.all(np.isfinite(measured))
        ):
            self.dropped += 1
            return
        if (np.linalg.norm(measured) > self.max_acceleration
                or np.linalg.norm(thrust) > self.max_acceleration):
            self.dropped += 1
            return
        fade = math.exp(-dt / self.time_constant)
        residual = thrust - measured
        self._vv = fade * self._vv + dt * float(velocity @ velocity)
        self._rv = fade * self._rv + dt * float(residual @ velocity)
        self.samples += 1

    @property
    def weight(self) -> float:
        """The faded ``sum |v|^2 dt`` behind the estimate, m^2/s."""
        return self._vv

    @property
    def coefficient(self) -> float:
        """The drag coefficient ``c`` (1/s): 0 without enough evidence, within [0, c_max]."""
        if self._vv < self.evidence or self._vv <= 0.0:
            return 0.0
        return min(self.c_max, max(0.0, self._rv / (self._vv + self.shrinkage)))


class TelemetryDrag:
    """Feeds a :class:`DragEstimator` from the autopilot's stamped velocities and attitudes.

    Consecutive velocities (LOCAL_POSITION_NED, at most ``max_gap`` s apart by the autopilot's
    own time stamps) give the measured acceleration at their mid time; the attitude there is
    interpolated between the ATTITUDE samples around it (none within ``max_gap``: skipped).
    """

    def __init__(self, estimator: DragEstimator | None = None, *, max_gap: float = 0.15,
                 min_gap: float = 0.01) -> None:
        self.estimator = estimator if estimator is not None else DragEstimator()
        self.max_gap = float(max_gap)
        self.min_gap = float(min_gap)
        self._attitudes: collections.deque[tuple[float, tuple[float, float, float]]] = (
            collections.deque(maxlen=200))
        # (mid time s, acceleration m/s^2, dt s, mid velocity m/s), NED, awaiting an attitude
        self._pending: collections.deque[tuple[float, np.ndarray, float, np.ndarray]] = (
            collections.deque(maxlen=200))
        self._last_velocity: tuple[float, np.ndarray] | None = None

    def add_attitude(self, boot_time: float, attitude: tuple[float, float, float]) -> None:
        """An ATTITUDE (roll, pitch, yaw rad) stamped ``boot_time`` s."""
        if self._attitudes and boot_time <= self._attitudes[-1][0]:
            if boot_time < self._attitudes[-1][0] - 1.0:
                self._attitudes.clear()  # the autopilot rebooted
            else:
                return
        self._attitudes.append((float(boot_time), tuple(float(a) for a in attitude)))
        self._drain()

    def add_velocity(self, boot_time: float, velocity_ned: np.ndarray) -> None:
        """A LOCAL_POSITION_NED velocity (m/s, NED) stamped ``boot_time`` s."""
        velocity = np.asarray(velocity_ned, dtype=float)
        last, self._last_velocity = self._last_velocity, (float(boot_time), velocity)
        if last is None:
            return
        dt = boot_time - last[0]
        if not self.min_gap <= dt <= self.max_gap:
            return
        acceleration = (velocity - last[1]) / dt
        self._pending.append((0.5 * (boot_time + last[0]), acceleration, dt,
                              0.5 * (velocity + last[1])))
        self._drain()

    def _attitude_at(self, t: float) -> tuple[float, float, float] | None | bool:
        """The attitude at ``t``; None: never (skip the sample); False: not yet known."""
        attitudes = self._attitudes
        if not attitudes or attitudes[-1][0] < t:
            if attitudes and t - attitudes[-1][0] > self.max_gap:
                return None
            return False
        before = after = None
        for stamp, attitude in reversed(attitudes):
            if stamp <= t:
                before = (stamp, attitude)
                break
            after = (stamp, attitude)
        if before is None:
            return None
        if after is None or after[0] == before[0]:
            return before[1]
        if after[0] - before[0] > self.max_gap:
            return None
        w = (t - before[0]) / (after[0] - before[0])
        roll = before[1][0] + w * (after[1][0] - before[1][0])
        pitch = before[1][1] + w * (after[1][1] - before[1][1])
        yaw_step = math.atan2(math.sin(after[1][2] - before[1][2]),
                              math.cos(after[1][2] - before[1][2]))
        return roll, pitch, before[1][2] + w * yaw_step

    def _drain(self) -> None:
        while self._pending:
            t, acceleration, dt, velocity = self._pending[0]
            attitude = self._attitude_at(t)
            if attitude is False:
                return  # wait for the attitude after t
            self._pending.popleft()
            if attitude is None:
                continue
            thrust = thrust_acceleration(*attitude, vertical_acceleration=float(acceleration[2]))
            if thrust is None:
                continue
            self.estimator.update(dt, velocity[:2], thrust, acceleration[:2])


@dataclass(frozen=True)
class Feedforward:
    """What the tracker adds to the trajectory's acceleration: mode, gain, drag, look-ahead.

    ``mode``: ``plain`` or ``compensated`` (``auto`` resolved); ``derivative_gain``: the
    velocity loop's D gain on the measured acceleration (MPC_XY_VEL_D_ACC; 0 where the
    autopilot has none); ``drag``: the current drag estimate, 1/s; ``lead``: the attitude
    loop's time constant (s; 1 / MC_ROLL_P, MC_PITCH_P on PX4): the tilt, and with it the
    acceleration, follows a commanded acceleration about this late, so the acceleration and
    drag terms are taken from the trajectory this far ahead.
    """

    mode: str = "plain"
    derivative_gain: float = 0.0
    drag: float = 0.0
    lead: float = 0.0

    def apply(self, acceleration: np.ndarray, velocity: np.ndarray,
              ahead_acceleration: np.ndarray | None = None,
              ahead_velocity: np.ndarray | None = None) -> np.ndarray:
        """The acceleration to send for a trajectory state (any frame with z vertical).

        ``ahead_*``: the trajectory's state ``lead`` s later (None: the state itself). The
        horizontal result is ``a(t + lead) + K_d a(t) + c v(t + lead)``: what the airframe
        needs when the tilt follows ``lead`` late and the D term sees the acceleration of now.
        """
        result = np.array(acceleration, dtype=float)
        if self.mode != "compensated":
            return result
        a_ahead = result if ahead_acceleration is None else np.asarray(ahead_acceleration,
                                                                       dtype=float)
        v_ahead = np.asarray(velocity if ahead_velocity is None else ahead_velocity,
                             dtype=float)
        result[:2] = (a_ahead[:2] + self.derivative_gain * result[:2]
                      + self.drag * v_ahead[:2])
        return result

    def describe(self) -> str:
        """E.g. ``compensated: a(t + 0.15 s) + 0.20 a + 0.98 v(t + 0.15 s)``."""
        if self.mode != "compensated":
            return "plain: the trajectory's acceleration"
        ahead = f"(t + {self.lead:.2f} s)" if self.lead > 0 else ""
        return (f"compensated: a{ahead} + {self.derivative_gain:.2f} a + {self.drag:.2f} "
                f"v{ahead}")
