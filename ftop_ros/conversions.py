"""Conversions between ftop_core types and ROS messages (pure functions, no node, no clock).

Times in these functions are integer nanoseconds of the ROS clock (what
``rclpy.time.Time.nanoseconds`` gives); messages carry them as ``builtin_interfaces/Time``.
Positions are metres in the frame named by the caller (ENU, ``map`` by default).

Round trips are exact: every number of the trajectory travels as float64, so a trajectory
rebuilt by :func:`trajectory_from_msg` samples bit-for-bit like the one that was sent.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from ftop_msgs.msg import KeepOutZone, PoiArray, PointOfInterest, TrajectorySegment, Zones
from ftop_msgs.msg import Trajectory as TrajectoryMsg
from geometry_msgs.msg import Point, PoseStamped, Vector3
from nav_msgs.msg import Path
from std_msgs.msg import ColorRGBA, Header
from visualization_msgs.msg import Marker, MarkerArray

from ftop_core.planning.planfile import Plan
from ftop_core.planning.problem import (
    Problem,
    ProblemError,
    Vehicle,
    problem_from_dict,
    zones_from_dict,
)
from ftop_core.planning.trajectory import (
    TRAJECTORY_FORMAT_VERSION,
    LineSegment,
    Segment,
    SplineSegment,
    Trajectory,
    TrajectoryFormatError,
)
from ftop_core.planning.trajectory_message import segment_dict, trajectory_from_fields
from ftop_core.planning.transition import PrefixedTrajectory
from ftop_core.planning.zones import Zones as ZoneSet

__all__ = [
    "markers_from_plan",
    "ns_to_time",
    "path_from_trajectory",
    "poi_array_from_problem",
    "problem_from_poi_array",
    "segment_from_msg",
    "segment_to_msg",
    "time_to_ns",
    "trajectory_from_msg",
    "trajectory_to_msg",
    "zone_markers",
    "zones_from_msg",
    "zones_to_msg",
]

_NS_PER_S = 1_000_000_000


def ns_to_time(nanoseconds: int) -> Time:
    """builtin_interfaces/Time of a non-negative time in integer nanoseconds."""
    nanoseconds = int(nanoseconds)
    if nanoseconds < 0:
        raise ValueError(f"a ROS time cannot be negative, got {nanoseconds} ns")
    return Time(sec=nanoseconds // _NS_PER_S, nanosec=nanoseconds % _NS_PER_S)


def time_to_ns(stamp: Time) -> int:
    """Integer nanoseconds of a builtin_interfaces/Time."""
    return int(stamp.sec) * _NS_PER_S + int(stamp.nanosec)


def _point(values: Sequence[float]) -> Point:
    return Point(x=float(values[0]), y=float(values[1]), z=float(values[2]))


def _xyz(value: Point | Vector3) -> list[float]:
    return [float(value.x), float(value.y), float(value.z)]


# ----------------------------------------------------------------------------------- trajectory


def segment_to_msg(segment: Segment) -> TrajectorySegment:
    """ftop_msgs/TrajectorySegment of a line or B-spline segment (exact)."""
    message = TrajectorySegment(
        start_time=float(segment.start_time), duration=float(segment.duration)
    )
    if isinstance(segment, LineSegment):
        message.type = TrajectorySegment.TYPE_LINE
        message.start = _point(segment.start)
        message.velocity = Vector3(
            x=float(segment.velocity[0]), y=float(segment.velocity[1]),
            z=float(segment.velocity[2]),
        )
    elif isinstance(segment, SplineSegment):
        message.type = TrajectorySegment.TYPE_BSPLINE
        message.knot_spacing = float(segment.knot_spacing)
        message.control_points = [_point(row) for row in segment.control_points]
        message.poi_id = segment.poi_id or ""
    else:  # pragma: no cover - Segment is a closed union
        raise TypeError(f"unknown segment type {type(segment).__name__}")
    return message


def _segment_dict(message: TrajectorySegment) -> dict:
    return segment_dict(message)


def segment_from_msg(message: TrajectorySegment) -> Segment:
    """Line or B-spline segment of a message; raises TrajectoryFormatError if malformed."""
    if not (math.isfinite(message.duration) and message.duration > 0):
        raise TrajectoryFormatError("trajectory segment: duration must be finite and > 0 s")
    single = {
        "version": TRAJECTORY_FORMAT_VERSION,
        "period": float(message.duration),
        "segments": [dict(_segment_dict(message), start_time=0.0)],
    }
    segment = Trajectory.from_dict(single).segments[0]
    return dataclasses.replace(segment, start_time=float(message.start_time))


def trajectory_to_msg(
    trajectory: PrefixedTrajectory,
    plan: Plan,
    *,
    trajectory_id: int,
    start_ns: int,
    stamp_ns: int,
    frame_id: str = "map",
    loop_origin: float = 0.0,
    problem: Problem | None = None,
) -> TrajectoryMsg:
    """ftop_msgs/Trajectory of a (prefixed) trajectory and the plan its loop comes from.

    Args:
        trajectory: transition prefix (possibly empty) and loop (the plan's
            ``flown_trajectory``, possibly rotated by a transition).
        plan: the optimiser's result (visit order, observations, bound, limits, sorties).
        trajectory_id: identifier of this trajectory.
        start_ns: ROS time (ns) of tau = 0, the start of the prefix (the switch time).
        stamp_ns: ROS time (ns) of publication.
        frame_id: frame of every position.
        loop_origin: time of the plan's periodic part at the published loop's time 0 (a
            transition's ``join_phase``; 0 without): places the turnaround of sorties.
        problem: the problem planned; its POIs' centres and radii fill ``poi_positions`` and
            ``poi_radii`` (in the order of ``plan.poi_ids``). None: left empty.
    """
    message = TrajectoryMsg()
    message.header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    message.trajectory_id = int(trajectory_id)
    message.start_stamp = ns_to_time(start_ns)
    message.transition_duration = float(trajectory.transition_duration)
    message.transition = [segment_to_msg(s) for s in trajectory.transition]
    message.period = float(trajectory.loop.period)
    message.segments = [segment_to_msg(s) for s in trajectory.loop.segments]
    message.visit_order = list(plan.order)
    message.poi_ids = list(plan.poi_ids)
    message.observations = [int(d) for d in plan.observations]
    message.peak_variance = [float(p) for p in plan.peak_variance]
    message.max_variance = float(plan.max_variance)
    if problem is not None:
        pois = {poi.id: poi for poi in problem.pois}
        message.poi_positions = [_point(pois[i].position) for i in plan.poi_ids]
        message.poi_radii = [float(pois[i].radius) for i in plan.poi_ids]
    message.v_max = float(plan.v_max)
    message.a_max = float(plan.a_max or 0.0)
    message.j_max = float(plan.j_max or 0.0)
    message.sampling_rate = float(plan.sampling_rate)
    sorties = plan.sorties
    if sorties is not None:
        message.has_mission = True
        message.peak_variance = [float(p) for p in sorties.peak_variance]
        message.max_variance = float(sorties.max_variance)
        message.continuous_max_variance = float(sorties.continuous_max_variance)
        message.base_position = _point(sorties.base)
        message.hover_position = _point(sorties.hover)
        message.turnaround_start = float(np.mod(sorties.turnaround_start - loop_origin,
                                                sorties.cycle_period))
        message.turnaround_duration = float(sorties.turnaround)
        message.sortie_time = float(sorties.sortie_time)
        message.endurance_s = float(sorties.endurance.endurance_s)
        message.reserve = float(sorties.endurance.reserve)
        message.loop_period = float(sorties.loop_period)
        message.loop_passes = int(sorties.passes)
    return message


def trajectory_from_msg(message: TrajectoryMsg) -> PrefixedTrajectory:
    """The trajectory of a message; raises TrajectoryFormatError if it is malformed.

    Dwell windows of the loop are rebuilt from the B-spline segments that name a POI
    (:func:`ftop_core.planning.trajectory_message.trajectory_from_fields`, which records use
    too).
    """
    return trajectory_from_fields(message)


# ------------------------------------------------------------------------------------- problem


def problem_from_poi_array(
    message: PoiArray, vehicle: Vehicle, sampling_rate: float, *, frame_id: str = "map"
) -> Problem:
    """Validated Problem of a PoiArray with the given vehicle and sampling rate.

    Validation is :func:`ftop_core.planning.problem.problem_from_dict`'s (finite numbers, positive
    radii and noise, unique ids, non-overlapping regions, at least two POIs). The array's frame
    must be ``frame_id`` (an empty frame_id is taken to mean it).

    Raises:
        ProblemError: naming the offending POI and field.
    """
    if message.header.frame_id not in ("", frame_id):
        raise ProblemError(
            f"pois: frame_id '{message.header.frame_id}' is not the planning frame '{frame_id}'"
        )
    vehicle_data = {"v_max": vehicle.v_max, "a_max": vehicle.a_max, "altitude": vehicle.altitude}
    if vehicle.j_max is not None:
        vehicle_data["j_max"] = vehicle.j_max
    return problem_from_dict(
        {
            "sampling": {"rate_hz": sampling_rate},
            "vehicle": vehicle_data,
            "pois": [
                {
                    "id": poi.id,
                    "position": _xyz(poi.position),
                    "radius": poi.radius,
                    "process_noise": poi.process_noise,
                    "measurement_noise": poi.measurement_noise,
                }
                for poi in message.pois
            ],
        }
    )


def poi_array_from_problem(
    problem: Problem, *, frame_id: str = "map", stamp_ns: int = 0
) -> PoiArray:
    """PoiArray of a problem's POIs (the vehicle and sampling sections do not travel)."""
    return PoiArray(
        header=Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id),
        pois=[
            PointOfInterest(
                id=poi.id,
                position=_point(poi.position),
                radius=float(poi.radius),
                process_noise=float(poi.process_noise),
                measurement_noise=float(poi.measurement_noise),
            )
            for poi in problem.pois
        ],
    )


