"""What the simulated vehicle's autopilot does with commands and setpoints (no MAVLink bytes here).

ftop's sitl_vehicle is a stand-in, not an autopilot: it imitates the behaviours a companion
computer sees from ArduCopter GUIDED and PX4 OFFBOARD, as measured on their SITL binaries
(ArduCopter V4.8.0-dev, PX4 v1.16.0), on top of ftop's quadrotor model. This module holds the
decisions: flight modes, arming, takeoff and landing, how a SET_POSITION_TARGET_LOCAL_NED is
read, the timeouts and failsafes, and the desired state (position, velocity, acceleration,
heading) the vehicle's controller is asked to track. :mod:`.sitl_vehicle` puts it together with
the physics and the MAVLink messages.

Everything is a function of the time passed in (seconds, any origin): no clocks inside.
Frames: the desired state and :class:`VehicleView` are ENU (ftop's frame); MAVLink setpoints
arrive in NED and are converted with :mod:`ftop_core.mavlink.frames`, the only conversion code.

ArduCopter, as measured (GUIDED = custom_mode 4):

- Boot: the mode is the initial one (STABILIZE 0). A mode set during the first ~1.5 s is
  ACCEPTED and then reverted to the initial mode when start-up completes.
- Disarmed, any known mode is ACCEPTED, also GUIDED without a position estimate (a "PreArm:
  Need Position Estimate" text follows). Arming fails until the sensor checks pass (~30 s in
  the SITL, "Arm: Gyros inconsistent"); in GUIDED it also needs the position estimate (FAILED,
  "Arm: Need Position Estimate"); in STABILIZE it does not, but NAV_TAKEOFF outside GUIDED is
  FAILED. Armed on the ground, the vehicle disarms after DISARM_DELAY (10 s).
- NAV_TAKEOFF: FAILED when disarmed, outside GUIDED, or already flying; else ACCEPTED, the
  motors spool up (~3.4 s) and it climbs under the vertical limits to param7 metres.
- Setpoints count only in GUIDED. One ignore bit of a group (position, velocity,
  acceleration) ignores the whole group. Position + velocity (+ acceleration): feed-forward
  tracking (sub-mode PosVelAccel, echo type_mask 3072); velocity (+ acceleration): VelAccel
  (3079); acceleration only: Accel (3135); position only: Pos (3576). Any other combination,
  the FORCE bit, or a frame other than LOCAL_NED / LOCAL_OFFSET_NED / BODY_NED /
  BODY_OFFSET_NED: hold (VelAccel with zero targets: brake and stay).
- The stored target is propagated with its own velocity and acceleration between setpoints;
  GUID_TIMEOUT after the last one its velocity and acceleration are zeroed: the vehicle stops
  (overshooting the last point by what the correction limits allow).
- Shaping: the correction limits (WP_SPD, WP_ACC, PSC_JERK_NE and the vertical ones) are
  latched when a sub-mode starts; the total velocity/acceleration is not limited, only the
  jerk and (at once, ATC_ANGLE_MAX) the lean angle. See :mod:`.shaping`.
- LAND (9): descends (WP_SPD_DN above LAND_ALT_LOW_M, then LAND_SPD_MS), disarms ~2 s after
  touching down. RTL (6): climbs to RTL_ALT_M, returns to the origin, lands.

PX4 (OFFBOARD = main mode 6, custom_mode = main << 16 | sub << 24), as measured: boots in
Hold (AUTO_LOITER 4/3); OFFBOARD is entered on request while setpoints stream (an armed
request without them is ACKed but not entered); arming in OFFBOARD without setpoints is
TEMPORARILY_REJECTED; a stream lost in flight for 0.5 s + COM_OF_LOSS_T switches to Position
mode (3). Details in :class:`Px4Autopilot`.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..mavlink import frames, protocol
from .parameters import ARDUCOPTER_PARAMETERS, PX4_PARAMETERS, ParameterTable
from .shaping import HorizontalLimits, InputShaper, ShapedState, VerticalLimits

__all__ = [
    "MavResult",
    "Motors",
    "StartupTiming",
    "VehicleView",
    "Demand",
    "Setpoint",
    "PositionTarget",
    "LandedState",
    "Phase",
    "Submode",
    "Autopilot",
    "ArduCopterAutopilot",
    "Px4Autopilot",
    "make_autopilot",
]


class MavResult(enum.IntEnum):
    """MAV_RESULT values of COMMAND_ACK."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Motors(enum.Enum):
    """What the motors do: off (disarmed), idle on the ground (armed), or fly the demand."""

    OFF = "off"
    IDLE = "idle"
    FLY = "fly"


class LandedState(enum.IntEnum):
    """MAV_LANDED_STATE of EXTENDED_SYS_STATE."""

    ON_GROUND = 1
    IN_AIR = 2
    TAKEOFF = 3
    LANDING = 4


# MAV_CMD numbers handled by the autopilot models
CMD_NAV_RETURN_TO_LAUNCH = 20
CMD_NAV_LAND = 21
CMD_NAV_TAKEOFF = 22
CMD_DO_SET_MODE = 176
CMD_COMPONENT_ARM_DISARM = 400
ARM_FORCE_MAGIC = 21196.0
MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MODE_FLAG_GUIDED_ENABLED = 8
MODE_FLAG_STABILIZE_ENABLED = 16
MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MODE_FLAG_SAFETY_ARMED = 128
STATE_STANDBY = 3
STATE_ACTIVE = 4
STATE_CRITICAL = 5

GRAVITY = 9.81  # m/s^2, as the quadrotor model
_FRAME_LOCAL_OFFSET_NED = 7
_FRAME_BODY_OFFSET_NED = 9


@dataclass(frozen=True)
class StartupTiming:
    """When the simulated autopilot is up (seconds after its start).

    Attributes:
        boot_time: start-up completes; ArduCopter reverts a mode set before to its initial
            mode (measured ~1.4 s after the first HEARTBEAT).
        ready_after: the position estimate is available (EKF using GPS): LOCAL_POSITION_NED
            streams and arming in position modes works. The real ArduCopter SITL takes
            10-40 s on a loaded machine, PX4 ~3 s.
        sensors_after: ArduCopter's arming checks on its sensors pass (before, any arming is
            FAILED, "Arm: Gyros inconsistent"); None: three quarters of ``ready_after``
            (measured: ~30 s of ~40 s).
    """

    boot_time: float = 1.5
    ready_after: float = 5.0
    sensors_after: float | None = None

    def __post_init__(self) -> None:
        for name in ("boot_time", "ready_after", "sensors_after"):
            value = getattr(self, name)
            if value is None:
                continue
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be finite and >= 0 s, got {value}")

    @property
    def arming_after(self) -> float:
        """Seconds after start from which the sensor arming checks pass."""
        return 0.75 * self.ready_after if self.sensors_after is None else self.sensors_after


