"""Sample instants on a clock, the vehicle's position at each of them, and the inputs' checks.

Times here are integer nanoseconds of the caller's clock (a ROS clock: wall or simulated). The
core convention is float seconds; integers are used in this module because ROS stamps are
integer nanoseconds and the sample grid must be exact over a whole mission (an epoch-scale
float second has a resolution of ~0.24 us, enough to misplace a pose stamped at an instant).

**The sample grid.** Instant k is ``t_k = ceil(k * 1e9 / f_s)`` ns (exact rational arithmetic on
the float f_s): with f_s = 1 Hz the instants are the whole seconds of the clock, with 50 Hz
every 20 ms. Every node that samples (the estimator, the synthetic field) uses the same grid, so
their instants coincide.

**Position at an instant.** Poses arrive in stamp order (ENU, metres). The position at t_k is
linearly interpolated between the last pose stamped at or before t_k and the first stamped at or
after it (a pose exactly at t_k is used as is). The two must be at most ``max_pose_gap`` apart;
otherwise there is no position for that instant.

**Several vehicles.** A sampler can keep one pose track per vehicle (``vehicles``); each track
follows the rules above on its own (interpolation, ``max_pose_gap``), and the instant carries
one position per vehicle (None where that vehicle's track does not cover it). An instant waits
for a pose at or after it on every track, or for the timeout: a silent vehicle delays the
instants by ``pose_timeout`` and then counts as absent, it never stops the others.

**When an instant is processed (a lagging pose stream).** Instant t_k is processed, once and
never again, at the first :meth:`InstantSampler.ready` call with clock time ``now`` such that

- ``now >= t_k + wait`` (``wait``: time given to measurements of that instant to arrive), and
- a pose stamped at or after t_k has arrived, or ``now >= t_k + pose_timeout`` (the timeout
  is applied only by calls with ``timeouts=True``: a node's periodic check, not its pose
  callback, behind which more poses of a burst may still be queued).

When the pose after t_k is still missing at the timeout, the instant is processed without a
position (nothing is observed at it) and that is reported; a pose arriving later for it changes
nothing. Instants are processed in order: a late one holds back the ones after it.

**Bad input.** Non-finite poses, poses out of stamp order (or repeated), poses stamped more than
``future_tolerance`` ahead of the clock, and clock jumps are reported as :class:`Issue` and
never raise. A backward clock jump (a simulation restarted, a bag looped) restarts the grid at
the first instant after the new time and forgets the poses; a forward jump larger than
``jump_threshold`` is reported, and the instants it skipped, which no pose can cover, are
returned as one stretch (:attr:`Instant.skipped`) so that a jump of years costs one step.
"""

from __future__ import annotations

import bisect
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

__all__ = [
    "NS_PER_S",
    "SampleGrid",
    "Issue",
    "PoseTrack",
    "Instant",
    "SamplerSettings",
    "InstantSampler",
    "seconds_to_ns",
]

NS_PER_S = 1_000_000_000

#: At most this many instants without any pose are processed one by one after a forward jump;
#: the rest become one stretch.
MAX_SEPARATE_EMPTY_INSTANTS = 1000


def seconds_to_ns(seconds: float) -> int:
    """Integer nanoseconds of a duration in seconds (rounded to the nearest)."""
    return int(round(float(seconds) * NS_PER_S))


@dataclass(frozen=True)
class Issue:
    """A bad input or a clock event: ``kind`` (a fixed name, counted) and a readable detail."""

    kind: str
    detail: str


class SampleGrid:
    """The instants ``t_k = ceil(k 1e9 / f_s)`` ns, k integer (see the module docstring)."""

    def __init__(self, sampling_rate: float) -> None:
        if not (math.isfinite(sampling_rate) and sampling_rate > 0):
            raise ValueError(f"sampling rate must be finite and > 0 Hz, got {sampling_rate!r}")
        self.sampling_rate = float(sampling_rate)
        self._period = Fraction(NS_PER_S) / Fraction(self.sampling_rate)  # ns per sample

    def instant_ns(self, index: int) -> int:
        """Clock time of instant ``index``, ns."""
        return math.ceil(index * self._period)

    def first_index_at_or_after(self, time_ns: int) -> int:
        """Smallest k with ``t_k >= time_ns``."""
        # ceil(k p) >= t  <=>  k p > t - 1  <=>  k > (t - 1) / p
        return math.floor(Fraction(int(time_ns) - 1) / self._period) + 1

    def last_index_at_or_before(self, time_ns: int) -> int:
        """Largest k with ``t_k <= time_ns``."""
        return self.first_index_at_or_after(int(time_ns) + 1) - 1