# ------------------------------------------------------------------------------ visualisation


def path_from_trajectory(
    trajectory: PrefixedTrajectory,
    *,
    start_ns: int,
    stamp_ns: int,
    frame_id: str = "map",
    spacing: float = 0.5,
) -> Path:
    """nav_msgs/Path sampled every ``spacing`` s over the transition and one loop.

    Each pose is stamped with the ROS time at which the vehicle should be there (start + tau)
    and oriented along the horizontal velocity (yaw).
    """
    if not (math.isfinite(spacing) and spacing > 0):
        raise ValueError(f"path spacing must be > 0 s, got {spacing}")
    total = trajectory.transition_duration + trajectory.period
    count = max(2, int(math.ceil(total / spacing)) + 1)
    taus = np.linspace(0.0, total, count)
    sample = trajectory.sample(taus)
    header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    path = Path(header=header)
    poses = []
    for tau, position, velocity in zip(taus, sample.position, sample.velocity, strict=True):
        pose = PoseStamped()
        pose.header = Header(stamp=ns_to_time(start_ns + int(round(tau * 1e9))), frame_id=frame_id)
        pose.pose.position = _point(position)
        yaw = math.atan2(velocity[1], velocity[0]) if np.hypot(*velocity[:2]) > 1e-9 else 0.0
        pose.pose.orientation.z = math.sin(yaw / 2.0)
        pose.pose.orientation.w = math.cos(yaw / 2.0)
        poses.append(pose)
    path.poses = poses
    return path


