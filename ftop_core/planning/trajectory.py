"""Periodic, piecewise trajectories: uniform cubic B-splines in regions, straight lines between.

A :class:`Trajectory` covers one loop ``[0, period)`` with contiguous segments and repeats with
that period (Eq. 19). Positions are metres in the ENU frame of the problem, time in seconds
from the loop start. Two segment kinds (Eq. 22):

- :class:`LineSegment`: ``p(t) = start + velocity (t - t0)``; acceleration and jerk zero.
- :class:`SplineSegment`: a uniform cubic B-spline (:mod:`ftop_core.planning.bspline`) with
  ``knot_spacing`` seconds between knots and ``M + 3`` control points for ``M`` intervals;
  ``duration = M * knot_spacing``.

Baselines produce line segments only, with velocity jumps between them. The dictionary form
(:meth:`Trajectory.to_dict`) is JSON-friendly and exact (floats are kept as floats).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import bspline

__all__ = [
    "LineSegment",
    "SplineSegment",
    "Trajectory",
    "TrajectorySample",
    "TrajectoryFormatError",
    "TRAJECTORY_FORMAT_VERSION",
]

TRAJECTORY_FORMAT_VERSION = 1
_CONTIGUITY_TOLERANCE = 1e-9


class TrajectoryFormatError(ValueError):
    """A trajectory dictionary that is malformed or from an unsupported version."""


@dataclass(frozen=True)
class LineSegment:
    """Straight flight at constant velocity, from ``start_time`` for ``duration`` seconds."""

    start_time: float
    duration: float
    start: np.ndarray  # (3,) m
    velocity: np.ndarray  # (3,) m/s

    kind = "line"

    def evaluate(self, local_time: np.ndarray, derivative: int) -> np.ndarray:
        """Derivative ``derivative`` (0-3) at times measured from the segment start, (n, 3)."""
        t = np.asarray(local_time, dtype=float)[:, None]
        if derivative == 0:
            return self.start[None, :] + self.velocity[None, :] * t
        if derivative == 1:
            return np.repeat(self.velocity[None, :], t.shape[0], axis=0)
        return np.zeros((t.shape[0], 3))

    def pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """(start times (1,), power-basis coefficients (1, 4, 3)) in local time from the start."""
        coefficients = np.zeros((1, 4, 3))
        coefficients[0, 0], coefficients[0, 1] = self.start, self.velocity
        return np.array([self.start_time]), coefficients

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        return {
            "type": self.kind,
            "start_time": float(self.start_time),
            "duration": float(self.duration),
            "start": [float(x) for x in self.start],
            "velocity": [float(x) for x in self.velocity],
        }


@dataclass(frozen=True)
class SplineSegment:
    """Uniform cubic B-spline from ``start_time``; ``duration = M * knot_spacing``."""

    start_time: float
    duration: float
    knot_spacing: float
    control_points: np.ndarray  # (M + 3, 3) m
    poi_id: str | None = None  # the region this spline dwells in, if any

    kind = "bspline"

    def evaluate(self, local_time: np.ndarray, derivative: int) -> np.ndarray:
        """Derivative ``derivative`` (0-3) at times measured from the segment start, (n, 3)."""
        end = (self.control_points.shape[0] - 3) * self.knot_spacing
        t = np.clip(np.asarray(local_time, dtype=float), 0.0, end)
        return bspline.evaluate(self.control_points, self.knot_spacing, t, derivative)

    def pieces(self) -> tuple[np.ndarray, np.ndarray]:
        """(start times (M,), power-basis coefficients (M, 4, 3)) of each knot interval.

        On interval j, ``p(s) = sum_k coefficients[j, k] s^k`` with ``s`` the time since the
        interval start: the uniform cubic basis ``[1, u, u^2, u^3] @ BASIS_MATRIX`` with
        ``u = s / knot_spacing``.
        """
        points = self.control_points
        intervals = points.shape[0] - 3
        windows = np.stack([points[j : j + intervals] for j in range(4)], axis=1)  # (M, 4, 3)
        in_u = np.einsum("kj,mjd->mkd", bspline.BASIS_MATRIX, windows)
        scale = self.knot_spacing ** -np.arange(4.0)
        starts = self.start_time + self.knot_spacing * np.arange(intervals)
        return starts, in_u * scale[None, :, None]

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly form."""
        data: dict[str, Any] = {
            "type": self.kind,
            "start_time": float(self.start_time),
            "duration": float(self.duration),
            "knot_spacing": float(self.knot_spacing),
            "control_points": [[float(x) for x in row] for row in self.control_points],
        }
        if self.poi_id is not None:
            data["poi_id"] = self.poi_id
        return data


