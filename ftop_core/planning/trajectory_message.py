"""A trajectory from the fields of an ftop_msgs/Trajectory message, whatever object holds them.

The message's layout (see ``msg_defs/msg/Trajectory.msg`` and ``TrajectorySegment.msg``) read
from any object with its attribute names: an rclpy message (:mod:`ftop_ros.conversions`) or a
message decoded from a flight record (:mod:`ftop_core.records`). No ROS import: the segment
type numbers are the message's constants, repeated here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .trajectory import (
    TRAJECTORY_FORMAT_VERSION,
    LineSegment,
    Segment,
    SplineSegment,
    Trajectory,
    TrajectoryFormatError,
)
from .transition import PrefixedTrajectory

__all__ = ["SEGMENT_TYPE_BSPLINE", "SEGMENT_TYPE_LINE", "segment_dict", "trajectory_from_fields"]

#: ftop_msgs/TrajectorySegment.TYPE_LINE and TYPE_BSPLINE.
SEGMENT_TYPE_LINE = 0
SEGMENT_TYPE_BSPLINE = 1


def _xyz(value: Any) -> list[float]:
    return [float(value.x), float(value.y), float(value.z)]


def segment_dict(message: Any) -> dict:
    """The ftop trajectory-format dict of one TrajectorySegment's fields."""
    if message.type == SEGMENT_TYPE_LINE:
        return {
            "type": LineSegment.kind,
            "start_time": message.start_time,
            "duration": message.duration,
            "start": _xyz(message.start),
            "velocity": _xyz(message.velocity),
        }
    if message.type == SEGMENT_TYPE_BSPLINE:
        data = {
            "type": SplineSegment.kind,
            "start_time": message.start_time,
            "duration": message.duration,
            "knot_spacing": message.knot_spacing,
            "control_points": [_xyz(point) for point in message.control_points],
        }
        if message.poi_id:
            data["poi_id"] = message.poi_id
        return data
    raise TrajectoryFormatError(f"trajectory segment: unknown type {message.type}")


def part_from_fields(messages: Sequence[Any], duration: float, what: str) -> Trajectory:
    """Validated contiguous segments (as a Trajectory over [0, duration))."""
    data = {
        "version": TRAJECTORY_FORMAT_VERSION,
        "period": float(duration),
        "segments": [segment_dict(message) for message in messages],
    }
    try:
        return Trajectory.from_dict(data)
    except (TrajectoryFormatError, ValueError) as error:
        raise TrajectoryFormatError(f"{what}: {error}") from error


def trajectory_from_fields(message: Any) -> PrefixedTrajectory:
    """The trajectory of a Trajectory message's fields; TrajectoryFormatError if malformed.

    Dwell windows of the loop are rebuilt from the B-spline segments that name a POI.
    """
    loop = part_from_fields(message.segments, message.period, "trajectory loop")
    dwell = {
        s.poi_id: (s.start_time, s.start_time + s.duration)
        for s in loop.segments
        if isinstance(s, SplineSegment) and s.poi_id
    }
    loop = Trajectory(period=loop.period, segments=loop.segments, dwell=dwell)
    transition: tuple[Segment, ...] = ()
    if message.transition:
        prefix = part_from_fields(
            message.transition, message.transition_duration, "trajectory transition"
        )
        transition = prefix.segments
    elif message.transition_duration != 0.0:
        raise TrajectoryFormatError("trajectory: transition_duration > 0 without segments")
    return PrefixedTrajectory(loop=loop, transition=transition)