def _colour(fraction: float) -> ColorRGBA:
    """Green (0) to red (1), opaque enough to see the path through the disc."""
    fraction = min(max(float(fraction), 0.0), 1.0) if math.isfinite(fraction) else 1.0
    return ColorRGBA(r=fraction, g=1.0 - fraction, b=0.0, a=0.6)


def markers_from_plan(
    problem: Problem, plan: Plan, *, stamp_ns: int, frame_id: str = "map"
) -> MarkerArray:
    """POI discs coloured by their predicted peak variance (green low, red = the worst bound).

    Namespaces: ``poi_regions`` (flat cylinders of the observation radius at the POI's height)
    and ``poi_labels`` (text: id, observations per loop d_i, peak variance); with zones also
    ``zones`` (:func:`zone_markers`). A DELETEALL marker
    comes first, so that POIs of an older plan disappear.
    """
    header = Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id)
    markers = [Marker(header=header, action=Marker.DELETEALL)]
    index = {poi_id: k for k, poi_id in enumerate(plan.poi_ids)}
    worst = float(plan.max_variance)
    for number, poi in enumerate(problem.pois):
        k = index.get(poi.id)
        peak = float(plan.peak_variance[k]) if k is not None else math.nan
        observations = int(plan.observations[k]) if k is not None else 0
        disc = Marker(header=header, ns="poi_regions", id=number, type=Marker.CYLINDER)
        disc.action = Marker.ADD
        disc.pose.position = _point(poi.position)
        disc.pose.orientation.w = 1.0
        disc.scale = Vector3(x=2.0 * poi.radius, y=2.0 * poi.radius, z=0.2)
        disc.color = _colour(peak / worst if worst > 0 else 0.0)
        label = Marker(header=header, ns="poi_labels", id=number, type=Marker.TEXT_VIEW_FACING)
        label.action = Marker.ADD
        label.pose.position = _point((poi.position[0], poi.position[1], poi.position[2] + 2.0))
        label.pose.orientation.w = 1.0
        label.scale.z = max(1.0, 0.3 * poi.radius)
        label.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
        label.text = f"{poi.id} d={observations} P={peak:.3g}"
        markers.extend([disc, label])
    if problem.zones is not None:
        markers.extend(zone_markers(problem.zones, header, problem.vehicle.altitude))
    return MarkerArray(markers=markers)