Segment = LineSegment | SplineSegment


@dataclass(frozen=True)
class TrajectorySample:
    """Samples at times ``t`` (n,): position, velocity, acceleration, jerk, each (n, 3), ENU."""

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


@dataclass(frozen=True)
class Trajectory:
    """A periodic trajectory made of contiguous segments covering ``[0, period)``.

    Attributes:
        period: loop period T, s.
        segments: contiguous segments, the first starting at 0, the last ending at ``period``.
        dwell: POI id -> (t_in, t_out), the planned window inside the POI's region, s.
    """

    period: float
    segments: tuple[Segment, ...]
    dwell: Mapping[str, tuple[float, float]] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.period) and self.period > 0):
            raise ValueError(f"trajectory period must be finite and > 0 s, got {self.period}")
        if not self.segments:
            raise ValueError("a trajectory needs at least one segment")
        clock = 0.0
        for index, segment in enumerate(self.segments):
            if abs(segment.start_time - clock) > _CONTIGUITY_TOLERANCE * max(1.0, self.period):
                raise ValueError(
                    f"segment {index} starts at {segment.start_time} s, expected {clock} s"
                )
            if not (math.isfinite(segment.duration) and segment.duration >= 0):
                raise ValueError(f"segment {index} has a bad duration {segment.duration}")
            clock = segment.start_time + segment.duration
        if abs(clock - self.period) > _CONTIGUITY_TOLERANCE * max(1.0, self.period):
            raise ValueError(f"segments end at {clock} s but the period is {self.period} s")
        object.__setattr__(
            self, "_starts", np.array([s.start_time for s in self.segments], dtype=float)
        )
        tables = [segment.pieces() for segment in self.segments if segment.duration > 0]
        object.__setattr__(self, "_piece_starts", np.concatenate([t[0] for t in tables]))
        object.__setattr__(self, "_piece_coefficients", np.concatenate([t[1] for t in tables]))

    def segment_index(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(segment index, time within segment) of each time (wrapped into the loop)."""
        phase = np.mod(np.asarray(t, dtype=float), self.period)
        index = np.searchsorted(self._starts, phase, side="right") - 1  # type: ignore[attr-defined]
        index = np.clip(index, 0, len(self.segments) - 1)
        return index, phase - self._starts[index]  # type: ignore[attr-defined]

    def _pieces_at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        times = np.atleast_1d(np.asarray(t, dtype=float))
        phase = np.mod(times, self.period)
        starts = self._piece_starts  # type: ignore[attr-defined]
        index = np.clip(np.searchsorted(starts, phase, side="right") - 1, 0, starts.size - 1)
        local = phase - starts[index]
        return times, local[:, None], self._piece_coefficients[index]  # type: ignore[attr-defined]

    def position(self, t: np.ndarray | float) -> np.ndarray:
        """Positions (n, 3) at times ``t`` (any real, periodic); cheaper than :meth:`sample`."""
        _, s, c = self._pieces_at(t)
        return c[:, 0] + s * (c[:, 1] + s * (c[:, 2] + s * c[:, 3]))

    def sample(self, t: np.ndarray | float) -> TrajectorySample:
        """Position, velocity, acceleration and jerk at times ``t`` (any real, periodic).

        Vectorised over ``t``: every segment is stored as power-basis cubic pieces (one per knot
        interval), so sampling is a search and a Horner evaluation, with no loop over segments.
        """
        times, s, c = self._pieces_at(t)
        position = c[:, 0] + s * (c[:, 1] + s * (c[:, 2] + s * c[:, 3]))
        velocity = c[:, 1] + s * (2.0 * c[:, 2] + 3.0 * s * c[:, 3])
        acceleration = 2.0 * c[:, 2] + 6.0 * s * c[:, 3]
        jerk = 6.0 * c[:, 3]
        return TrajectorySample(times, position, velocity, acceleration, jerk)

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dictionary (inverse: :meth:`from_dict`)."""
        return {
            "format": "ftop.trajectory",
            "version": TRAJECTORY_FORMAT_VERSION,
            "period": float(self.period),
            "segments": [segment.to_dict() for segment in self.segments],
            "dwell": {key: [float(a), float(b)] for key, (a, b) in self.dwell.items()},
        }

    @classmethod
    def from_dict(cls, data: Any) -> Trajectory:
        """Rebuild a trajectory; raises :class:`TrajectoryFormatError` on bad content."""
        try:
            if not isinstance(data, Mapping):
                raise TrajectoryFormatError("trajectory: expected a mapping")
            version = data.get("version")
            if version != TRAJECTORY_FORMAT_VERSION:
                raise TrajectoryFormatError(
                    f"trajectory: unsupported format version {version!r} "
                    f"(this ftop reads version {TRAJECTORY_FORMAT_VERSION})"
                )
            segments: list[Segment] = []
            for index, raw in enumerate(data["segments"]):
                segments.append(_segment_from_dict(raw, index))
            dwell = {str(k): (float(v[0]), float(v[1])) for k, v in data.get("dwell", {}).items()}
            return cls(period=float(data["period"]), segments=tuple(segments), dwell=dwell)
        except TrajectoryFormatError:
            raise
        except (KeyError, TypeError, ValueError, IndexError) as error:
            raise TrajectoryFormatError(f"trajectory: malformed ({error})") from error


def _vector3(raw: Sequence[float], what: str) -> np.ndarray:
    array = np.asarray(raw, dtype=float)
    if array.shape != (3,) or not np.all(np.isfinite(array)):
        raise TrajectoryFormatError(f"{what}: expected 3 finite numbers")
    return array


def _segment_from_dict(raw: Mapping[str, Any], index: int) -> Segment:
    kind = raw["type"]
    where = f"trajectory.segments[{index}]"
    if kind == LineSegment.kind:
        return LineSegment(
            start_time=float(raw["start_time"]),
            duration=float(raw["duration"]),
            start=_vector3(raw["start"], f"{where}.start"),
            velocity=_vector3(raw["velocity"], f"{where}.velocity"),
        )
    if kind == SplineSegment.kind:
        points = np.asarray(raw["control_points"], dtype=float)
        if points.ndim != 2 or points.shape[1] != 3 or points.shape[0] < 4:
            raise TrajectoryFormatError(f"{where}.control_points: expected (M + 3, 3), M >= 1")
        if not np.all(np.isfinite(points)):
            raise TrajectoryFormatError(f"{where}.control_points: not finite")
        spacing = float(raw["knot_spacing"])
        duration = float(raw["duration"])
        if not (spacing > 0) or abs((points.shape[0] - 3) * spacing - duration) > 1e-9 * max(
            1.0, duration
        ):
            raise TrajectoryFormatError(f"{where}: duration != M * knot_spacing")
        return SplineSegment(
            start_time=float(raw["start_time"]),
            duration=duration,
            knot_spacing=spacing,
            control_points=points,
            poi_id=raw.get("poi_id"),
        )
    raise TrajectoryFormatError(f"{where}.type: unknown segment type {kind!r}")
