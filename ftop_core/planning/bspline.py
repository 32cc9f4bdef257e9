"""Uniform cubic B-splines (order k = 4) with a fixed knot spacing.

Convention (paper Sec. 5.1, Eq. 24-27): control points ``c`` of shape ``(n, dim)`` with
``n >= 4`` and knot spacing ``dt`` [s].  The curve is defined for ``t`` in ``[0, (n-3) dt]``;
segment ``j`` (``t`` in ``[j dt, (j+1) dt]``) is a cubic that depends on ``c[j..j+3]`` only.  This
is the spline of ``scipy.interpolate.BSpline`` with the uniform knot vector
``t_k = (k - 3) dt``, ``k = 0..n+3``, restricted to its base interval.

Derivatives are again uniform B-splines of lower order whose control points are scaled finite
differences of ``c`` (Eq. 27, 35-40).  By the convex-hull property every derivative of the curve
lies in the convex hull of its derivative control points, and the curve of segment ``j`` lies in
the convex hull of that segment's four Bernstein (Bezier) points, which is tighter than the hull
of the four B-spline control points.

All lengths are in the units of ``c`` (metres in this project) and times in seconds.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

__all__ = [
    "BASIS_MATRIX",
    "BEZIER_MATRIX",
    "bezier_points",
    "boundary_state",
    "derivative_control_points",
    "domain_end",
    "evaluate",
]

#: Power-basis matrix of one uniform cubic segment:
#: p(u) = [1, u, u^2, u^3] @ BASIS_MATRIX @ c[j:j+4], local parameter u = t / dt - j in [0, 1].
BASIS_MATRIX = (
    np.array(
        [
            [1.0, 4.0, 1.0, 0.0],
            [-3.0, 0.0, 3.0, 0.0],
            [3.0, -6.0, 3.0, 0.0],
            [-1.0, 3.0, -3.0, 1.0],
        ]
    )
    / 6.0
)

#: Maps the four B-spline control points of a segment to its four Bernstein (Bezier) points.
BEZIER_MATRIX = (
    np.array(
        [
            [1.0, 4.0, 1.0, 0.0],
            [0.0, 4.0, 2.0, 0.0],
            [0.0, 2.0, 4.0, 0.0],
            [0.0, 1.0, 4.0, 1.0],
        ]
    )
    / 6.0
)


def _as_points(c: np.ndarray) -> tuple[np.ndarray, bool]:
    """Return ``c`` as a float array of shape (n, dim) and whether the input was 1-D."""
    arr = np.asarray(c, dtype=float)
    was_1d = arr.ndim == 1
    if was_1d:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise ValueError(f"control points must have shape (n, dim), got {arr.shape}")
    if arr.shape[0] < 4:
        raise ValueError(f"a cubic B-spline needs at least 4 control points, got {arr.shape[0]}")
    return arr, was_1d


def _check_dt(dt: float) -> float:
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0.0:
        raise ValueError(f"knot spacing dt must be positive and finite, got {dt}")
    return dt


def domain_end(c: np.ndarray, dt: float) -> float:
    """End of the curve's time domain, ``(n - 3) dt`` [s]."""
    arr, _ = _as_points(c)
    return (arr.shape[0] - 3) * _check_dt(dt)


