"""Replanning hand-over: a feasible B-spline transition from the flown state onto a new loop.

When the planner replaces a trajectory that is being flown, the new one must start from the
vehicle's planned state at the switch time ``t_s`` (position, velocity and acceleration of the
active trajectory there) and join the new periodic loop without a jump in any of the three.
This module computes that transition; it knows nothing of ROS and takes time as an argument.

Structure of the result (:class:`PrefixedTrajectory`), with ``tau`` the time since the switch:

- ``0 <= tau < D``: the transition, one uniform cubic B-spline segment of duration ``D``;
- ``tau >= D``: the new loop at loop time ``(tau - D) mod T``. The loop is *rotated* so that its
  loop time 0 is the point where the transition joins it (a segment boundary of the loop the
  optimiser returned), hence the join is at loop time 0 and the timing contract stays one line.

The transition (paper Sec. 5.1 machinery, Eq. 24-27): ``M`` knot intervals of ``dt = D / M``,
control points ``c_0..c_{M+2}``. A state ``(p, v, a)`` at an end of a uniform cubic B-spline
fixes the three control points there (the inverse of :func:`.bspline.boundary_state`)::

    c_1 = p - a dt^2 / 6,   c_0 = c_1 - v dt + a dt^2 / 2,   c_2 = c_1 + v dt + a dt^2 / 2

(and likewise ``c_M, c_{M+1}, c_{M+2}`` from the target state). The free points
``c_3..c_{M-1}`` come from a second-order cone program (:mod:`.socp`): minimum jerk
energy subject to every velocity, acceleration (and jerk) control point within
``v_max``, ``a_max`` (``j_max``), which by the convex-hull property bounds the curve at every
``t`` (Eq. 32-33). Conditioning follows :mod:`.region`: positions are translated and
scaled, derivative control points are separate normalised variables tied by sparse links, and
the control points fixed by the boundary states are checked directly instead of being handed to
the solver as cones.

Where to join and how long to take: every segment boundary of the new loop is a candidate
target; candidates are ranked by a travel-time estimate, and for the best few the duration is
scanned upward geometrically from a physical lower bound until the SOCP is feasible. The
shortest feasible transition wins. Positions are metres (ENU), time seconds.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import PlanningError
from .bspline import derivative_control_points
from .region import Limits
from .socp import SocpStatus, solve_socp
from .trajectory import Segment, SplineSegment, Trajectory, TrajectorySample

__all__ = [
    "PrefixedTrajectory",
    "SplineResult",
    "State",
    "Transition",
    "TransitionError",
    "boundary_points_for_state",
    "plan_transition",
    "replan_transition",
    "replan_within",
    "rotate_loop",
    "solve_transition_spline",
    "switch_candidates",
    "transfer_spline",
    "travel_estimate",
    "widest_limits",
]

_CHECK_TOLERANCE = 1e-6  # relative tolerance of the hull constraints on a returned solution
_FIXED_TOLERANCE = 1e-6  # relative tolerance on control points fixed by the boundary states


class TransitionError(PlanningError):
    """No feasible transition from the switch state onto the new loop was found."""


@dataclass(frozen=True)
class State:
    """Position (m), velocity (m/s) and acceleration (m/s^2), each (3,), ENU."""

    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray

    def __post_init__(self) -> None:
        for name in ("position", "velocity", "acceleration"):
            value = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if value.shape != (3,) or not np.all(np.isfinite(value)):
                raise ValueError(f"state {name} must be 3 finite numbers, got {value!r}")
            object.__setattr__(self, name, value)

    @classmethod
    def from_sample(cls, sample: TrajectorySample, index: int = 0) -> State:
        """The state at sample ``index`` of a :class:`TrajectorySample`."""
        return cls(sample.position[index], sample.velocity[index], sample.acceleration[index])


@dataclass(frozen=True)
class PrefixedTrajectory:
    """A transition prefix followed by a periodic loop (see the module docstring).

    Attributes:
        loop: the periodic part; its loop time 0 is where the prefix ends.
        transition: contiguous segments from ``tau = 0`` to ``tau = transition_duration``;
            empty for a trajectory that starts directly on its loop.
    """

    loop: Trajectory
    transition: tuple[Segment, ...] = ()

    def __post_init__(self) -> None:
        clock = 0.0
        for index, segment in enumerate(self.transition):
            if abs(segment.start_time - clock) > 1e-9 * max(1.0, clock):
                raise ValueError(
                    f"transition segment {index} starts at {segment.start_time} s, "
                    f"expected {clock} s"
                )
            clock = segment.start_time + segment.duration
        object.__setattr__(self, "_transition_end", clock)

    @property
    def transition_duration(self) -> float:
        """Length D of the transition prefix, s (0 without one)."""
        return float(self._transition_end)  # type: ignore[attr-defined]

    @property
    def period(self) -> float:
        """Loop period T, s."""
        return self.loop.period

    def sample(self, tau: np.ndarray | float) -> TrajectorySample:
        """State at times ``tau`` (s) since the trajectory's start.

        ``tau < D`` samples the transition (times before 0 are clipped to 0 when there is a
        transition, and wrap periodically when there is none); ``tau >= D`` samples the loop at
        ``(tau - D) mod T``.
        """
        times = np.atleast_1d(np.asarray(tau, dtype=float))
        duration = self.transition_duration
        if not self.transition:
            sample = self.loop.sample(times)
            return TrajectorySample(times, *_fields(sample))
        in_loop = times >= duration
        out = [np.zeros((times.size, 3)) for _ in range(4)]
        if np.any(in_loop):
            loop_sample = self.loop.sample(times[in_loop] - duration)
            for array, values in zip(out, _fields(loop_sample), strict=True):
                array[in_loop] = values
        prefix_times = np.clip(times[~in_loop], 0.0, duration)
        if prefix_times.size:
            starts = np.array([s.start_time for s in self.transition])
            index = np.clip(
                np.searchsorted(starts, prefix_times, side="right") - 1, 0, len(starts) - 1
            )
            rows = np.flatnonzero(~in_loop)
            for segment_number in np.unique(index):
                mask = index == segment_number
                segment = self.transition[int(segment_number)]
                local = prefix_times[mask] - segment.start_time
                for derivative in range(4):
                    out[derivative][rows[mask]] = segment.evaluate(local, derivative)
        return TrajectorySample(times, *out)


def _fields(sample: TrajectorySample) -> tuple[np.ndarray, ...]:
    return sample.position, sample.velocity, sample.acceleration, sample.jerk


@dataclass(frozen=True)
class Transition:
    """Result of :func:`plan_transition`.

    Attributes:
        trajectory: the transition prefix and the rotated new loop.
        join_phase: loop time (s) of the *unrotated* new loop where the transition joins it.
        duration: transition duration D, s.
        limits: the limits the transition was solved with.
        n_solves: SOCPs solved; solve_time_s: their total solver wall time, s.
    """

    trajectory: PrefixedTrajectory
    join_phase: float
    duration: float
    limits: Limits
    n_solves: int
    solve_time_s: float


def rotate_loop(loop: Trajectory, segment_index: int) -> Trajectory:
    """The same periodic trajectory with its loop time 0 moved to segment ``segment_index``.

    ``rotated.sample(t) == loop.sample(t + loop.segments[segment_index].start_time)``; dwell
    windows are shifted accordingly (``t_in`` taken modulo the period).
    """
    count = len(loop.segments)
    if not 0 <= segment_index < count:
        raise ValueError(f"segment index {segment_index} outside 0..{count - 1}")
    if segment_index == 0:
        return loop
    shift = loop.segments[segment_index].start_time
    order = list(range(segment_index, count)) + list(range(segment_index))
    segments = []
    clock = 0.0
    for k in order:
        segment = loop.segments[k]
        segments.append(dataclasses.replace(segment, start_time=clock))
        clock += segment.duration
    dwell = {}
    for poi_id, (t_in, t_out) in loop.dwell.items():
        start = float(np.mod(t_in - shift, loop.period))
        dwell[poi_id] = (start, start + (t_out - t_in))
    return Trajectory(period=loop.period, segments=tuple(segments), dwell=dwell)


def boundary_points_for_state(state: State, knot_spacing: float) -> np.ndarray:
    """The three control points ``(3, 3)`` that give a cubic B-spline end the state ``state``.

    Inverse of :func:`.bspline.boundary_state` (same formulas at the start and at the
    end of a spline): ``c_1 = p - a dt^2/6``, ``c_0/c_2 = c_1 -/+ v dt + a dt^2/2``.
    """
    dt = float(knot_spacing)
    middle = state.position - state.acceleration * dt**2 / 6.0
    half_acc = state.acceleration * dt**2 / 2.0
    return np.stack(
        [middle - state.velocity * dt + half_acc, middle, middle + state.velocity * dt + half_acc]
    )


def _hull_violation(points: np.ndarray, dt: float, limits: Limits) -> float:
    """Largest relative excess of the derivative control points over the limits (<= 0: ok)."""
    worst = -1.0
    bounds = [(1, limits.v_max), (2, limits.a_max)]
    if limits.j_max is not None:
        bounds.append((3, limits.j_max))
    for order, bound in bounds:
        norms = np.linalg.norm(derivative_control_points(points, dt, order), axis=1)
        worst = max(worst, float(norms.max() / bound - 1.0))
    return worst


@dataclass(frozen=True)
class SplineResult:
    """Outcome of :func:`solve_transition_spline`.

    Attributes:
        control_points: ``(M + 3, 3)`` control points (m) of a feasible spline, else None.
        knot_spacing: dt, s.
        reason: why there is no spline ("" if there is one).
        solve_time_s: solver wall time, s.
        end_states_infeasible: the control points fixed by the end states alone violate the
            limits at this knot spacing (a longer duration, hence a coarser dt, cannot help).
    """

    control_points: np.ndarray | None
    knot_spacing: float
    reason: str = ""
    solve_time_s: float = 0.0
    end_states_infeasible: bool = False


def solve_transition_spline(
    start: State,
    target: State,
    duration: float,
    limits: Limits,
    *,
    knot_spacing: float = 0.2,
    min_intervals: int = 6,
    max_intervals: int = 60,
) -> SplineResult:
    """Minimum-jerk B-spline from ``start`` to ``target`` in ``duration`` s within ``limits``.

    ``M = clamp(ceil(duration / knot_spacing), min_intervals, max_intervals)`` intervals; the
    knot spacing therefore never decreases when the duration grows.
    """
    if not (math.isfinite(duration) and duration > 0):
        raise ValueError(f"transition duration must be finite and > 0 s, got {duration}")
    m = int(min(max(math.ceil(duration / knot_spacing - 1e-9), min_intervals), max_intervals))
    dt = duration / m
    n_points = m + 3
    first = boundary_points_for_state(start, dt)
    last = boundary_points_for_state(target, dt)

    # Fixed derivative control points (they involve only c_0..c_2 or c_M..c_{M+2}).
    fixed_points = np.concatenate([first, last])
    checks = []
    for block in (first, last):
        velocity = np.diff(block, axis=0) / dt
        acceleration = (block[0] - 2.0 * block[1] + block[2]) / dt**2
        checks.append(np.linalg.norm(velocity, axis=1).max() / limits.v_max)
        checks.append(np.linalg.norm(acceleration) / limits.a_max)
    if max(checks) > 1.0 + _FIXED_TOLERANCE:
        reason = (
            f"the control points fixed by an end state exceed the limits at knot spacing "
            f"{dt:.3g} s (ratio {max(checks):.6g})"
        )
        return SplineResult(None, dt, reason, end_states_infeasible=True)

    origin = start.position
    scale = max(
        float(np.linalg.norm(target.position - start.position)),
        limits.v_max * duration,
        1e-3,
    )
    j_ref = limits.j_max if limits.j_max is not None else limits.a_max / dt
    alpha = dt * limits.v_max / scale
    beta = dt * limits.a_max / limits.v_max
    gamma = dt * j_ref / limits.a_max

    # Variable layout (3 coordinates each): X (n), V (n-1), A (n-2), J (n-3).
    counts = [n_points, n_points - 1, n_points - 2, n_points - 3]
    offsets = np.concatenate([[0], np.cumsum(counts)[:-1]]) * 3
    n_var = 3 * sum(counts)

    def column(block: int, index: int, axis: int) -> int:
        return int(offsets[block] + 3 * index + axis)

    rows: list[int] = []
    cols: list[int] = []
    values: list[float] = []
    rhs: list[float] = []
    row = 0

    def add(entries: list[tuple[int, float]], b_value: float) -> None:
        nonlocal row
        for col, value in entries:
            rows.append(row)
            cols.append(col)
            values.append(value)
        rhs.append(b_value)
        row += 1

    # Equalities: fixed control points and the links (Eq. 27 in normalised form).
    fixed_indices = [0, 1, 2, n_points - 3, n_points - 2, n_points - 1]
    scaled_fixed = (fixed_points - origin) / scale
    for k, index in enumerate(fixed_indices):
        for axis in range(3):
            add([(column(0, index, axis), 1.0)], float(scaled_fixed[k, axis]))
    for block, coefficient in ((1, alpha), (2, beta), (3, gamma)):
        for index in range(counts[block]):
            for axis in range(3):
                add(
                    [
                        (column(block - 1, index + 1, axis), 1.0),
                        (column(block - 1, index, axis), -1.0),
                        (column(block, index, axis), -coefficient),
                    ],
                    0.0,
                )
    n_equalities = row
    cones: list[tuple[str, int]] = [("zero", n_equalities)]

    # Cones |y| <= 1 on the derivative control points that involve a free point.
    def norm_cone(block: int, index: int) -> None:
        add([], 1.0)
        for axis in range(3):
            add([(column(block, index, axis), -1.0)], 0.0)
        cones.append(("soc", 4))

    for index in range(2, n_points - 3):  # V_2 .. V_{n-4}
        norm_cone(1, index)
    for index in range(1, n_points - 3):  # A_1 .. A_{n-4}
        norm_cone(2, index)
    if limits.j_max is not None:
        for index in range(counts[3]):
            norm_cone(3, index)

    a_matrix = sp.csc_matrix((values, (rows, cols)), shape=(row, n_var))
    p_diag = np.zeros(n_var)
    p_diag[offsets[3] :] = 2.0 * m * gamma**2  # jerk energy, as in region.py (dimensionless)
    result = solve_socp(sp.diags(p_diag, format="csc"), np.zeros(n_var), a_matrix,
                        np.asarray(rhs), cones)
    if result.status is not SocpStatus.SOLVED:
        return SplineResult(None, dt, f"solver status {result.raw_status}", result.solve_time_s)
    points = result.x[: 3 * n_points].reshape(n_points, 3) * scale + origin
    points[[0, 1, 2]] = first
    points[[-3, -2, -1]] = last
    violation = _hull_violation(points, dt, limits)
    if violation > _CHECK_TOLERANCE:
        reason = f"solution violates a limit by {violation:.3g} (relative)"
        return SplineResult(None, dt, reason, result.solve_time_s)
    return SplineResult(points, dt, "", result.solve_time_s)


def _estimate(start: State, target: State, limits: Limits) -> float:
    """Travel-time estimate (s): cruise at v_max towards the target, turning at a_max."""
    offset = target.position - start.position
    distance = float(np.linalg.norm(offset))
    cruise = offset / distance * limits.v_max if distance > 1e-9 else np.zeros(3)
    turning = float(
        np.linalg.norm(start.velocity - cruise) + np.linalg.norm(target.velocity - cruise)
    )
    return distance / limits.v_max + turning / limits.a_max


def _lower_bound(start: State, target: State, limits: Limits) -> float:
    """Physical lower bound on the transition duration, s."""
    return max(
        float(np.linalg.norm(target.position - start.position)) / limits.v_max,
        float(np.linalg.norm(target.velocity - start.velocity)) / limits.a_max,
    )


def plan_transition(
    start: State,
    loop: Trajectory,
    limits: Limits,
    *,
    candidates: int = 3,
    min_duration: float = 1.0,
    growth: float = 1.25,
    max_solves_per_candidate: int = 16,
    knot_spacing: float = 0.2,
) -> Transition:
    """Transition from ``start`` onto ``loop`` within ``limits`` (see the module docstring).

    Args:
        start: the state on the active trajectory at the switch time.
        loop: the new periodic trajectory, as the optimiser returned it.
        limits: speed, acceleration and optional jerk limits of the transition.
        candidates: how many of the best-ranked join points (segment boundaries) to try.
        min_duration: shortest transition considered, s.
        growth: factor of the geometric duration scan (> 1).
        max_solves_per_candidate: SOCPs tried per join point before giving it up.
        knot_spacing: target knot spacing of the transition spline, s.

    Raises:
        TransitionError: no candidate gave a feasible transition.
    """
    if not growth > 1.0:
        raise ValueError("growth must be > 1")
    starts = np.array([segment.start_time for segment in loop.segments])
    samples = loop.sample(starts)
    targets = [State.from_sample(samples, k) for k in range(starts.size)]
    ranking = sorted(range(starts.size), key=lambda k: _estimate(start, targets[k], limits))
    best: tuple[float, int, np.ndarray, float] | None = None
    n_solves = 0
    solve_time = 0.0
    reasons = []
    for k in ranking[: max(1, candidates)]:
        target = targets[k]
        duration = max(min_duration, 1.05 * _lower_bound(start, target, limits))
        for _ in range(max_solves_per_candidate):
            if best is not None and duration >= best[0]:
                break  # cannot beat the best transition found so far
            spline = solve_transition_spline(
                start, target, duration, limits, knot_spacing=knot_spacing
            )
            n_solves += 1
            solve_time += spline.solve_time_s
            if spline.control_points is not None:
                best = (duration, k, spline.control_points, spline.knot_spacing)
                break
            reasons.append(
                f"join at loop time {starts[k]:.3f} s, D = {duration:.3f} s: {spline.reason}"
            )
            if spline.end_states_infeasible:
                break  # longer durations only coarsen the knot spacing
            duration *= growth
    if best is None:
        detail = reasons[-1] if reasons else "no candidate"
        raise TransitionError(
            f"no feasible transition onto the new loop within v_max={limits.v_max:g} m/s, "
            f"a_max={limits.a_max:g} m/s^2 after {n_solves} solves (last: {detail})"
        )
    duration, k, points, dt = best
    spline = SplineSegment(start_time=0.0, duration=duration, knot_spacing=dt,
                           control_points=points)
    trajectory = PrefixedTrajectory(loop=rotate_loop(loop, k), transition=(spline,))
    return Transition(trajectory, float(starts[k]), float(duration), limits, n_solves, solve_time)


def switch_candidates(
    trajectory: PrefixedTrajectory, earliest: float, count: int = 6, horizon: float = 60.0
) -> list[float]:
    """Switch times (s since ``trajectory``'s start) to try, from ``earliest`` on.

    ``earliest`` first, then the next segment boundaries of ``trajectory`` (the end of its
    transition and the starts of its loop segments) within ``horizon`` s. Boundaries are easy
    states to leave: the optimiser's links and region ends have zero acceleration, whereas in
    the middle of a segment flown near v_max while accelerating, the control points fixed by
    the state exceed v_max at any practical knot spacing.
    """
    times = [float(earliest)]
    duration = trajectory.transition_duration
    if trajectory.transition and earliest < duration:
        times.append(duration)
    loop = trajectory.loop
    starts = np.array([segment.start_time for segment in loop.segments])
    first_loop = max(float(earliest), duration)
    base = first_loop - duration
    cycle = math.floor(base / loop.period)
    while len(times) < count:
        boundaries = duration + (cycle * loop.period + starts)
        later = boundaries[(boundaries > times[-1] + 1e-9) & (boundaries > earliest)]
        times.extend(float(t) for t in later[: count - len(times)])
        cycle += 1
        if duration + cycle * loop.period > earliest + horizon:
            break
    return [t for t in times if t <= earliest + horizon][:count]


def replan_transition(
    active: PrefixedTrajectory,
    earliest: float,
    loop: Trajectory,
    limits: Limits,
    *,
    count: int = 6,
    **options: float,
) -> tuple[float, Transition]:
    """Transition from the active trajectory onto ``loop``, switching at ``earliest`` or later.

    Tries the times of :func:`switch_candidates` in order; returns ``(switch time, transition)``
    (switch time in s since ``active``'s start). ``options`` go to :func:`plan_transition`.

    Raises:
        TransitionError: none of the candidate switch times gave a feasible transition.
    """
    errors = []
    for switch in switch_candidates(active, earliest, count):
        state = State.from_sample(active.sample(switch))
        try:
            return switch, plan_transition(state, loop, limits, **options)
        except TransitionError as error:
            errors.append(f"at {switch:.3f} s: {error}")
    raise TransitionError("; ".join(errors[-2:]))


def widest_limits(new: Limits, old: Limits, ceiling: Limits | None = None) -> Limits:
    """Speed and acceleration limits that admit both (the jerk limit of ``new``).

    With a ``ceiling`` (the vehicle's caps), no limit exceeds the ceiling's.
    """
    v_max, a_max = max(new.v_max, old.v_max), max(new.a_max, old.a_max)
    j_max = new.j_max
    if ceiling is not None:
        v_max, a_max = min(v_max, ceiling.v_max), min(a_max, ceiling.a_max)
        if ceiling.j_max is not None:
            j_max = ceiling.j_max if j_max is None else min(j_max, ceiling.j_max)
    return Limits(v_max, a_max, j_max)


def replan_within(
    active: PrefixedTrajectory,
    earliest: float,
    loop: Trajectory,
    limits: Limits,
    *,
    active_limits: Limits | None = None,
    ceiling: Limits | None = None,
    count: int = 6,
    **options: float,
) -> tuple[float, Transition]:
    """:func:`replan_transition` within ``limits``, else within the wider active limits.

    The state at the switch was planned with ``active_limits``; when they were higher (the
    limits were lowered), the transition may use them to slow down: the larger of the two,
    never above ``ceiling`` (the vehicle's caps, when known), so that a transition never asks
    more of the vehicle than it allows.

    Raises:
        TransitionError: no feasible transition within either.
    """
    try:
        return replan_transition(active, earliest, loop, limits, count=count, **options)
    except TransitionError:
        if active_limits is None:
            raise
        wider = widest_limits(limits, active_limits, ceiling)
        if wider == limits:
            raise
        return replan_transition(active, earliest, loop, wider, count=count, **options)


def travel_estimate(start: State, target: State, limits: Limits) -> float:
    """Travel-time estimate (s) from one state to another: cruise at v_max, turn at a_max."""
    return _estimate(start, target, limits)


def transfer_spline(
    start: State,
    target: State,
    limits: Limits,
    *,
    min_duration: float = 1.0,
    growth: float = 1.15,
    max_solves: int = 24,
    knot_spacing: float = 0.2,
) -> SplineSegment:
    """Shortest feasible minimum-jerk spline from one state to a fixed one (scan of durations).

    Durations from ``max(min_duration, 1.05 x`` the physical lower bound``)`` upward by
    ``growth``; the first feasible one (within ``limits``, hull constraints: the whole curve)
    is returned as a segment starting at 0. A flight to or from a base: the target does not
    move (unlike :func:`plan_transition`'s loop).

    Raises:
        TransitionError: no duration of the scan is feasible.
    """
    if not growth > 1.0:
        raise ValueError("growth must be > 1")
    duration = max(min_duration, 1.05 * _lower_bound(start, target, limits))
    reason = "no duration tried"
    for _ in range(max_solves):
        spline = solve_transition_spline(start, target, duration, limits,
                                         knot_spacing=knot_spacing, max_intervals=200)
        if spline.control_points is not None:
            return SplineSegment(0.0, duration, spline.knot_spacing, spline.control_points)
        reason = spline.reason
        if spline.end_states_infeasible:
            break
        duration *= growth
    raise TransitionError(
        f"no feasible flight of {float(np.linalg.norm(target.position - start.position)):.1f} m "
        f"within v_max={limits.v_max:g} m/s, a_max={limits.a_max:g} m/s^2 (last: {reason})"
    )
