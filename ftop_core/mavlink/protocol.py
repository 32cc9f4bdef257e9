"""MAVLink numbers that the tracker and the simulated vehicle agree on (common dialect).

Facts from ``shared/reference/mavlink-autopilots.md`` and the autopilots' own SITL builds.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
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

#: PX4 custom main mode of OFFBOARD; HEARTBEAT.custom_mode = main << 16 | sub << 24.
PX4_MAIN_MODE_OFFBOARD = 6


def px4_main_mode(custom_mode: int) -> int:
    """PX4 main mode from HEARTBEAT.custom_mode (bits 16-23)."""
    return (int(custom_mode) >> 16) & 0xFF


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


_DEG = 3.141592653589793 / 180.0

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