def zones_from_msg(message: Zones, *, frame_id: str = "map") -> ZoneSet | None:
    """The zones of an ftop_msgs/Zones (None: no fence and no keep-out zone).

    Structure only (numbers, ids, forms); the geometry is checked with the POIs
    (:func:`ftop_core.planning.problem.check_problem`). Raises ProblemError naming the field.
    """
    if message.header.frame_id not in ("", frame_id):
        raise ProblemError(
            f"zones: frame_id '{message.header.frame_id[:80]}' is not the planning frame "
            f"'{frame_id}'")
    data: dict = {}
    if message.fence:
        fence: dict = {"polygon": [[p.x, p.y] for p in message.fence]}
        for name in ("altitude_min", "altitude_max"):
            value = float(getattr(message, name))
            if not math.isnan(value):
                fence[name] = value
        data["fence"] = fence
    if message.keep_out:
        data["keep_out"] = [
            {"id": zone.id, "polygon": [[p.x, p.y] for p in zone.polygon]} if zone.polygon
            else {"id": zone.id, "center": [zone.center.x, zone.center.y],
                  "radius": zone.radius}
            for zone in message.keep_out]
    if data and not math.isnan(float(message.clearance_m)):
        data["clearance_m"] = float(message.clearance_m)
    return zones_from_dict(data)


def zones_to_msg(zones: ZoneSet | None, *, frame_id: str = "map", stamp_ns: int = 0) -> Zones:
    """ftop_msgs/Zones of zones (None: an empty message, which removes the zones)."""
    message = Zones(header=Header(stamp=ns_to_time(stamp_ns), frame_id=frame_id))
    message.altitude_min = message.altitude_max = message.clearance_m = math.nan
    if zones is None:
        return message
    if zones.fence is not None:
        message.fence = [Point(x=float(x), y=float(y)) for x, y in zones.fence.polygon]
        for name in ("altitude_min", "altitude_max"):
            value = getattr(zones.fence, name)
            setattr(message, name, math.nan if value is None else float(value))
    for zone in zones.keep_out:
        item = KeepOutZone(id=zone.id)
        if zone.polygon is not None:
            item.polygon = [Point(x=float(x), y=float(y)) for x, y in zone.polygon]
        else:
            assert zone.center is not None and zone.radius is not None
            item.center = Point(x=float(zone.center[0]), y=float(zone.center[1]))
            item.radius = float(zone.radius)
        message.keep_out.append(item)
    message.clearance_m = float(zones.clearance_m)
    return message


def zone_markers(zones: ZoneSet, header: Header, altitude: float) -> list[Marker]:
    """RViz markers of zones at the flight altitude (m): namespace ``zones``.

    The fence is a closed blue line strip, a polygon keep-out a closed red line strip, a
    circle keep-out a translucent red cylinder with, thin and orange, its circle grown by
    clearance_m (what the planner keeps off).
    """
    markers: list[Marker] = []
    number = 0

    def strip(points: Sequence[tuple[float, float]], colour: ColorRGBA, width: float) -> Marker:
        nonlocal number
        marker = Marker(header=header, ns="zones", id=number, type=Marker.LINE_STRIP)
        number += 1
        marker.action = Marker.ADD
        marker.pose.orientation.w = 1.0
        marker.scale.x = width
        marker.color = colour
        marker.points = [Point(x=float(x), y=float(y), z=float(altitude))
                         for x, y in [*points, points[0]]]
        return marker

    if zones.fence is not None:
        markers.append(strip(zones.fence.polygon, ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0), 0.5))
    for zone in zones.keep_out:
        if zone.polygon is not None:
            markers.append(strip(zone.polygon, ColorRGBA(r=1.0, g=0.1, b=0.1, a=1.0), 0.5))
            continue
        assert zone.center is not None and zone.radius is not None
        marker = Marker(header=header, ns="zones", id=number, type=Marker.CYLINDER)
        number += 1
        marker.action = Marker.ADD
        marker.pose.position = Point(x=float(zone.center[0]), y=float(zone.center[1]),
                                     z=float(altitude))
        marker.pose.orientation.w = 1.0
        marker.scale = Vector3(x=2.0 * zone.radius, y=2.0 * zone.radius, z=1.0)
        marker.color = ColorRGBA(r=1.0, g=0.1, b=0.1, a=0.6)
        markers.append(marker)
        reach = zone.radius + zones.clearance_m
        ring = [(zone.center[0] + reach * math.cos(a), zone.center[1] + reach * math.sin(a))
                for a in np.linspace(0.0, 2.0 * math.pi, 48, endpoint=False)]
        markers.append(strip(ring, ColorRGBA(r=1.0, g=0.6, b=0.0, a=0.8), 0.2))
    return markers
