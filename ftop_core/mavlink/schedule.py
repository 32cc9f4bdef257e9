"""Which trajectory is flown when: the planner's timing contract (ftop_msgs/Trajectory.msg).

With ``tau = now - start_time`` on the tracker's clock: a trajectory is not active before its
start (``tau < 0``: the previous one is still flown), its transition is flown for ``0 <= tau <
transition_duration`` and its loop at ``(tau - transition_duration) mod period`` afterwards
(:meth:`ftop_core.planning.transition.PrefixedTrajectory.sample`). A replanned trajectory
starts from the previous one's state at its start, so switching exactly then is continuous.

:class:`Schedule` keeps the trajectories in the order they arrived; at time ``t`` the flown one
is the most recent arrival whose start has come. Arrival order, not the trajectory id, decides,
because a restarted planner numbers its trajectories from 1 again.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from ..planning.region import Limits
from ..planning.transition import PrefixedTrajectory, State
from .limits import TrajectoryUsage, trajectory_usage

__all__ = ["Mission", "ScheduledTrajectory", "Schedule"]


@dataclass(frozen=True)
class Mission:
    """The mission block of a trajectory (Trajectory.msg; ENU m, s).

    Attributes:
        base: the landing point. hover: the point above it where sorties begin and end.
        turnaround_start: loop time of the window's start (mod the cycle period).
        turnaround_duration: the window's length.
        sortie_time: flight time of one sortie (hover point to hover point).
        endurance_s, reserve: the battery the mission was planned for.
    """

    base: np.ndarray
    hover: np.ndarray
    turnaround_start: float
    turnaround_duration: float
    sortie_time: float
    endurance_s: float
    reserve: float


@dataclass(frozen=True)
class ScheduledTrajectory:
    """A trajectory and its time origin (``start_time``, s on the tracker's clock).

    Attributes:
        trajectory_id: the planner's id (Trajectory.msg).
        start_time: tau = 0, s.
        trajectory: the transition prefix and the loop (ENU).
        declared: the limits it was planned with (None: not given).
        usage: what it really reaches (horizontal maxima).
        received_time: when the tracker got it, s (same clock).
        sequence: arrival number (set by :meth:`Schedule.with_trajectory`).
        mission: its sorties' turnaround (None: a trajectory without sorties).
    """

    trajectory_id: int
    start_time: float
    trajectory: PrefixedTrajectory
    declared: Limits | None = None
    usage: TrajectoryUsage | None = None
    received_time: float = 0.0
    sequence: int = 0
    mission: Mission | None = None

    @classmethod
    def create(
        cls,
        trajectory_id: int,
        start_time: float,
        trajectory: PrefixedTrajectory,
        *,
        declared: Limits | None = None,
        received_time: float = 0.0,
        mission: Mission | None = None,
    ) -> ScheduledTrajectory:
        """With ``usage`` computed from the trajectory."""
        usage = trajectory_usage(
            trajectory,
            declared_v_max=None if declared is None else declared.v_max,
            declared_a_max=None if declared is None else declared.a_max,
            declared_j_max=None if declared is None else declared.j_max,
        )
        return cls(int(trajectory_id), float(start_time), trajectory, declared, usage,
                   float(received_time), mission=mission)

    def state(self, t: float) -> State:
        """Position, velocity, acceleration at time ``t`` (timing contract; ENU)."""
        return State.from_sample(self.trajectory.sample(t - self.start_time))

    @property
    def period(self) -> float:
        """Loop period, s."""
        return self.trajectory.period


@dataclass(frozen=True)
class Schedule:
    """Trajectories in arrival order (immutable; every change returns a new schedule)."""

    entries: tuple[ScheduledTrajectory, ...] = ()
    arrivals: int = 0

    def with_trajectory(self, entry: ScheduledTrajectory) -> Schedule:
        """Add a newly arrived trajectory (numbered after every earlier one)."""
        numbered = replace(entry, sequence=self.arrivals + 1)
        return Schedule(self.entries + (numbered,), self.arrivals + 1)

    def cleared(self) -> Schedule:
        """No trajectory (arrival numbering continues)."""
        return Schedule((), self.arrivals)

    def active(self, t: float) -> ScheduledTrajectory | None:
        """The trajectory flown at ``t``: the latest arrival that has started."""
        for entry in reversed(self.entries):
            if entry.start_time <= t:
                return entry
        return None

    def latest(self) -> ScheduledTrajectory | None:
        """The most recent arrival (started or not)."""
        return self.entries[-1] if self.entries else None

    def state(self, t: float) -> State | None:
        """The state flown at ``t`` (None before any trajectory has started)."""
        entry = self.active(t)
        return None if entry is None else entry.state(t)

    def pruned(self, t: float) -> Schedule:
        """Without the trajectories that can no longer become active after ``t``."""
        entry = self.active(t)
        if entry is None:
            return self
        kept = tuple(e for e in self.entries if e.sequence >= entry.sequence)
        return Schedule(kept, self.arrivals)