def evaluate(c: np.ndarray, dt: float, t: np.ndarray | float, derivative: int = 0) -> np.ndarray:
    """Evaluate the curve or one of its derivatives at times ``t`` [s] (Eq. 24, 27).

    ``derivative`` 0..3 gives position, velocity [unit/s], acceleration [unit/s^2] and jerk
    [unit/s^3].  ``t`` may be a scalar or an array; values outside ``[0, (n-3) dt]`` by more than
    a round-off margin raise ``ValueError``, values within the margin are clipped.  The end point
    ``t = (n-3) dt`` belongs to the last segment (jerk is piecewise constant and taken from the
    segment on the right of a knot, except at the end).

    Returns an array of shape ``t.shape + (dim,)`` (or ``t.shape`` for 1-D ``c``).
    """
    if derivative not in (0, 1, 2, 3):
        raise ValueError(f"derivative must be 0, 1, 2 or 3, got {derivative}")
    pts, was_1d = _as_points(c)
    dt = _check_dt(dt)
    n_seg = pts.shape[0] - 3
    t_end = n_seg * dt
    t_arr = np.asarray(t, dtype=float)
    margin = 1e-9 * t_end + 1e-12
    if np.any(~np.isfinite(t_arr)) or np.any(t_arr < -margin) or np.any(t_arr > t_end + margin):
        raise ValueError(f"t must lie in [0, {t_end}] s")
    u_all = np.clip(t_arr, 0.0, t_end) / dt
    seg = np.minimum(np.floor(u_all).astype(int), n_seg - 1)
    u = (u_all - seg).ravel()
    seg = seg.ravel()

    # Power basis row and its derivatives with respect to u.
    ones, zeros = np.ones_like(u), np.zeros_like(u)
    rows = {
        0: np.stack([ones, u, u**2, u**3], axis=1),
        1: np.stack([zeros, ones, 2.0 * u, 3.0 * u**2], axis=1),
        2: np.stack([zeros, zeros, 2.0 * ones, 6.0 * u], axis=1),
        3: np.stack([zeros, zeros, zeros, 6.0 * ones], axis=1),
    }[derivative]
    weights = rows @ BASIS_MATRIX  # (k, 4): weights of c[j..j+3]
    windows = pts[seg[:, None] + np.arange(4)[None, :]]  # (k, 4, dim)
    out = np.einsum("kw,kwd->kd", weights, windows) / dt**derivative
    out = out.reshape(t_arr.shape + (pts.shape[1],))
    return out[..., 0] if was_1d else out


def derivative_control_points(c: np.ndarray, dt: float, order: int) -> np.ndarray:
    """Control points of the ``order``-th derivative spline (Eq. 27, 35-40).

    order 1: ``(c[j+1] - c[j]) / dt`` (n-1 points, quadratic spline) [unit/s];
    order 2: ``(c[j+2] - 2 c[j+1] + c[j]) / dt^2`` (n-2 points, linear spline) [unit/s^2];
    order 3: ``(c[j+3] - 3 c[j+2] + 3 c[j+1] - c[j]) / dt^3`` (n-3 points, one constant value
    per segment) [unit/s^3].  order 0 returns a copy of ``c``.
    """
    if order not in (0, 1, 2, 3):
        raise ValueError(f"order must be 0, 1, 2 or 3, got {order}")
    pts, was_1d = _as_points(c)
    dt = _check_dt(dt)
    out = np.diff(pts, n=order, axis=0) / dt**order
    return out[:, 0] if was_1d else out


def bezier_points(c: np.ndarray) -> np.ndarray:
    """Bernstein (Bezier) control points of every segment, shape ``(n-3, 4, dim)``.

    Segment ``j`` is the cubic Bezier curve with these four points; its first and last points
    are the curve values at ``t = j dt`` and ``(j+1) dt`` and consecutive segments share them.
    They do not depend on ``dt``.
    """
    pts, was_1d = _as_points(c)
    windows = pts[np.arange(pts.shape[0] - 3)[:, None] + np.arange(4)]  # (n-3, 4, dim)
    out = BEZIER_MATRIX @ windows  # (n-3, 4, dim): one 4x4 product per segment
    return out[..., 0] if was_1d else out


def boundary_state(
    c: np.ndarray, dt: float, end: Literal["start", "end"]
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity [unit/s] and acceleration [unit/s^2] at ``t = 0`` or ``t = (n-3) dt``.

    At the start they are ``(c0 + 4 c1 + c2)/6``, ``(c2 - c0)/(2 dt)`` and
    ``(c0 - 2 c1 + c2)/dt^2`` (and symmetrically with the last three points at the end).
    """
    pts, was_1d = _as_points(c)
    dt = _check_dt(dt)
    if end == "start":
        a, b, d = pts[0], pts[1], pts[2]
    elif end == "end":
        a, b, d = pts[-3], pts[-2], pts[-1]
    else:
        raise ValueError(f"end must be 'start' or 'end', got {end!r}")
    pos = (a + 4.0 * b + d) / 6.0
    vel = (d - a) / (2.0 * dt)
    acc = (a - 2.0 * b + d) / dt**2
    if was_1d:
        return pos[0], vel[0], acc[0]
    return pos, vel, acc
