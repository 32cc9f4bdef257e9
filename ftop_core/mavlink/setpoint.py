"""SET_POSITION_TARGET_LOCAL_NED from ENU trajectory states: the tracker's one setpoint encoding.

A setpoint carries position, velocity and acceleration together (type_mask 3072, or 2048 with a
yaw): both ArduCopter (GUIDED) and PX4 (OFFBOARD) then run their position controller with
velocity and acceleration feed-forward, which is what a time-parametrised trajectory needs
(``shared/reference/mavlink-autopilots.md``). ArduCopter ignores a whole group (position,
velocity or acceleration) if any one of its three ignore bits is set, so a group is always sent
complete. The frame is MAV_FRAME_LOCAL_NED; ENU -> NED goes through :mod:`.frames` only.

Yaw modes (``yaw_mode`` of tracker_node):

- ``velocity``: nose along the horizontal velocity; below ``min_speed`` the previous heading
  is kept (the heading of a hovering vehicle is undefined by its velocity).
- ``fixed``: a constant heading (the caller's, e.g. the vehicle's heading when tracking began).
- ``ignore``: yaw and yaw rate ignored (3072); the autopilot chooses (ArduCopter turns the nose
  towards the direction of travel).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .frames import enu_to_ned, yaw_enu_to_ned
from .protocol import (
    FRAME_LOCAL_NED,
    IGNORE_ACCELERATION,
    IGNORE_VELOCITY,
    IGNORE_YAW,
    IGNORE_YAW_RATE,
    TYPE_MASK_PVA,
    TYPE_MASK_PVA_YAW,
)

__all__ = [
    "YAW_MODES",
    "TYPE_MASK_POSITION_ONLY",
    "SetpointEnu",
    "SetpointNed",
    "heading_for",
    "to_ned",
    "position_target_fields",
]

YAW_MODES = ("velocity", "fixed", "ignore")

#: Position only (velocity, acceleration, yaw, yaw rate ignored): a plain "hold here" target.
TYPE_MASK_POSITION_ONLY = IGNORE_VELOCITY | IGNORE_ACCELERATION | IGNORE_YAW | IGNORE_YAW_RATE


@dataclass(frozen=True)
class SetpointEnu:
    """One setpoint in the ROS frame: ENU (m, m/s, m/s^2), heading yaw (rad from east) or None.

    ``position_only``: velocity and acceleration are not commanded (a hold target).
    """

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float | None = None
    position_only: bool = False

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "acceleration"):
            # a copy of its own, read-only: the setpoint is a value, not a view of the caller's
            value = np.array(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"setpoint {name} must be 3 finite numbers, got {value!r}")
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        if self.yaw is not None and not math.isfinite(self.yaw):
            raise ValueError(f"setpoint yaw must be finite, got {self.yaw}")


@dataclass(frozen=True)
class SetpointNed:
    """The fields of SET_POSITION_TARGET_LOCAL_NED (NED; yaw rad clockwise from north)."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    yaw: float
    type_mask: int
    frame: int = FRAME_LOCAL_NED


def heading_for(
    velocity_enu: np.ndarray,
    yaw_mode: str,
    *,
    previous: float | None,
    fixed: float | None = None,
    min_speed: float = 0.5,
) -> float | None:
    """Heading (rad from east, ENU) for a setpoint, or None to leave yaw to the autopilot.

    Args:
        velocity_enu: the setpoint's velocity, m/s.
        yaw_mode: ``velocity``, ``fixed`` or ``ignore``.
        previous: the heading sent last (kept while slower than ``min_speed``).
        fixed: the constant heading of ``fixed`` mode.
        min_speed: horizontal speed (m/s) below which ``velocity`` keeps the previous heading.
    """
    if yaw_mode == "ignore":
        return None
    if yaw_mode == "fixed":
        return fixed if fixed is not None else previous
    if yaw_mode != "velocity":
        raise ValueError(f"yaw_mode must be one of {', '.join(YAW_MODES)}, got {yaw_mode!r}")
    vx, vy = float(velocity_enu[0]), float(velocity_enu[1])
    if math.hypot(vx, vy) >= min_speed:
        return math.atan2(vy, vx)
    return previous


def to_ned(setpoint: SetpointEnu) -> SetpointNed:
    """The MAVLink form of an ENU setpoint (frame LOCAL_NED, type mask 3072 / 2048 / hold)."""
    if setpoint.position_only:
        mask = TYPE_MASK_POSITION_ONLY
        if setpoint.yaw is not None:
            mask &= ~IGNORE_YAW
    else:
        mask = TYPE_MASK_PVA if setpoint.yaw is None else TYPE_MASK_PVA_YAW
    return SetpointNed(
        position=enu_to_ned(setpoint.position),
        velocity=np.zeros(3) if setpoint.position_only else enu_to_ned(setpoint.velocity),
        acceleration=(
            np.zeros(3) if setpoint.position_only else enu_to_ned(setpoint.acceleration)
        ),
        yaw=0.0 if setpoint.yaw is None else yaw_enu_to_ned(setpoint.yaw),
        type_mask=mask,
    )


def position_target_fields(
    setpoint: SetpointNed, *, time_boot_ms: int, target_system: int, target_component: int
) -> dict[str, float | int]:
    """Keyword arguments of pymavlink's ``set_position_target_local_ned_send``."""
    return {
        "time_boot_ms": int(time_boot_ms) & 0xFFFFFFFF,
        "target_system": int(target_system),
        "target_component": int(target_component),
        "coordinate_frame": int(setpoint.frame),
        "type_mask": int(setpoint.type_mask),
        "x": float(setpoint.position[0]),
        "y": float(setpoint.position[1]),
        "z": float(setpoint.position[2]),
        "vx": float(setpoint.velocity[0]),
        "vy": float(setpoint.velocity[1]),
        "vz": float(setpoint.velocity[2]),
        "afx": float(setpoint.acceleration[0]),
        "afy": float(setpoint.acceleration[1]),
        "afz": float(setpoint.acceleration[2]),
        "yaw": float(setpoint.yaw),
        "yaw_rate": 0.0,
    }