class PoseTrack:
    """Poses in stamp order (ns, ENU metres) with linear interpolation between them."""

    def __init__(self, capacity: int = 100_000) -> None:
        self._stamps: list[int] = []
        self._positions: list[np.ndarray] = []
        self._capacity = capacity
        self.received = 0

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def last_stamp(self) -> int | None:
        """Stamp of the newest pose, ns (None if there is none)."""
        return self._stamps[-1] if self._stamps else None

    def add(self, stamp_ns: int, position: np.ndarray) -> Issue | None:
        """Append a pose; an Issue (and nothing appended) if it is not finite or not newer."""
        position = np.asarray(position, dtype=float).reshape(3)
        if not np.all(np.isfinite(position)):
            return Issue("pose_not_finite", f"pose at {stamp_ns} ns has position {position}")
        if self._stamps and stamp_ns <= self._stamps[-1]:
            return Issue(
                "pose_out_of_order",
                f"pose stamped {stamp_ns} ns is not newer than the last one "
                f"({self._stamps[-1]} ns)",
            )
        self._stamps.append(int(stamp_ns))
        self._positions.append(position)
        self.received += 1
        if len(self._stamps) > self._capacity:
            del self._stamps[0], self._positions[0]
        return None

    def has_pose_at_or_after(self, time_ns: int) -> bool:
        """True when some pose is stamped at or after ``time_ns``."""
        return bool(self._stamps) and self._stamps[-1] >= time_ns

    def has_pose_in(self, start_ns: int, end_ns: int) -> bool:
        """True when some pose is stamped in [start_ns, end_ns]."""
        index = bisect.bisect_left(self._stamps, start_ns)
        return index < len(self._stamps) and self._stamps[index] <= end_ns

    def position_at(self, time_ns: int, max_gap_ns: int) -> np.ndarray | None:
        """Interpolated position at ``time_ns``; None without poses on both sides within the gap.

        The gap is the time between the two poses used (a pose exactly at ``time_ns`` needs no
        neighbour).
        """
        index = bisect.bisect_left(self._stamps, time_ns)
        if index < len(self._stamps) and self._stamps[index] == time_ns:
            return self._positions[index].copy()
        if index == 0 or index == len(self._stamps):
            return None
        before, after = self._stamps[index - 1], self._stamps[index]
        if after - before > max_gap_ns:
            return None
        fraction = (time_ns - before) / (after - before)
        p0, p1 = self._positions[index - 1], self._positions[index]
        return p0 + fraction * (p1 - p0)

    def forget_before(self, time_ns: int) -> None:
        """Drop the poses no instant at or after ``time_ns`` can need (keeps one before it)."""
        index = bisect.bisect_right(self._stamps, time_ns) - 1
        if index > 0:
            del self._stamps[:index], self._positions[:index]

    def clear(self) -> None:
        """Forget every pose."""
        self._stamps.clear()
        self._positions.clear()


@dataclass(frozen=True)
class Instant:
    """A processed sample instant.

    Attributes:
        index: k; the instant is :meth:`SampleGrid.instant_ns` (k) on the clock.
        stamp_ns: t_k, ns.
        position: (3,) interpolated ENU position, m; None when no pose covered the instant
            (with several vehicles: the first vehicle's position that exists).
        skipped: sample intervals since the previous processed instant (1 normally; more for
            a stretch of instants without poses after a forward clock jump, given as one
            instant whose index is the last of the stretch).
        positions: every vehicle's position in the sampler's track order (None: that vehicle's
            poses do not cover the instant); empty for an Instant built by hand.
    """

    index: int
    stamp_ns: int
    position: np.ndarray | None
    skipped: int = 1
    positions: tuple[np.ndarray | None, ...] = ()


@dataclass(frozen=True)
class SamplerSettings:
    """Timing rules of :class:`InstantSampler`, all durations in ns (>= 0)."""

    sampling_rate: float
    wait_ns: int = 0
    pose_timeout_ns: int = NS_PER_S // 2
    max_pose_gap_ns: int = NS_PER_S
    future_tolerance_ns: int = NS_PER_S // 5
    jump_threshold_ns: int = 10 * NS_PER_S

    def __post_init__(self) -> None:
        SampleGrid(self.sampling_rate)  # validates the rate
        for name in ("wait_ns", "pose_timeout_ns", "max_pose_gap_ns", "future_tolerance_ns",
                     "jump_threshold_ns"):
            if getattr(self, name) < 0:
                raise ValueError(f"{name} must be >= 0, got {getattr(self, name)}")