@dataclass(frozen=True)
class VehicleView:
    """The vehicle's state as its autopilot estimates it (perfectly, here). ENU, SI."""

    position: np.ndarray
    velocity: np.ndarray
    heading: float  # ENU yaw, rad (counter-clockwise from east)
    on_ground: bool


@dataclass(frozen=True)
class Demand:
    """What the autopilot asks of the vehicle for the next step.

    ``desired`` (ENU) is tracked by the position controller when ``motors`` is FLY;
    ``heading`` is the ENU yaw to turn to (at the vehicle's yaw-rate limit), ``tilt_limit``
    the largest lean of the thrust from vertical (rad).
    """

    motors: Motors
    desired: ShapedState | None
    heading: float
    tilt_limit: float


@dataclass(frozen=True)
class Setpoint:
    """A SET_POSITION_TARGET_LOCAL_NED as received (MAVLink NED frame values, SI, rad)."""

    frame: int
    type_mask: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    yaw: float
    yaw_rate: float


@dataclass(frozen=True)
class PositionTarget:
    """The POSITION_TARGET_LOCAL_NED echo: what the vehicle accepted (NED, SI)."""

    type_mask: int
    position: tuple[float, float, float]
    velocity: tuple[float, float, float]
    acceleration: tuple[float, float, float]
    yaw: float = 0.0
    yaw_rate: float = 0.0


_ZERO3 = (0.0, 0.0, 0.0)


def _ned(vector_enu: np.ndarray) -> tuple[float, float, float]:
    x, y, z = frames.enu_to_ned(vector_enu)
    return (float(x), float(y), float(z))


def _finite(values: tuple[float, ...]) -> bool:
    return all(math.isfinite(v) for v in values)


