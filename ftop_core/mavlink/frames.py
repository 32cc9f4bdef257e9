"""ENU <-> NED, the one conversion between ftop/ROS frames and MAVLink frames.

ftop and ROS use ENU (REP-103: x east, y north, z up; yaw counter-clockwise from east). MAVLink's
MAV_FRAME_LOCAL_NED is (x north, y east, z down; yaw clockwise from north). For vectors (position,
velocity, acceleration, jerk)::

    (north, east, down) = (y_enu, x_enu, -z_enu)        and back the same way (an involution)

and for headings ``yaw_ned = pi/2 - yaw_enu`` (wrapped to (-pi, pi]), ``yaw_rate_ned =
-yaw_rate_enu``. Every vector function accepts a single 3-vector or an (n, 3) array.

Attitudes: MAVLink's ATTITUDE gives roll, pitch, yaw (rad) of the body frame FRD (forward,
right, down) in NED; ROS uses the body frame FLU (forward, left, up, REP-103) in ENU. The
rotation is ``R_enu_flu = S R_ned_frd F`` with ``S`` the axis swap above and ``F =
diag(1, -1, -1)`` (FLU -> FRD), and body rates map as ``(p, q, r)_flu = (p, -q, -r)_frd``.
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
    "rotation_ned_frd",
    "attitude_ned_to_enu_quaternion",
    "body_rates_frd_to_flu",
    "quaternion_from_rotation",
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


_FLU_TO_FRD = np.diag([1.0, -1.0, -1.0])


def rotation_ned_frd(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Rotation matrix (3, 3) of the FRD body in NED from ZYX Euler angles (rad, MAVLink)."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def quaternion_from_rotation(rotation: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion ``(x, y, z, w)`` (w >= 0) of a proper rotation matrix."""
    m = np.asarray(rotation, dtype=float)
    trace = m[0, 0] + m[1, 1] + m[2, 2]
    if trace > 0.0:
        s = 2.0 * math.sqrt(1.0 + trace)
        w, x = 0.25 * s, (m[2, 1] - m[1, 2]) / s
        y, z = (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2])
        w, x = (m[2, 1] - m[1, 2]) / s, 0.25 * s
        y, z = (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s
    elif m[1, 1] > m[2, 2]:
        s = 2.0 * math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2])
        w, x = (m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s
        y, z = 0.25 * s, (m[1, 2] + m[2, 1]) / s
    else:
        s = 2.0 * math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1])
        w, x = (m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s
        y, z = (m[1, 2] + m[2, 1]) / s, 0.25 * s
    q = np.array([x, y, z, w])
    q /= np.linalg.norm(q)
    if q[3] < 0:
        q = -q
    return float(q[0]), float(q[1]), float(q[2]), float(q[3])


def attitude_ned_to_enu_quaternion(
    roll: float, pitch: float, yaw: float
) -> tuple[float, float, float, float]:
    """Orientation ``(x, y, z, w)`` of the FLU body in ENU from MAVLink roll, pitch, yaw (rad)."""
    rotation = _SWAP @ rotation_ned_frd(roll, pitch, yaw) @ _FLU_TO_FRD
    return quaternion_from_rotation(rotation)


def body_rates_frd_to_flu(rates: np.ndarray | tuple[float, float, float]) -> np.ndarray:
    """Body angular rates (rad/s) about FRD axes -> about FLU axes."""
    return np.asarray(rates, dtype=float) @ _FLU_TO_FRD
