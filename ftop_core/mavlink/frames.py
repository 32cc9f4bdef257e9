"""ENU <-> NED, the one conversion between ftop/ROS frames and MAVLink frames.

ftop and ROS use ENU (REP-103: x east, y north, z up; yaw counter-clockwise from east). MAVLink's
MAV_FRAME_LOCAL_NED is (x north, y east, z down; yaw clockwise from north). For vectors (position,
velocity, acceleration, jerk)::

    (north, east, down) = (y_enu, x_enu, -z_enu)        and back the same way (an involution)

and for headings ``yaw_ned = pi/2 - yaw_enu`` (wrapped to (-pi, pi]), ``yaw_rate_ned =
-yaw_rate_enu``. Every function accepts a single 3-vector or an (n, 3) array.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "enu_to_ned",
    "ned_to_enu",
    "yaw_enu_to_ned",
    "yaw_ned_to_enu",
    "yaw_rate_enu_to_ned",
    "yaw_rate_ned_to_enu",
    "wrap_angle",
]

_SWAP = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])


def enu_to_ned(vector: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """(..., 3) ENU vector(s) (m, m/s, m/s^2) -> the same in NED."""
    return np.asarray(vector, dtype=float) @ _SWAP.T


def ned_to_enu(vector: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """(..., 3) NED vector(s) -> the same in ENU (the map is its own inverse)."""
    return np.asarray(vector, dtype=float) @ _SWAP.T


def wrap_angle(angle: float) -> float:
    """Angle in radians wrapped to (-pi, pi]."""
    wrapped = math.remainder(float(angle), 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def yaw_enu_to_ned(yaw_enu: float) -> float:
    """Heading: radians counter-clockwise from east -> radians clockwise from north."""
    return wrap_angle(math.pi / 2.0 - float(yaw_enu))


def yaw_ned_to_enu(yaw_ned: float) -> float:
    """Heading: radians clockwise from north -> radians counter-clockwise from east."""
    return wrap_angle(math.pi / 2.0 - float(yaw_ned))


def yaw_rate_enu_to_ned(rate_enu: float) -> float:
    """Yaw rate, rad/s: counter-clockwise positive (ENU, about up) -> clockwise (NED, down)."""
    return -float(rate_enu)


def yaw_rate_ned_to_enu(rate_ned: float) -> float:
    """Yaw rate, rad/s: NED (about down) -> ENU (about up)."""
    return -float(rate_ned)