class Autopilot:
    """Common state of both flavours: parameters, arming, status texts, timing.

    Subclasses implement :meth:`command`, :meth:`setpoint`, :meth:`step`,
    :meth:`heartbeat` and :meth:`position_target`.
    """

    flavour = ""
    mavlink_autopilot = 0

    def __init__(self, parameters: ParameterTable, timing: StartupTiming, start_time: float):
        self.parameters = parameters
        self.timing = timing
        self.start_time = float(start_time)
        self.armed = False
        self.armed_since: float | None = None
        self.landed_state = LandedState.ON_GROUND
        self.texts: deque[tuple[int, str]] = deque(maxlen=50)
        self._ready_announced = False

    # -- helpers ---------------------------------------------------------------------------
    def ready(self, now: float) -> bool:
        """The position estimate exists (LOCAL_POSITION_NED, GLOBAL_POSITION_INT valid)."""
        return now - self.start_time >= self.timing.ready_after

    def booted(self, now: float) -> bool:
        """Start-up has completed (seconds ``now`` on the autopilot's time)."""
        return now - self.start_time >= self.timing.boot_time

    def say(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (severity: MAV_SEVERITY, 2 critical ... 6 info)."""
        self.texts.append((severity, text))

    def pop_texts(self) -> list[tuple[int, str]]:
        """The queued status texts, oldest first; the queue is emptied."""
        out = list(self.texts)
        self.texts.clear()
        return out

    def _arm(self, now: float) -> None:
        self.armed = True
        self.armed_since = now
        self.say(6, "Arming motors")

    def _disarm(self) -> None:
        if self.armed:
            self.say(6, "Disarming motors")
        self.armed = False
        self.armed_since = None
        self.landed_state = LandedState.ON_GROUND

    # -- interface -------------------------------------------------------------------------
    def command(self, command: int, params: tuple[float, ...], now: float,
                view: VehicleView) -> MavResult | None:
        """Handle a COMMAND_LONG/COMMAND_INT; None when this model does not know the command."""
        raise NotImplementedError

    def set_mode_message(self, base_mode: int, custom_mode: int, now: float,
                         view: VehicleView) -> MavResult:
        """The SET_MODE message (id 11)."""
        return self.command(CMD_DO_SET_MODE, (float(base_mode), float(custom_mode)), now,
                            view) or MavResult.UNSUPPORTED

    def setpoint(self, setpoint: Setpoint, now: float, view: VehicleView) -> None:
        """Take a SET_POSITION_TARGET_LOCAL_NED."""
        raise NotImplementedError

    def step(self, now: float, dt: float, view: VehicleView) -> Demand:
        """Advance the autopilot by ``dt`` s at time ``now``; what the vehicle should do."""
        raise NotImplementedError

    def heartbeat(self, now: float) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status) of HEARTBEAT."""
        raise NotImplementedError

    def position_target(self, now: float) -> PositionTarget | None:
        """The POSITION_TARGET_LOCAL_NED echo, or None when there is none to send."""
        raise NotImplementedError

    @property
    def mode_name(self) -> str:
        """The current mode's name."""
        raise NotImplementedError


# ------------------------------------------------------------------------------------------
# ArduCopter
# ------------------------------------------------------------------------------------------


class Submode(enum.Enum):
    """ArduCopter GUIDED sub-modes (their echo type_mask: :data:`ECHO_MASKS`)."""

    TAKEOFF = "takeoff"
    POS = "pos"
    POS_VEL_ACCEL = "pos_vel_accel"
    VEL_ACCEL = "vel_accel"
    ACCEL = "accel"

    @property
    def echo_mask(self) -> int:
        """type_mask of the POSITION_TARGET_LOCAL_NED echo in this sub-mode."""
        return ECHO_MASKS[self]


#: POSITION_TARGET_LOCAL_NED type_mask per sub-mode, as the real one sends it: the groups it
#: does not use are ignored, and yaw / yaw rate always.
ECHO_MASKS = {Submode.TAKEOFF: 3576, Submode.POS: 3576, Submode.POS_VEL_ACCEL: 3072,
              Submode.VEL_ACCEL: 3079, Submode.ACCEL: 3135}


class Phase(enum.Enum):
    """Where the vehicle is in its flight."""

    LANDED = "landed"  # on the ground (motors off or idle)
    SPOOL_UP = "spool_up"  # takeoff accepted, motors spooling up
    CLIMB = "climb"  # taking off
    FLYING = "flying"
    TOUCHDOWN = "touchdown"  # on the ground after a landing, disarming soon
    FALLING = "falling"  # disarmed in the air


ARDUCOPTER_STABILIZE = protocol.ARDUCOPTER_MODES["STABILIZE"]
ARDUCOPTER_GUIDED = protocol.ARDUCOPTER_MODES["GUIDED"]
ARDUCOPTER_LAND = protocol.ARDUCOPTER_MODES["LAND"]
ARDUCOPTER_RTL = protocol.ARDUCOPTER_MODES["RTL"]
#: Modes the stand-in knows; a pilot mode without a pilot (no RC) holds position in the air.
ARDUCOPTER_KNOWN_MODES = {number: name for name, number in protocol.ARDUCOPTER_MODES.items()}
#: Modes that need a position estimate (arming in them, or entering them armed).
ARDUCOPTER_POSITION_MODES = {protocol.ARDUCOPTER_MODES[n]
                             for n in ("AUTO", "GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE")}
ARDUCOPTER_SPOOL_UP_TIME = 3.4  # s from the takeoff ACK to lift-off, measured
ARDUCOPTER_TOUCHDOWN_DISARM = 2.0  # s from touching down in LAND to disarming, measured
_YAW_LOOK_AHEAD_SPEED = 1.0  # m/s: below this the heading is kept (no direction of travel)


class ArduCopterAutopilot(Autopilot):
    """ArduCopter 4.8-dev: GUIDED, arming, takeoff, LAND/RTL, as measured (module docstring)."""

    flavour = "ardupilot"
    mavlink_autopilot = 3  # MAV_AUTOPILOT_ARDUPILOTMEGA

    def __init__(self, parameters: ParameterTable | None = None,
                 timing: StartupTiming | None = None, start_time: float = 0.0,
                 initial_heading: float = 0.0):
        super().__init__(parameters or ParameterTable(ARDUCOPTER_PARAMETERS),
                         timing or StartupTiming(), start_time)
        self.mode = ARDUCOPTER_STABILIZE
        self._mode_set_during_boot = False
        self._boot_done = False
        self.phase = Phase.LANDED
        self._phase_since = start_time
        self.submode = Submode.VEL_ACCEL
        self._shaper: InputShaper | None = None
        self._target_position = np.zeros(3)
        self._target_velocity = np.zeros(3)
        self._target_acceleration = np.zeros(3)
        self._target_time = start_time
        self._track_position = False
        self._limit_total = False
        self._takeoff_altitude = 0.0
        self._heading_target = float(initial_heading)
        self._yaw_rate = 0.0
        self._yaw_mode = "default"  # default (parameter WP_YAW_BEHAVIOR), angle, rate, hold
        self._rtl_stage = ""

    # -- reporting -------------------------------------------------------------------------
    @property
    def mode_name(self) -> str:
        """The current mode's name (ArduCopter's own names)."""
        return ARDUCOPTER_KNOWN_MODES.get(self.mode, str(self.mode))

    def heartbeat(self, now: float) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status) as the SITL reports them."""
        base = MODE_FLAG_CUSTOM_MODE_ENABLED | MODE_FLAG_STABILIZE_ENABLED | \
            MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.mode == ARDUCOPTER_GUIDED:
            base |= MODE_FLAG_GUIDED_ENABLED
        if self.armed:
            base |= MODE_FLAG_SAFETY_ARMED
        flying = self.armed and self.phase in (Phase.CLIMB, Phase.FLYING)
        return base, self.mode, STATE_ACTIVE if flying else STATE_STANDBY

    def position_target(self, now: float) -> PositionTarget | None:
        """The GUIDED target (sub-mode mask, NED); None outside GUIDED (the real sends none)."""
        if self.mode != ARDUCOPTER_GUIDED:
            return None
        mask = self.submode.echo_mask
        if self.submode == Submode.TAKEOFF:  # the real one reports zeros while taking off
            return PositionTarget(mask, _ZERO3, _ZERO3, _ZERO3)
        position = _ned(self._target_position) if mask & 7 == 0 else _ZERO3
        velocity = _ned(self._target_velocity) if mask & 56 == 0 else _ZERO3
        acceleration = _ned(self._target_acceleration) if mask & 448 == 0 else _ZERO3
        return PositionTarget(mask, position, velocity, acceleration)

    # -- limits ----------------------------------------------------------------------------
    def _horizontal_limits(self) -> HorizontalLimits:
        p = self.parameters
        return HorizontalLimits(p["WP_SPD"], p["WP_ACC"], p["PSC_JERK_NE"])

    def _vertical_limits(self) -> VerticalLimits:
        p = self.parameters
        return VerticalLimits(p["WP_SPD_UP"], p["WP_SPD_DN"], p["WP_ACC_Z"], p["PSC_JERK_D"])

    def _tilt_limit(self) -> float:
        return math.radians(self.parameters["ATC_ANGLE_MAX"])

    def _flyable_acceleration(self) -> float:
        """90 % of the horizontal acceleration the lean limit allows (10 % for feedback)."""
        return 0.9 * GRAVITY * math.tan(self._tilt_limit())

    # -- commands --------------------------------------------------------------------------
    def command(self, command: int, params: tuple[float, ...], now: float,
                view: VehicleView) -> MavResult | None:
        """DO_SET_MODE, ARM_DISARM, NAV_TAKEOFF, NAV_LAND, RETURN_TO_LAUNCH; None for others."""
        p = tuple(params) + (0.0,) * (7 - len(params))
        if command == CMD_DO_SET_MODE:
            if not int(p[0]) & MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED
            return self.request_mode(int(p[1]), now, view)
        if command == CMD_COMPONENT_ARM_DISARM:
            return self._arm_command(p[0], p[1] == ARM_FORCE_MAGIC, now)
        if command == CMD_NAV_TAKEOFF:
            return self._takeoff(p[6], now, view)
        if command == CMD_NAV_LAND:
            return self.request_mode(ARDUCOPTER_LAND, now, view)
        if command == CMD_NAV_RETURN_TO_LAUNCH:
            return self.request_mode(ARDUCOPTER_RTL, now, view)
        return None

    def request_mode(self, mode: int, now: float, view: VehicleView) -> MavResult:
        """DO_SET_MODE / SET_MODE with a custom mode (module docstring for the rules)."""
        if mode not in ARDUCOPTER_KNOWN_MODES:
            return MavResult.FAILED
        if mode == self.mode:
            return MavResult.ACCEPTED  # no re-initialisation, as the real one
        needs_position = mode in ARDUCOPTER_POSITION_MODES
        if needs_position and not self.ready(now):
            if self.armed:
                return MavResult.FAILED
            self.say(2, "PreArm: Need Position Estimate")
        if self.armed and mode == protocol.ARDUCOPTER_MODES["AUTO"]:
            return MavResult.FAILED  # no mission
        if not self.booted(now):
            self._mode_set_during_boot = True
        self.mode = mode
        self._enter_mode(now, view)
        return MavResult.ACCEPTED

    def _enter_mode(self, now: float, view: VehicleView) -> None:
        if self.mode == ARDUCOPTER_GUIDED:
            self._yaw_mode = "default"
            self._start_submode(Submode.VEL_ACCEL, now, view)
            self._target_velocity[:] = 0.0
            self._target_acceleration[:] = 0.0
        elif self.mode == ARDUCOPTER_RTL:
            self._rtl_stage = "climb"
            self._start_submode(Submode.POS, now, view)
            altitude = max(view.position[2], self.parameters["RTL_ALT_M"])
            self._target_position = np.array([view.position[0], view.position[1], altitude])
        elif self.mode == ARDUCOPTER_LAND:
            self._start_submode(Submode.POS, now, view)
            self._target_position = np.array(view.position, dtype=float)
        else:  # pilot modes without a pilot: brake and hold
            self._start_submode(Submode.VEL_ACCEL, now, view)
            self._target_velocity[:] = 0.0
            self._target_acceleration[:] = 0.0

    def _arm_command(self, arm: float, force: bool, now: float) -> MavResult:
        if arm == 0.0:
            if not self.armed:
                return MavResult.ACCEPTED
            if self.phase in (Phase.CLIMB, Phase.FLYING) and not force:
                return MavResult.FAILED
            if self.phase in (Phase.CLIMB, Phase.FLYING):
                self.phase = Phase.FALLING
            else:
                self.phase = Phase.LANDED
            self._disarm()
            return MavResult.ACCEPTED
        if arm != 1.0:
            return MavResult.FAILED
        if self.armed:
            return MavResult.ACCEPTED
        if not force:
            if not self.booted(now):
                self.say(2, "Arm: System not initialised")
                return MavResult.FAILED
            if now - self.start_time < self.timing.arming_after:
                self.say(2, "Arm: Gyros inconsistent")
                return MavResult.FAILED
            if self.mode in ARDUCOPTER_POSITION_MODES and not self.ready(now):
                self.say(2, "Arm: Need Position Estimate")
                return MavResult.FAILED
            if self.mode in (ARDUCOPTER_LAND, ARDUCOPTER_RTL, protocol.ARDUCOPTER_MODES["AUTO"]):
                self.say(2, "Arm: Mode not armable")
                return MavResult.FAILED
        if self.phase not in (Phase.LANDED, Phase.TOUCHDOWN):
            return MavResult.FAILED
        self._arm(now)
        self.phase = Phase.LANDED
        self._phase_since = now
        return MavResult.ACCEPTED

    def _takeoff(self, altitude: float, now: float, view: VehicleView) -> MavResult:
        if (self.mode != ARDUCOPTER_GUIDED or not self.armed or self.phase != Phase.LANDED
                or not math.isfinite(altitude) or altitude <= 0.0):
            return MavResult.FAILED
        self._start_submode(Submode.TAKEOFF, now, view)
        self._takeoff_altitude = float(altitude)
        self._target_position = np.array([view.position[0], view.position[1], altitude])
        self._yaw_mode = "hold"
        self._heading_target = view.heading
        self.phase = Phase.SPOOL_UP
        self._phase_since = now
        self.landed_state = LandedState.TAKEOFF
        return MavResult.ACCEPTED

    # -- setpoints -------------------------------------------------------------------------
    def setpoint(self, setpoint: Setpoint, now: float, view: VehicleView) -> None:
        """SET_POSITION_TARGET_LOCAL_NED: ignored outside GUIDED (module docstring)."""
        if self.mode != ARDUCOPTER_GUIDED:
            return
        mask = int(setpoint.type_mask)
        use_position = mask & protocol.IGNORE_POSITION == 0
        use_velocity = mask & protocol.IGNORE_VELOCITY == 0
        use_acceleration = mask & protocol.IGNORE_ACCELERATION == 0
        supported = setpoint.frame in (protocol.FRAME_LOCAL_NED, _FRAME_LOCAL_OFFSET_NED,
                                       protocol.FRAME_BODY_NED, _FRAME_BODY_OFFSET_NED)
        used = ((setpoint.position if use_position else ())
                + (setpoint.velocity if use_velocity else ())
                + (setpoint.acceleration if use_acceleration else ()))
        if not supported or mask & protocol.FORCE_SETPOINT or not _finite(used):
            self._hold(now, view)
            return
        if use_position and use_velocity:
            submode = Submode.POS_VEL_ACCEL
        elif use_velocity:
            submode = Submode.VEL_ACCEL
        elif use_acceleration and not use_position:
            submode = Submode.ACCEL
        elif use_position and not use_acceleration:
            submode = Submode.POS
        else:
            self._hold(now, view)
            return
        body = setpoint.frame in (protocol.FRAME_BODY_NED, _FRAME_BODY_OFFSET_NED)
        offset = setpoint.frame != protocol.FRAME_LOCAL_NED

        def to_enu(vector_ned: tuple[float, float, float]) -> np.ndarray:
            vector = frames.ned_to_enu(vector_ned)
            if body:  # body frames: x forward, y right (NED-like), rotated by the heading
                forward, right = vector[1], vector[0]
                c, s = math.cos(view.heading), math.sin(view.heading)
                vector = np.array([c * forward + s * right, s * forward - c * right, vector[2]])
            return vector

        if submode != self.submode or self.phase in (Phase.SPOOL_UP, Phase.CLIMB):
            self._start_submode(submode, now, view)
            if self.phase == Phase.CLIMB:
                self.phase = Phase.FLYING
                self.landed_state = LandedState.IN_AIR
            elif self.phase == Phase.SPOOL_UP:  # the takeoff is dropped; it stays landed
                self.phase = Phase.LANDED
                self.landed_state = LandedState.ON_GROUND
        if use_position:
            position = to_enu(setpoint.position)
            self._target_position = position + view.position if offset else position
        self._target_velocity = to_enu(setpoint.velocity) if use_velocity else np.zeros(3)
        self._target_acceleration = (to_enu(setpoint.acceleration) if use_acceleration
                                     else np.zeros(3))
        self._target_time = now
        use_yaw = mask & protocol.IGNORE_YAW == 0 and math.isfinite(setpoint.yaw)
        use_yaw_rate = mask & protocol.IGNORE_YAW_RATE == 0 and math.isfinite(setpoint.yaw_rate)
        if use_yaw:
            self._yaw_mode = "angle"
            yaw_ned = setpoint.yaw + (frames.yaw_enu_to_ned(view.heading) if body else 0.0)
            self._heading_target = frames.yaw_ned_to_enu(yaw_ned)
        elif use_yaw_rate:
            self._yaw_mode = "rate"
            self._yaw_rate = frames.yaw_rate_ned_to_enu(setpoint.yaw_rate)
        else:
            self._yaw_mode = "default"

    def _hold(self, now: float, view: VehicleView) -> None:
        """The real one's reaction to an unusable setpoint: VelAccel with zero targets."""
        self._start_submode(Submode.VEL_ACCEL, now, view)
        self._target_velocity = np.zeros(3)
        self._target_acceleration = np.zeros(3)
        self._target_time = now

    def _start_submode(self, submode: Submode, now: float, view: VehicleView) -> None:
        """Enter a GUIDED sub-mode, as ArduCopter's pva_control_start.

        The correction limits are latched and the shaping restarts from the vehicle's state.
        """
        self.submode = submode
        self._shaper = InputShaper(
            ShapedState.at(view.position, view.velocity),
            self._horizontal_limits(), self._vertical_limits(),
        )
        self._target_position = np.array(view.position, dtype=float)
        self._target_velocity = np.zeros(3)
        self._target_acceleration = np.zeros(3)
        self._target_time = now

    # -- stepping --------------------------------------------------------------------------
    def step(self, now: float, dt: float, view: VehicleView) -> Demand:
        """Advance one step: start-up events, arming timers, the phase of flight, the target."""
        if not self._boot_done and self.booted(now):
            self._boot_done = True
            self.say(6, "ArduPilot Ready")
            if self._mode_set_during_boot and self.mode != ARDUCOPTER_STABILIZE:
                self.mode = ARDUCOPTER_STABILIZE
                self._enter_mode(now, view)
        if not self._ready_announced and self.ready(now):
            self._ready_announced = True
            self.say(6, "EKF3 IMU0 origin set")
            self.say(6, "EKF3 IMU0 is using GPS")
        tilt = self._tilt_limit()
        if self.phase == Phase.FALLING:
            if view.on_ground:
                self.phase = Phase.LANDED
            return Demand(Motors.OFF, None, view.heading, tilt)
        if not self.armed:
            return Demand(Motors.OFF, None, view.heading, tilt)
        if self.phase in (Phase.LANDED, Phase.TOUCHDOWN):
            return self._on_ground(now, view, tilt)
        if self.phase == Phase.SPOOL_UP:
            if now - self._phase_since < ARDUCOPTER_SPOOL_UP_TIME:
                self._auto_disarm(now)
                return Demand(Motors.IDLE, None, view.heading, tilt)
            self.phase = Phase.CLIMB
            self._shaper = InputShaper(ShapedState.at(view.position), self._horizontal_limits(),
                                       self._vertical_limits())
        desired = self._advance_target(now, dt, view)
        if self.phase == Phase.CLIMB and (
                abs(desired.position[2] - self._takeoff_altitude) < 0.05
                and abs(desired.velocity[2]) < 0.1):
            self.phase = Phase.FLYING
            self.landed_state = LandedState.IN_AIR
        if self.phase == Phase.FLYING and view.on_ground and desired.velocity[2] <= 0.0 and \
                self.mode in (ARDUCOPTER_LAND, ARDUCOPTER_RTL) and self._rtl_stage in ("", "land"):
            self.phase = Phase.TOUCHDOWN
            self._phase_since = now
        return Demand(Motors.FLY, desired, self._heading(desired, view), tilt)

    def _on_ground(self, now: float, view: VehicleView, tilt: float) -> Demand:
        if self.phase == Phase.TOUCHDOWN:
            if now - self._phase_since >= ARDUCOPTER_TOUCHDOWN_DISARM:
                self.phase = Phase.LANDED
                self._disarm()
                return Demand(Motors.OFF, None, view.heading, tilt)
            return Demand(Motors.IDLE, None, view.heading, tilt)
        self._auto_disarm(now)
        return Demand(Motors.IDLE if self.armed else Motors.OFF, None, view.heading, tilt)

    def _auto_disarm(self, now: float) -> None:
        delay = self.parameters["DISARM_DELAY"]
        if self.armed and delay > 0 and self.armed_since is not None \
                and now - self.armed_since >= delay:
            self.phase = Phase.LANDED
            self._disarm()

    def _advance_target(self, now: float, dt: float, view: VehicleView) -> ShapedState:
        """Move the stored target on, apply GUID_TIMEOUT, shape it (one step)."""
        assert self._shaper is not None
        if self.mode == ARDUCOPTER_LAND or (self.mode == ARDUCOPTER_RTL
                                            and self._rtl_stage == "land"):
            return self._landing_step(dt)
        if self.mode == ARDUCOPTER_RTL:
            self._rtl_progress(view)
        submode = self.submode
        if submode in (Submode.POS_VEL_ACCEL, Submode.VEL_ACCEL, Submode.ACCEL) and \
                self.mode == ARDUCOPTER_GUIDED and \
                now - self._target_time > self.parameters["GUID_TIMEOUT"]:
            self._target_velocity = np.zeros(3)
            self._target_acceleration = np.zeros(3)
        # the stored target moves with its own velocity and acceleration
        if submode == Submode.POS_VEL_ACCEL:
            self._target_position = (self._target_position + self._target_velocity * dt
                                     + 0.5 * self._target_acceleration * dt * dt)
        if submode in (Submode.POS_VEL_ACCEL, Submode.VEL_ACCEL):
            self._target_velocity = self._target_velocity + self._target_acceleration * dt
        shaper = self._shaper
        # the lean limit acts at once (the other limits are latched at the sub-mode start)
        shaper.horizontal = dataclasses.replace(
            shaper.horizontal, flyable_acceleration=self._flyable_acceleration())
        if submode == Submode.POS_VEL_ACCEL:
            return shaper.step(dt, self._target_position, self._target_velocity,
                               self._target_acceleration, limit_total=False)
        if submode in (Submode.POS, Submode.TAKEOFF):
            return shaper.step(dt, self._target_position, np.zeros(3), np.zeros(3))
        if submode == Submode.VEL_ACCEL:
            return shaper.step(dt, shaper.state.position, self._target_velocity,
                               self._target_acceleration, track_position=False,
                               limit_total=False)
        return shaper.step(dt, shaper.state.position, shaper.state.velocity,
                           self._target_acceleration, track_position=False, limit_total=False)

    def _landing_step(self, dt: float) -> ShapedState:
        assert self._shaper is not None
        shaper = self._shaper
        p = self.parameters
        height = shaper.state.position[2]
        speed = p["LAND_SPD_MS"] if height <= p["LAND_ALT_LOW_M"] else p["WP_SPD_DN"]
        target = np.array([self._target_position[0], self._target_position[1],
                           shaper.state.position[2]])
        self.landed_state = LandedState.LANDING
        return shaper.step(dt, target, np.array([0.0, 0.0, -speed]), np.zeros(3))

    def _rtl_progress(self, view: VehicleView) -> None:
        altitude = self._target_position[2]
        if self._rtl_stage == "climb" and view.position[2] >= altitude - 0.2:
            self._rtl_stage = "return"
            self._target_position = np.array([0.0, 0.0, altitude])
        elif self._rtl_stage == "return" and math.hypot(*view.position[:2]) < 1.0 and \
                math.hypot(*view.velocity[:2]) < 0.3:
            self._rtl_stage = "land"

    def _heading(self, desired: ShapedState, view: VehicleView) -> float:
        if self._yaw_mode == "angle":
            return self._heading_target
        if self._yaw_mode == "rate":
            return view.heading + self._yaw_rate * 0.25  # a quarter second ahead
        if self._yaw_mode == "default" and self.parameters["WP_YAW_BEHAVIOR"] > 0:
            speed = math.hypot(desired.velocity[0], desired.velocity[1])
            if speed > _YAW_LOOK_AHEAD_SPEED:
                self._heading_target = math.atan2(desired.velocity[1], desired.velocity[0])
        return self._heading_target


