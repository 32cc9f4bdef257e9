"""MAVLink numbers that the tracker and the simulated vehicle agree on (common dialect).

Facts from ``shared/reference/mavlink-autopilots.md`` and the autopilots' own SITL builds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

__all__ = [
    "CommandLong",
    "MAV_TYPE_GCS",
    "MAV_TYPE_ONBOARD_CONTROLLER",
    "MAV_AUTOPILOT_INVALID",
    "MAV_AUTOPILOT_ARDUPILOTMEGA",
    "MAV_AUTOPILOT_PX4",
    "MAV_STATE_ACTIVE",
    "MAV_MODE_FLAG_CUSTOM_MODE_ENABLED",
    "MAV_MODE_FLAG_SAFETY_ARMED",
    "MAV_COMP_ID_AUTOPILOT1",
    "MAV_COMP_ID_ONBOARD_COMPUTER",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_DO_SET_MODE",
    "MAV_CMD_COMPONENT_ARM_DISARM",
    "MAV_CMD_SET_MESSAGE_INTERVAL",
    "MAV_RESULT_ACCEPTED",
    "MAV_RESULT_IN_PROGRESS",
    "MAV_RESULT_TEMPORARILY_REJECTED",
    "MAV_RESULT_NAMES",
    "MAV_LANDED_STATE_ON_GROUND",
    "MAV_LANDED_STATE_IN_AIR",
    "MAVLINK_MSG_ID_ATTITUDE",
    "MAVLINK_MSG_ID_LOCAL_POSITION_NED",
    "MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED",
    "MAVLINK_MSG_ID_EXTENDED_SYS_STATE",
    "MAVLINK_MSG_ID_SYS_STATUS",
    "MAVLINK_MSG_ID_BATTERY_STATUS",
    "COMMAND_NAMES",
    "command_name",
    "result_name",
    "ARDUCOPTER_MODE_NAMES",
    "PX4_MAIN_MODE_MANUAL",
    "PX4_MAIN_MODE_POSCTL",
    "PX4_MAIN_MODE_AUTO",
    "PX4_AUTO_SUB_MODE_LOITER",
    "PX4_AUTO_SUB_MODE_LAND",
    "px4_sub_mode",
    "px4_custom_mode",
    "px4_mode_name",
    "FRAME_LOCAL_NED",
    "FRAME_BODY_NED",
    "IGNORE_POSITION",
    "IGNORE_VELOCITY",
    "IGNORE_ACCELERATION",
    "FORCE_SETPOINT",
    "IGNORE_YAW",
    "IGNORE_YAW_RATE",
    "TYPE_MASK_PVA",
    "TYPE_MASK_PVA_YAW",
    "ARDUCOPTER_MODES",
    "PX4_MAIN_MODE_OFFBOARD",
    "px4_main_mode",
    "LimitParameter",
    "ARDUPILOT_LIMIT_PARAMETERS",
    "PX4_LIMIT_PARAMETERS",
]

#: HEARTBEAT.type of a ground station and of a companion computer (ftop's own heartbeat).
MAV_TYPE_GCS = 6
MAV_TYPE_ONBOARD_CONTROLLER = 18
#: HEARTBEAT.autopilot values.
MAV_AUTOPILOT_INVALID = 8  # not a flight controller (GCS, companion computer)
MAV_AUTOPILOT_ARDUPILOTMEGA = 3
MAV_AUTOPILOT_PX4 = 12
#: HEARTBEAT.system_status of a flying vehicle.
MAV_STATE_ACTIVE = 4
#: HEARTBEAT.base_mode bits.
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
#: Component ids: the flight controller, and a companion computer (ftop's default).
MAV_COMP_ID_AUTOPILOT1 = 1
MAV_COMP_ID_ONBOARD_COMPUTER = 191

#: MAV_CMD numbers used by the tracker (COMMAND_LONG).
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_SET_MESSAGE_INTERVAL = 511
COMMAND_NAMES = {
    MAV_CMD_NAV_LAND: "NAV_LAND",
    MAV_CMD_NAV_TAKEOFF: "NAV_TAKEOFF",
    MAV_CMD_DO_SET_MODE: "DO_SET_MODE",
    MAV_CMD_COMPONENT_ARM_DISARM: "COMPONENT_ARM_DISARM",
    MAV_CMD_SET_MESSAGE_INTERVAL: "SET_MESSAGE_INTERVAL",
}

#: MAV_RESULT of COMMAND_ACK.
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES = {
    0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
    5: "IN_PROGRESS", 6: "CANCELLED", 7: "COMMAND_LONG_ONLY", 8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME",
}

#: EXTENDED_SYS_STATE.landed_state.
MAV_LANDED_STATE_ON_GROUND = 1
MAV_LANDED_STATE_IN_AIR = 2

#: Message ids whose rates the tracker asks for (MAV_CMD_SET_MESSAGE_INTERVAL).
MAVLINK_MSG_ID_ATTITUDE = 30
MAVLINK_MSG_ID_LOCAL_POSITION_NED = 32
MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED = 85
MAVLINK_MSG_ID_EXTENDED_SYS_STATE = 245
MAVLINK_MSG_ID_SYS_STATUS = 1
MAVLINK_MSG_ID_BATTERY_STATUS = 147


def command_name(command: int) -> str:
    """Readable MAV_CMD name (``MAV_CMD_<number>`` for commands ftop does not use)."""
    return COMMAND_NAMES.get(int(command), f"MAV_CMD_{int(command)}")


def result_name(result: int | None) -> str:
    """Readable MAV_RESULT name; None (no COMMAND_ACK at all) is ``NO_ACK``."""
    if result is None:
        return "NO_ACK"
    return MAV_RESULT_NAMES.get(int(result), f"RESULT_{int(result)}")


@dataclass(frozen=True)
class CommandLong:
    """A COMMAND_LONG to send: command number and its seven float parameters."""

    command: int
    params: tuple[float, ...] = field(default=(0.0,) * 7)

    def __post_init__(self) -> None:
        params = tuple(float(p) for p in self.params)
        if len(params) > 7:
            raise ValueError(f"COMMAND_LONG has 7 parameters, got {len(params)}")
        object.__setattr__(self, "params", params + (0.0,) * (7 - len(params)))

    @property
    def name(self) -> str:
        """Readable command name."""
        return command_name(self.command)


#: MAV_FRAME values accepted for local setpoints.
FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8

#: POSITION_TARGET_TYPEMASK bits: a set bit means "ignore this field".
IGNORE_POSITION = 1 | 2 | 4
IGNORE_VELOCITY = 8 | 16 | 32
IGNORE_ACCELERATION = 64 | 128 | 256
FORCE_SETPOINT = 512
IGNORE_YAW = 1024
IGNORE_YAW_RATE = 2048
#: Position + velocity + acceleration, yaw and yaw rate ignored.
TYPE_MASK_PVA = IGNORE_YAW | IGNORE_YAW_RATE  # 3072
#: Position + velocity + acceleration + yaw, yaw rate ignored.
TYPE_MASK_PVA_YAW = IGNORE_YAW_RATE  # 2048

#: ArduCopter custom_mode numbers (HEARTBEAT.custom_mode) used by ftop.
ARDUCOPTER_MODES = {"STABILIZE": 0, "ALT_HOLD": 2, "AUTO": 3, "GUIDED": 4, "LOITER": 5,
                    "RTL": 6, "LAND": 9, "POSHOLD": 16, "BRAKE": 17}
#: ArduCopter custom_mode -> name (every mode of ArduCopter 4.x, for reporting).
ARDUCOPTER_MODE_NAMES = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP", 15: "AUTOTUNE",
    16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB", 20: "GUIDED_NOGPS",
    21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG", 25: "SYSTEMID",
    26: "AUTOROTATE", 27: "AUTO_RTL", 28: "TURTLE",
}

#: PX4 custom main modes; HEARTBEAT.custom_mode = main << 16 | sub << 24.
PX4_MAIN_MODE_MANUAL = 1
PX4_MAIN_MODE_POSCTL = 3
PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_OFFBOARD = 6
#: PX4 sub modes of AUTO: Hold (loiter) and Land.
PX4_AUTO_SUB_MODE_LOITER = 3
PX4_AUTO_SUB_MODE_LAND = 6
_PX4_MAIN_NAMES = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO",
                   6: "OFFBOARD", 7: "STABILIZED", 8: "RATTITUDE"}
_PX4_AUTO_NAMES = {1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL",
                   6: "LAND", 8: "FOLLOW_TARGET", 9: "PRECLAND"}


def px4_main_mode(custom_mode: int) -> int:
    """PX4 main mode from HEARTBEAT.custom_mode (bits 16-23)."""
    return (int(custom_mode) >> 16) & 0xFF


def px4_sub_mode(custom_mode: int) -> int:
    """PX4 sub mode from HEARTBEAT.custom_mode (bits 24-31)."""
    return (int(custom_mode) >> 24) & 0xFF


def px4_custom_mode(main_mode: int, sub_mode: int = 0) -> int:
    """HEARTBEAT.custom_mode of a PX4 main and sub mode."""
    return (int(main_mode) & 0xFF) << 16 | (int(sub_mode) & 0xFF) << 24


def px4_mode_name(custom_mode: int) -> str:
    """Readable PX4 mode, e.g. ``OFFBOARD`` or ``AUTO.LOITER``."""
    main, sub = px4_main_mode(custom_mode), px4_sub_mode(custom_mode)
    name = _PX4_MAIN_NAMES.get(main, f"MAIN_{main}")
    if main == PX4_MAIN_MODE_AUTO:
        name += "." + _PX4_AUTO_NAMES.get(sub, f"SUB_{sub}")
    return name


@dataclass(frozen=True)
class LimitParameter:
    """An autopilot parameter that limits trajectory tracking.

    Attributes:
        name: parameter id as the autopilot names it.
        quantity: "speed" (m/s), "acceleration" (m/s^2), "lean_angle" (rad) or "jerk" (m/s^3).
        scale: factor from the parameter's unit to SI (cm/s -> m/s: 0.01; deg -> rad; cdeg).
    """

    name: str
    quantity: str
    scale: float


_DEG = math.pi / 180.0

#: ArduCopter: 4.8-dev names first, then the released 4.x names (cm/s, cm/s^2, cdeg); the
#: first one the vehicle knows is used.
ARDUPILOT_LIMIT_PARAMETERS: tuple[LimitParameter, ...] = (
    LimitParameter("WP_SPD", "speed", 1.0),
    LimitParameter("WPNAV_SPEED", "speed", 0.01),
    LimitParameter("WP_ACC", "acceleration", 1.0),
    LimitParameter("WPNAV_ACCEL", "acceleration", 0.01),
    LimitParameter("ATC_ANGLE_MAX", "lean_angle", _DEG),
    LimitParameter("ANGLE_MAX", "lean_angle", 0.01 * _DEG),
    LimitParameter("PSC_JERK_NE", "jerk", 1.0),
    LimitParameter("PSC_JERK_XY", "jerk", 1.0),
)

#: PX4 v1.16 names (SI already, angles in degrees).
PX4_LIMIT_PARAMETERS: tuple[LimitParameter, ...] = (
    LimitParameter("MPC_XY_VEL_MAX", "speed", 1.0),
    LimitParameter("MPC_ACC_HOR_MAX", "acceleration", 1.0),
    LimitParameter("MPC_TILTMAX_AIR", "lean_angle", _DEG),
    LimitParameter("MPC_JERK_MAX", "jerk", 1.0),
)
