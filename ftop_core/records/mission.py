"""The mission report from a flight record alone (a rosbag2 directory, ftop's or ros2 bag's).

:func:`mission_record` reads the mission's topics (:mod:`ftop_core.records.topics`) of one
vehicle namespace and turns them into the plain arrays of
:class:`ftop_core.evaluation.mission.MissionRecord`; :func:`report_from_record` computes
:func:`ftop_core.evaluation.mission.mission_report` on it. ``ftop report PATH`` and the demo's
own report are this one function, so the two cannot differ.

What is read (names relative to the namespace):

- ``trajectory``: each trajectory once (its first message), by id; the POI regions it was
  planned for from its ``poi_positions`` / ``poi_radii``, else from the ``pois`` messages;
- ``pose``, ``setpoint``: positions (m, ENU) at their header stamps;
- ``state``: the tracker's phases (when it was tracking) at their header stamps;
- ``estimates``: per POI mean, variance and prior variance at each sample instant;
- ``field_truth`` (optional): the synthetic field's true values, for the NEES.

Times are the messages' header stamps (the nodes' clocks, so sim time works), in seconds since
the earliest stamp of the state, pose, setpoint and estimates messages; the mission ends at the
latest of them. A missing topic the report needs, or a trajectory whose POI regions are
nowhere in the record, raises :class:`ftop_core.records.bag.RecordError` naming it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..evaluation.mission import (
    FlownPlan,
    MissionCriteria,
    MissionRecord,
    MissionReport,
    PoiDisc,
    mission_report,
)
from ..planning.trajectory import TrajectoryFormatError
from ..planning.trajectory_message import trajectory_from_fields
from .bag import RecordError, read_messages, record_topics
from .topics import topic_by_name

__all__ = [
    "mission_namespace",
    "mission_record",
    "report_from_record",
    "stamp_ns",
    "tracked_loops",
    "tracking_intervals",
    "trajectory_timing",
]

_NS = 1_000_000_000

#: Topics the report reads: name -> (needed, what for).
_READ = {
    "trajectory": (True, "the trajectories flown"),
    "state": (True, "when the tracker was tracking"),
    "pose": (True, "the flown positions"),
    "estimates": (True, "the variances against the bounds"),
    "setpoint": (False, "the setpoint steps at a replan"),
    "field_truth": (False, "the NEES"),
    "pois": (False, "POI regions"),
}


def stamp_ns(header: Any) -> int:
    """Integer nanoseconds of a std_msgs/Header's stamp."""
    return int(header.stamp.sec) * _NS + int(header.stamp.nanosec)


def trajectory_timing(message: Any) -> tuple[int, float, float]:
    """(start ns, transition duration s, period s) of a Trajectory message."""
    start = int(message.start_stamp.sec) * _NS + int(message.start_stamp.nanosec)
    return start, float(message.transition_duration), float(message.period)


def tracking_intervals(phases: Sequence[tuple[int, str]], end_ns: int) -> list[tuple[int, int]]:
    """(start, end) ns of the runs of phase ``tracking`` in ``(stamp, phase name)`` changes."""
    intervals = []
    for (stamp, name), following in zip(phases, [*phases[1:], (end_ns, "")], strict=False):
        if name == "tracking":
            intervals.append((stamp, following[0]))
    return intervals