# ------------------------------------------------------------------------------------------
# PX4
# ------------------------------------------------------------------------------------------

PX4_MAIN_POSCTL = 3
PX4_MAIN_AUTO = 4
PX4_MAIN_OFFBOARD = protocol.PX4_MAIN_MODE_OFFBOARD
PX4_SUB_TAKEOFF = 2
PX4_SUB_LOITER = 3
PX4_SUB_LAND = 6
PX4_KNOWN_MODES = {(PX4_MAIN_POSCTL, 0): "POSCTL", (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF): "TAKEOFF",
                   (PX4_MAIN_AUTO, PX4_SUB_LOITER): "HOLD", (PX4_MAIN_AUTO, PX4_SUB_LAND): "LAND",
                   (PX4_MAIN_OFFBOARD, 0): "OFFBOARD"}
#: s: a setpoint younger than this keeps the offboard signal present (so a stream needs about
#: 2 Hz); lost for this plus COM_OF_LOSS_T, the failsafe acts (measured: 1.4-2.0 s at the
#: default COM_OF_LOSS_T = 1 s).
PX4_SIGNAL_TIMEOUT = 0.5
PX4_MAV_AUTOPILOT = 12


class Px4Autopilot(Autopilot):
    """PX4 v1.16 OFFBOARD, as measured on its SITL (with SIH physics).

    - Boots in Hold (AUTO_LOITER, 4/3). DO_SET_MODE: param2 main mode, param3 sub mode.
    - The offboard signal is present while the last usable setpoint is younger than 0.5 s.
      OFFBOARD (6) is entered on request when the signal is present (0.25 s of a 10 Hz stream
      was enough: no "more than 1 s" rule in this version), and while disarmed also without it
      (arming is then TEMPORARILY_REJECTED). Armed without the signal, the request is ACKed
      (ACCEPTED) but the mode does not change.
    - OFFBOARD, flying, signal lost for PX4_SIGNAL_TIMEOUT + COM_OF_LOSS_T: failsafe to
      Position mode (3), system status CRITICAL; without RC sticks the vehicle descends at
      MPC_LAND_SPEED, lands and disarms. Setpoints coming back before that restore OFFBOARD
      (PX4 keeps the user's intended mode through a failsafe).
    - Setpoints: LOCAL_NED and BODY_NED only (others are dropped: no signal); a group counts
      only with all three axes; the FORCE bit is ignored (the real v1.16 flew a FORCE
      setpoint). A setpoint with no usable group keeps the signal and holds position.
    - Position control: speed limited to MPC_XY_VEL_MAX and MPC_Z_VEL_MAX_UP/DN, tilt to
      MPC_TILTMAX_AIR; OFFBOARD setpoints are not smoothed (no acceleration or jerk limit).
    - Armed on the ground: disarmed after COM_DISARM_PRFLT without taking off. NAV_TAKEOFF:
      AUTO_TAKEOFF to MIS_TAKEOFF_ALT, then Hold. NAV_LAND / AUTO_LAND: descend at
      MPC_LAND_SPEED, disarm on the ground.
    """

    flavour = "px4"
    mavlink_autopilot = PX4_MAV_AUTOPILOT

    def __init__(self, parameters: ParameterTable | None = None,
                 timing: StartupTiming | None = None, start_time: float = 0.0,
                 initial_heading: float = 0.0):
        super().__init__(parameters or ParameterTable(PX4_PARAMETERS),
                         timing or StartupTiming(boot_time=0.0, ready_after=3.0), start_time)
        self.intended = (PX4_MAIN_AUTO, PX4_SUB_LOITER)
        self.failsafe = False
        self.phase = Phase.LANDED
        self._last_setpoint: float | None = None
        self._target: tuple[np.ndarray | None, np.ndarray | None, np.ndarray | None] = \
            (None, None, None)
        self._hold_position: np.ndarray | None = None
        self._shaper: InputShaper | None = None
        self._heading_target = float(initial_heading)

    # -- reporting -------------------------------------------------------------------------
    @property
    def mode(self) -> tuple[int, int]:
        """(main, sub) shown in HEARTBEAT: Position mode during the failsafe, else intended."""
        return (PX4_MAIN_POSCTL, 0) if self.failsafe else self.intended

    @property
    def mode_name(self) -> str:
        """The shown mode's name (as QGroundControl names PX4 modes)."""
        return PX4_KNOWN_MODES.get(self.mode, f"{self.mode[0]}/{self.mode[1]}")

    @property
    def custom_mode(self) -> int:
        """HEARTBEAT.custom_mode: main << 16 | sub << 24."""
        main, sub = self.mode
        return (main << 16) | (sub << 24)

    def heartbeat(self, now: float) -> tuple[int, int, int]:
        """(base_mode, custom_mode, system_status)."""
        main, _ = self.mode
        base = MODE_FLAG_CUSTOM_MODE_ENABLED
        if main == PX4_MAIN_AUTO:
            base |= 4 | MODE_FLAG_GUIDED_ENABLED | MODE_FLAG_STABILIZE_ENABLED
        elif main == PX4_MAIN_POSCTL:
            base |= MODE_FLAG_STABILIZE_ENABLED | MODE_FLAG_MANUAL_INPUT_ENABLED
        elif main == PX4_MAIN_OFFBOARD and self._signal(now):
            base |= MODE_FLAG_STABILIZE_ENABLED
        if self.armed:
            base |= MODE_FLAG_SAFETY_ARMED
        if self.failsafe:
            status = STATE_CRITICAL
        else:
            status = STATE_ACTIVE if self.armed and self.phase != Phase.LANDED else STATE_STANDBY
        return base, self.custom_mode, status

    def position_target(self, now: float) -> PositionTarget | None:
        """PX4 streams its position controller's setpoint all the time (type_mask 0)."""
        if self._shaper is None:
            return None
        s = self._shaper.state
        return PositionTarget(0, _ned(s.position), _ned(s.velocity), _ned(s.acceleration),
                              frames.yaw_enu_to_ned(self._heading_target))

    # -- helpers ---------------------------------------------------------------------------
    def _signal(self, now: float) -> bool:
        return self._last_setpoint is not None and \
            now - self._last_setpoint <= PX4_SIGNAL_TIMEOUT

    def _limits(self) -> tuple[HorizontalLimits, VerticalLimits]:
        """Speed limits of PX4 position control.

        OFFBOARD setpoints are not smoothed: the acceleration is bounded only by the tilt
        (flyable acceleration, set in :meth:`step`) and the jerk is high (40 m/s^3, a
        velocity loop of ~5 /s as PX4's).
        """
        p = self.parameters
        tilt_accel = 0.9 * GRAVITY * math.tan(math.radians(p["MPC_TILTMAX_AIR"]))
        return (HorizontalLimits(max(p["MPC_XY_VEL_MAX"], 0.1), tilt_accel, 40.0),
                VerticalLimits(p["MPC_Z_VEL_MAX_UP"], p["MPC_Z_VEL_MAX_DN"], 4.0, 40.0))

    def _hold_here(self, view: VehicleView) -> None:
        self._hold_position = np.array(view.position, dtype=float)

    # -- commands --------------------------------------------------------------------------
    def command(self, command: int, params: tuple[float, ...], now: float,
                view: VehicleView) -> MavResult | None:
        """DO_SET_MODE (param2 main, param3 sub), ARM_DISARM, NAV_TAKEOFF, NAV_LAND."""
        p = tuple(params) + (0.0,) * (7 - len(params))
        if command == CMD_DO_SET_MODE:
            if not int(p[0]) & MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MavResult.DENIED
            return self._request_mode(int(p[1]), int(p[2]), now, view)
        if command == CMD_COMPONENT_ARM_DISARM:
            return self._arm_command(p[0], p[1] == ARM_FORCE_MAGIC, now, view)
        if command == CMD_NAV_TAKEOFF:
            if not self.ready(now):
                return MavResult.TEMPORARILY_REJECTED
            self._request_mode(PX4_MAIN_AUTO, PX4_SUB_TAKEOFF, now, view)
            return MavResult.ACCEPTED
        if command == CMD_NAV_LAND:
            self._request_mode(PX4_MAIN_AUTO, PX4_SUB_LAND, now, view)
            return MavResult.ACCEPTED
        return None

    def set_mode_message(self, base_mode: int, custom_mode: int, now: float,
                         view: VehicleView) -> MavResult:
        """SET_MODE: custom_mode carries main and sub mode."""
        return self.command(CMD_DO_SET_MODE, (float(base_mode), float((custom_mode >> 16) & 255),
                                              float((custom_mode >> 24) & 255)), now,
                            view) or MavResult.UNSUPPORTED

    def _request_mode(self, main: int, sub: int, now: float, view: VehicleView) -> MavResult:
        if main == PX4_MAIN_OFFBOARD:
            sub = 0
        if (main, sub) not in PX4_KNOWN_MODES:
            return MavResult.UNSUPPORTED
        if main == PX4_MAIN_OFFBOARD and self.armed and not self._signal(now):
            return MavResult.ACCEPTED  # ACKed, not entered (measured in the air)
        self.intended = (main, sub)
        self.failsafe = False
        self._hold_here(view)
        if (main, sub) == (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF):
            self._hold_position[2] = self.parameters["MIS_TAKEOFF_ALT"]
        return MavResult.ACCEPTED

    def _arm_command(self, arm: float, force: bool, now: float, view: VehicleView) -> MavResult:
        if arm == 0.0:
            if self.armed and self.phase == Phase.FLYING and not force:
                return MavResult.FAILED
            if self.phase == Phase.FLYING:
                self.phase = Phase.FALLING
            self._disarm_px4()
            return MavResult.ACCEPTED
        if self.armed:
            return MavResult.ACCEPTED
        if not force:
            if not self.ready(now):
                return MavResult.TEMPORARILY_REJECTED
            if self.intended[0] == PX4_MAIN_OFFBOARD and not self._signal(now):
                return MavResult.TEMPORARILY_REJECTED
        self._arm(now)
        self.phase = Phase.LANDED
        self._shaper = InputShaper(ShapedState.at(view.position), *self._limits())
        self._hold_here(view)
        if self.intended == (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF):
            self._hold_position[2] = self.parameters["MIS_TAKEOFF_ALT"]
        return MavResult.ACCEPTED

    def _disarm_px4(self) -> None:
        self._disarm()
        self.failsafe = False
        if self.phase != Phase.FALLING:
            self.phase = Phase.LANDED

    # -- setpoints -------------------------------------------------------------------------
    def setpoint(self, setpoint: Setpoint, now: float, view: VehicleView) -> None:
        """Take a setpoint: groups of three axes, LOCAL_NED or BODY_NED (see the class)."""
        if setpoint.frame not in (protocol.FRAME_LOCAL_NED, protocol.FRAME_BODY_NED):
            return  # dropped: does not count as signal (measured with LOCAL_OFFSET_NED)
        self._last_setpoint = now
        if self.failsafe and self.intended[0] == PX4_MAIN_OFFBOARD:
            self.failsafe = False  # the signal is back: the intended mode again
        mask = int(setpoint.type_mask)
        body = setpoint.frame == protocol.FRAME_BODY_NED

        def to_enu(vector_ned: tuple[float, float, float]) -> np.ndarray:
            vector = frames.ned_to_enu(vector_ned)
            if body:
                forward, right = vector[1], vector[0]
                c, s = math.cos(view.heading), math.sin(view.heading)
                vector = np.array([c * forward + s * right, s * forward - c * right, vector[2]])
            return vector

        groups = []
        for bits, values in ((protocol.IGNORE_POSITION, setpoint.position),
                             (protocol.IGNORE_VELOCITY, setpoint.velocity),
                             (protocol.IGNORE_ACCELERATION, setpoint.acceleration)):
            groups.append(to_enu(values) if mask & bits == 0 and _finite(values) else None)
        if body and groups[0] is not None:
            groups[0] = groups[0] + view.position
        if all(g is None for g in groups):
            if any(group is not None for group in self._target):
                self._hold_here(view)
            self._target = (None, None, None)
        else:
            self._target = (groups[0], groups[1], groups[2])
        if mask & protocol.IGNORE_YAW == 0 and math.isfinite(setpoint.yaw):
            self._heading_target = frames.yaw_ned_to_enu(setpoint.yaw)

    # -- stepping --------------------------------------------------------------------------
    def step(self, now: float, dt: float, view: VehicleView) -> Demand:
        """Advance one step: failsafe, mode behaviour, takeoff from the ground, landing."""
        p = self.parameters
        tilt = math.radians(p["MPC_TILTMAX_AIR"])
        if self.phase == Phase.FALLING:
            if view.on_ground:
                self.phase = Phase.LANDED
            return Demand(Motors.OFF, None, view.heading, tilt)
        if not self.armed:
            return Demand(Motors.OFF, None, view.heading, tilt)
        assert self._shaper is not None and self._hold_position is not None
        if self.intended[0] == PX4_MAIN_OFFBOARD and not self.failsafe and \
                self.phase == Phase.FLYING and (self._last_setpoint is None or now
                                                - self._last_setpoint > PX4_SIGNAL_TIMEOUT
                                                + p["COM_OF_LOSS_T"]):
            self.failsafe = True
            self._hold_here(view)
            self.say(4, "Failsafe: no offboard signal, Position mode")
        shaper = self._shaper
        shaper.horizontal, shaper.vertical = self._limits()
        shaper.horizontal = dataclasses.replace(
            shaper.horizontal, flyable_acceleration=0.9 * GRAVITY * math.tan(tilt))
        main, sub = self.mode
        zero = np.zeros(3)
        if main == PX4_MAIN_OFFBOARD:
            position, velocity, acceleration = self._offboard_reference(shaper)
        elif main == PX4_MAIN_POSCTL or (main, sub) == (PX4_MAIN_AUTO, PX4_SUB_LAND):
            # Position mode without RC sticks descends (measured), as does AUTO_LAND
            position = np.array([self._hold_position[0], self._hold_position[1],
                                 shaper.state.position[2]])
            velocity, acceleration = np.array([0.0, 0.0, -p["MPC_LAND_SPEED"]]), zero
        else:
            if (main, sub) == (PX4_MAIN_AUTO, PX4_SUB_TAKEOFF) and self.phase == Phase.FLYING \
                    and abs(view.position[2] - self._hold_position[2]) < 0.2:
                self.intended = (PX4_MAIN_AUTO, PX4_SUB_LOITER)
            position, velocity, acceleration = self._hold_position, zero, zero
        if self.phase == Phase.LANDED:
            if position[2] <= view.position[2] + 0.1 and velocity[2] <= 0.05:
                delay = p["COM_DISARM_PRFLT"]
                if delay > 0 and self.armed_since is not None and \
                        now - self.armed_since >= delay:
                    self._disarm_px4()
                    return Demand(Motors.OFF, None, view.heading, tilt)
                shaper.state = ShapedState.at(view.position)
                return Demand(Motors.IDLE, None, view.heading, tilt)
            self.phase = Phase.FLYING
            self.landed_state = LandedState.IN_AIR
        descending = main == PX4_MAIN_POSCTL or (main, sub) == (PX4_MAIN_AUTO, PX4_SUB_LAND)
        self.landed_state = LandedState.LANDING if descending else LandedState.IN_AIR
        if descending and view.on_ground:
            self._disarm_px4()
            return Demand(Motors.OFF, None, view.heading, tilt)
        desired = shaper.step(dt, position, velocity, acceleration)
        return Demand(Motors.FLY, desired, self._heading_target, tilt)

    def _offboard_reference(self, shaper: InputShaper) -> tuple[np.ndarray, np.ndarray,
                                                                 np.ndarray]:
        """Position, velocity, acceleration to shape toward, from the groups given."""
        position, velocity, acceleration = self._target
        zero = np.zeros(3)
        if position is None and velocity is None and acceleration is None:
            assert self._hold_position is not None
            return self._hold_position, zero, zero
        if position is None:  # velocity (and acceleration) control: no position correction
            position = shaper.state.position  # zero position error
            velocity = velocity if velocity is not None else shaper.state.velocity
        return (np.array(position), zero if velocity is None else np.array(velocity),
                zero if acceleration is None else np.array(acceleration))


def make_autopilot(flavour: str, *, parameters: dict[str, float] | None = None,
                   timing: StartupTiming | None = None, start_time: float = 0.0,
                   initial_heading: float = 0.0) -> Autopilot:
    """The autopilot model of ``flavour`` ("ardupilot" or "px4") with parameter overrides."""
    if flavour == "ardupilot":
        return ArduCopterAutopilot(ParameterTable(ARDUCOPTER_PARAMETERS, parameters), timing,
                                   start_time, initial_heading)
    if flavour == "px4":
        return Px4Autopilot(ParameterTable(PX4_PARAMETERS, parameters), timing, start_time,
                            initial_heading)
    raise ValueError(f"flavour must be 'ardupilot' or 'px4', got {flavour!r}")