class InstantSampler:
    """Decides which sample instants are due and where the vehicle was at each of them.

    Feed it poses (:meth:`add_pose`) and clock readings (:meth:`ready`); :meth:`ready` returns
    the instants that became due, in order, each exactly once. See the module docstring for the
    rules. A clock reading of 0 ns means "the clock has not started" (a ROS clock on simulated
    time before the first /clock message): nothing is sampled until it is positive.
    """

    def __init__(self, settings: SamplerSettings, vehicles: int = 1) -> None:
        if isinstance(vehicles, bool) or not isinstance(vehicles, int) or vehicles < 1:
            raise ValueError(f"vehicles must be an integer >= 1, got {vehicles!r}")
        self.settings = settings
        self.grid = SampleGrid(settings.sampling_rate)
        self.tracks: list[PoseTrack] = [PoseTrack() for _ in range(vehicles)]
        self.next_index: int | None = None  # first instant not processed yet
        self._last_now: int | None = None

    @property
    def track(self) -> PoseTrack:
        """The first vehicle's pose track (the only one with a single vehicle)."""
        return self.tracks[0]

    @track.setter
    def track(self, track: PoseTrack) -> None:
        self.tracks[0] = track

    def restore_clock(self, other: InstantSampler) -> None:
        """Continue the clock-jump detection of ``other`` (a sampler this one replaces)."""
        self._last_now = other._last_now

    def add_pose(self, stamp_ns: int, position: np.ndarray, now_ns: int,
                 vehicle: int = 0) -> Issue | None:
        """Store a pose (ENU, m) of ``vehicle`` stamped ``stamp_ns``; an Issue if rejected."""
        if now_ns <= 0:
            return Issue("clock_not_started", "pose received before the clock started")
        if stamp_ns > now_ns + self.settings.future_tolerance_ns:
            return Issue(
                "pose_from_future",
                f"pose stamped {(stamp_ns - now_ns) / NS_PER_S:.3f} s ahead of the clock",
            )
        return self.tracks[vehicle].add(stamp_ns, position)

    def check_clock(self, now_ns: int) -> list[Issue]:
        """Detect clock jumps at ``now_ns``; a backward jump restarts the grid (see module)."""
        issues: list[Issue] = []
        if now_ns <= 0:
            return issues
        last = self._last_now
        if last is not None and now_ns < last:
            issues.append(Issue(
                "clock_jump_backward",
                f"clock went back by {(last - now_ns) / NS_PER_S:.3f} s; sampling restarts "
                "at the next instant, poses received so far are dropped",
            ))
            for track in self.tracks:
                track.clear()
            self.next_index = None
        elif last is not None and now_ns - last > self.settings.jump_threshold_ns:
            issues.append(Issue(
                "clock_jump_forward",
                f"clock jumped ahead by {(now_ns - last) / NS_PER_S:.3f} s",
            ))
        self._last_now = now_ns
        if self.next_index is None:
            self.next_index = self.grid.first_index_at_or_after(now_ns)
        return issues

    def ready(self, now_ns: int, timeouts: bool = True) -> tuple[list[Instant], list[Issue]]:
        """The instants due at clock time ``now_ns`` (in order), and clock issues.

        With ``timeouts=False`` only instants covered by a pose are processed (what a pose
        callback does: more poses of a burst may be queued behind this one, so only a periodic
        check, after the queue was read, gives up on an instant).
        """
        issues = self.check_clock(now_ns)
        instants: list[Instant] = []
        if self.next_index is None:
            return instants, issues
        settings = self.settings
        grid = self.grid
        while True:
            k = self.next_index
            t_k = grid.instant_ns(k)
            if now_ns < t_k + settings.wait_ns:
                break
            covered_each = [track.has_pose_at_or_after(t_k) for track in self.tracks]
            if not all(covered_each) and (not timeouts or now_ns < t_k + settings.pose_timeout_ns):
                break
            # a long stretch no pose can cover (a forward jump): one instant for all of it
            last_due = grid.last_index_at_or_before(
                now_ns - max(settings.wait_ns, settings.pose_timeout_ns)
            )
            if (
                not any(covered_each) and last_due - k > MAX_SEPARATE_EMPTY_INSTANTS
                and not any(track.has_pose_in(t_k - settings.max_pose_gap_ns,
                                              grid.instant_ns(last_due))
                            for track in self.tracks)
            ):
                instants.append(Instant(last_due, grid.instant_ns(last_due), None,
                                        skipped=last_due - k + 1,
                                        positions=(None,) * len(self.tracks)))
                self.next_index = last_due + 1
                continue
            positions = tuple(
                track.position_at(t_k, settings.max_pose_gap_ns) if covered else None
                for track, covered in zip(self.tracks, covered_each, strict=True)
            )
            position = next((p for p in positions if p is not None), None)
            instants.append(Instant(k, t_k, position, positions=positions))
            self.next_index = k + 1
        if instants:
            for track in self.tracks:
                track.forget_before(grid.instant_ns(self.next_index))
        return instants, issues