def tracked_loops(trajectories: Mapping[int, Any], phases: Sequence[tuple[int, str]],
                  now_ns: int) -> dict[int, int]:
    """Trajectory id -> number of whole loops flown while tracking up to ``now_ns``.

    As the report counts them: from the first tracked instant on the trajectory's loop until
    the next trajectory starts (the demo asks this while flying, to know when to replan/stop).
    """
    intervals = tracking_intervals(phases, now_ns)
    ids = sorted(trajectories)
    out = {}
    for number, trajectory_id in enumerate(ids):
        start, transition, period = trajectory_timing(trajectories[trajectory_id])
        end = (trajectory_timing(trajectories[ids[number + 1]])[0]
               if number + 1 < len(ids) else now_ns)
        loop_start = start + int(transition * _NS)
        total = 0.0
        for a, b in intervals:  # the first tracking interval on this loop, as the report
            a, b = max(a, loop_start), min(b, end)
            if b > a:
                total = (b - a) / _NS
                break
        out[trajectory_id] = int(total // period) if period > 0 else 0
    return out


def mission_namespace(path: str | Path, namespace: str | None = None) -> str:
    """The namespace (``/`` or ``/uav1/``) of the record's mission topics.

    ``namespace`` given: checked to hold a trajectory topic. Otherwise the one namespace with
    an ftop_msgs/msg/Trajectory topic; RecordError when there is none or several.
    """
    topics = record_topics(path)
    trajectory_type = topic_by_name("trajectory").type
    found = sorted(name[: -len("trajectory")] for name, info in topics.items()
                   if name.endswith("/trajectory") and info.type == trajectory_type)
    if namespace is not None:
        wanted = "/" + namespace.strip("/") + "/" if namespace.strip("/") else "/"
        if wanted not in found:
            raise RecordError(f"{path}: no {trajectory_type} topic {wanted}trajectory; "
                              f"mission namespaces in the record: {', '.join(found) or 'none'}")
        return wanted
    if not found:
        listed = ", ".join(f"{n} ({i.type})" for n, i in sorted(topics.items())) or "none"
        raise RecordError(f"{path}: no {trajectory_type} topic: not the record of an ftop "
                          f"mission (its topics: {listed})")
    if len(found) > 1:
        raise RecordError(f"{path}: several missions ({', '.join(found)}): choose one namespace")
    return found[0]


def _discs(path: Path, message: Any, pois: Sequence[Any]) -> tuple[PoiDisc, ...]:
    """The POI regions a trajectory was planned for (its own fields, else `pois`)."""
    ids = list(message.poi_ids)
    positions, radii = list(message.poi_positions), list(message.poi_radii)
    if len(positions) == len(ids) and len(radii) == len(ids) and ids:
        return tuple(PoiDisc(i, (float(p.x), float(p.y)), float(r))
                     for i, p, r in zip(ids, positions, radii, strict=True))
    known: dict[str, PoiDisc] = {}
    for array in pois:  # later arrays win: the POI set in force last
        for poi in array.pois:
            known[poi.id] = PoiDisc(poi.id, (float(poi.position.x), float(poi.position.y)),
                                    float(poi.radius))
    missing = [i for i in ids if i not in known]
    if missing:
        raise RecordError(f"{path}: trajectory {message.trajectory_id}: no region of POI "
                          f"{', '.join(missing)} (the trajectory carries no poi_positions and "
                          "no `pois` message names it)")
    return tuple(known[i] for i in ids)


def mission_record(path: str | Path, namespace: str | None = None) -> MissionRecord:
    """The :class:`MissionRecord` of a record (see the module docstring)."""
    path = Path(path)
    prefix = mission_namespace(path, namespace)
    wanted = {prefix + name: topic_by_name(name).type for name in _READ}
    messages = read_messages(path, wanted)
    by_name = {name: [m for _, m in messages[prefix + name]] for name in _READ}
    for name, (needed, purpose) in _READ.items():
        if needed and not by_name[name]:
            raise RecordError(f"{path}: no messages on {prefix}{name} ({purpose}): the record "
                              "does not hold the mission")

    trajectories: dict[int, Any] = {}
    for message in by_name["trajectory"]:
        trajectories.setdefault(int(message.trajectory_id), message)
    phases: list[tuple[int, str]] = []
    for message in sorted(by_name["state"], key=lambda m: stamp_ns(m.header)):
        if not phases or phases[-1][1] != message.phase_name:
            phases.append((stamp_ns(message.header), str(message.phase_name)))

    def positions(name: str) -> np.ndarray:
        rows = [(stamp_ns(m.header), m.pose.position.x, m.pose.position.y, m.pose.position.z)
                for m in by_name[name]]
        return np.array(sorted(rows), dtype=float).reshape(-1, 4)

    pose, setpoint = positions("pose"), positions("setpoint")
    estimates = sorted(((stamp_ns(m.header),
                         {e.id: (float(e.mean), float(e.variance), float(e.prior_variance))
                          for e in m.estimates}) for m in by_name["estimates"]),
                       key=lambda item: item[0])
    truth_at = {stamp_ns(m.header): dict(zip(m.poi_ids, (float(v) for v in m.values),
                                             strict=True))
                for m in by_name["field_truth"]}
    stamps = [s for s, _ in phases] + [s for s, _ in estimates]
    stamps += [int(pose[:, 0].min()), int(pose[:, 0].max())]
    if setpoint.size:
        stamps += [int(setpoint[:, 0].min()), int(setpoint[:, 0].max())]
    stamps += [stamp_ns(m.header) for m in by_name["state"]]
    origin_ns, end_ns = min(stamps), max(stamps)

    def seconds(stamp: int) -> float:
        return (stamp - origin_ns) / _NS

    plans = []
    for trajectory_id in sorted(trajectories):
        message = trajectories[trajectory_id]
        start, _, _ = trajectory_timing(message)
        try:
            trajectory = trajectory_from_fields(message)
        except TrajectoryFormatError as error:
            raise RecordError(f"{path}: trajectory {trajectory_id}: {error}") from None
        plans.append(FlownPlan(
            trajectory_id, seconds(start), trajectory, _discs(path, message, by_name["pois"]),
            {i: float(p) for i, p in zip(message.poi_ids, message.peak_variance, strict=True)},
            float(message.v_max),
        ))
    ids = sorted({i for _, values in estimates for i in values})
    series = {name: {i: np.full(len(estimates), np.nan) for i in ids}
              for name in ("mean", "variance", "prior")}
    truth = {i: np.full(len(estimates), np.nan) for i in ids} if truth_at else {}
    for k, (stamp, values) in enumerate(estimates):
        for poi_id, (mean, variance, prior) in values.items():
            series["mean"][poi_id][k] = mean
            series["variance"][poi_id][k] = variance
            series["prior"][poi_id][k] = prior
        for poi_id, value in truth_at.get(stamp, {}).items():
            if poi_id in truth:
                truth[poi_id][k] = value
    return MissionRecord(
        plans=plans,
        pose_time=(pose[:, 0] - origin_ns) / _NS, pose_position=pose[:, 1:],
        setpoint_time=(setpoint[:, 0] - origin_ns) / _NS, setpoint_position=setpoint[:, 1:],
        tracking=[(seconds(a), seconds(b)) for a, b in tracking_intervals(phases, end_ns)],
        sample_time=np.array([seconds(s) for s, _ in estimates]),
        variance=series["variance"], prior_variance=series["prior"], mean=series["mean"],
        truth=truth, end=seconds(end_ns),
    )


def report_from_record(
    path: str | Path, criteria: MissionCriteria | None = None, namespace: str | None = None
) -> tuple[MissionRecord, MissionReport]:
    """The record's :class:`MissionRecord` and its :func:`mission_report`."""
    record = mission_record(path, namespace)
    return record, mission_report(record, criteria)
