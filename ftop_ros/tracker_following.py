"""What planner_node learns from the tracker's ``state``: transition sources, refusals (no rclpy).

The tracker's ``state`` (ftop_msgs/TrackerState) is the truth about what the vehicle flies. A
replanned trajectory may start with a transition only from a trajectory that the vehicle is
flying; otherwise it has no transition and the tracker joins it by its own feasible approach
from the vehicle's measured state (:func:`transition_source`). When the tracker refuses the
published trajectory for the autopilot's limits, the planner replans once within the limits the
refusal names (:func:`refusal_limits`), and never again for the trajectory of that replan.

Without any tracker state (a planner alone), every published trajectory counts as flown, as
before this module existed.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

from ftop_core.planning.vehicle_limits import VehicleLimitValues

__all__ = [
    "ActiveTrajectory",
    "TrackerView",
    "TransitionSource",
    "combined_limits",
    "refusal_limits",
    "transition_source",
]


@dataclass(frozen=True)
class TrackerView:
    """The fields of a TrackerState the planner uses, and when it arrived.

    Attributes:
        phase: TrackerState.phase_name (``tracking``, ``joining``, ``holding``, ``refused``...).
        trajectory_id: the trajectory being tracked (0 unless tracking).
        refused_trajectory_id: the trajectory refused last (0: none since the last accepted).
        refused: (quantity, trajectory value, limit) per refused limit (SI; limit 0: unknown).
        message: the tracker's message.
        received: when it arrived, s (a monotonic clock of the caller's).
    """

    phase: str
    trajectory_id: int
    refused_trajectory_id: int
    refused: tuple[tuple[str, float, float], ...]
    message: str
    received: float


@dataclass(frozen=True)
class ActiveTrajectory:
    """The planner's published trajectory, as far as transitions are concerned.

    Attributes:
        trajectory_id: its id. from_id: the trajectory its transition leaves (0: none).
    """

    trajectory_id: int
    from_id: int


@dataclass(frozen=True)
class TransitionSource:
    """Where a new trajectory's transition starts: ``from_id`` (0: no transition), and why."""

    from_id: int
    text: str


def transition_source(
    active: ActiveTrajectory | None,
    tracker: TrackerView | None,
    now: float,
    state_timeout: float,
) -> TransitionSource:
    """The trajectory a replanned one may start its transition from (``from_id`` 0: none).

    - no published trajectory: none (a first trajectory starts when it is published);
    - no tracker state ever received: the published one (a planner alone);
    - a fresh state (at most ``state_timeout`` s old) that tracks the published trajectory, or
      tracks the one the published trajectory's transition leaves (it is scheduled next, and
      was not refused): the published one;
    - otherwise (refused, never joined, holding, pilot, link lost, waiting, a state too old):
      none; the tracker joins the new trajectory by its own approach.
    """
    if active is None:
        return TransitionSource(0, "none: first trajectory")
    published = active.trajectory_id
    if tracker is None:
        return TransitionSource(published, f"trajectory {published} (published; no tracker "
                                "state)")
    if tracker.refused_trajectory_id == published:
        return TransitionSource(0, f"none: trajectory {published} was refused by the tracker")
    age = now - tracker.received
    if age > state_timeout:
        return TransitionSource(0, f"none: the tracker's state is {age:.1f} s old (more than "
                                f"{state_timeout:g} s): trajectory {published} is not known to "
                                "be flown")
    if tracker.phase == "tracking":
        if tracker.trajectory_id == published:
            return TransitionSource(published, f"trajectory {published} (tracked)")
        if active.from_id and tracker.trajectory_id == active.from_id:
            return TransitionSource(published, f"trajectory {published} (scheduled after the "
                                    f"tracked trajectory {active.from_id})")
        flown = f"the tracker tracks trajectory {tracker.trajectory_id}"
    else:
        flown = f"tracker phase {tracker.phase}"
    return TransitionSource(0, f"none: trajectory {published} is not being flown ({flown})")


def refusal_limits(refused: Sequence[tuple[str, float, float]],
                   autopilot: str = "") -> VehicleLimitValues | str:
    """The limits a refusal names, as vehicle limits; or why none can be planned within.

    ``speed`` caps v_max, ``acceleration`` and ``lean`` cap a_max (the lean limit is already
    g tan(angle), m/s^2), ``jerk`` caps j_max. A refused limit of 0 is one the tracker could
    not read: nothing can be planned within it (a string says so).
    """
    v_max = a_max = j_max = None
    unknown = []
    for quantity, _, limit in refused:
        if not limit > 0:
            unknown.append(quantity)
            continue
        if quantity == "speed":
            v_max = limit if v_max is None else min(v_max, limit)
        elif quantity in ("acceleration", "lean"):
            a_max = limit if a_max is None else min(a_max, limit)
        elif quantity == "jerk":
            j_max = limit if j_max is None else min(j_max, limit)
    if unknown:
        return (f"the tracker could not read the autopilot's {', '.join(unknown)} limit: no "
                "plan can be checked against it (tracker_node's limits_check warn flies it)")
    if v_max is None and a_max is None and j_max is None:
        return "the refusal names no limit"
    return VehicleLimitValues(autopilot=autopilot or "tracker", v_max=v_max, a_max=a_max,
                              j_max=j_max)


def combined_limits(first: VehicleLimitValues | None,
                    second: VehicleLimitValues | None) -> VehicleLimitValues | None:
    """Both sets of limits at once: per field the smaller known value (None: neither known)."""
    if first is None or second is None:
        return first if second is None else second

    def smaller(a: float | None, b: float | None) -> float | None:
        return b if a is None else a if b is None else min(a, b)

    return VehicleLimitValues(
        autopilot=first.autopilot or second.autopilot,
        v_max=smaller(first.v_max, second.v_max),
        a_max=smaller(first.a_max, second.a_max),
        lean_angle_max=smaller(first.lean_angle_max, second.lean_angle_max),
        j_max=smaller(first.j_max, second.j_max),
        sources={**second.sources, **first.sources},
    )
