"""The paper's comparison planners (Sec. 6.2), as the authors ran them.

All three fly the TSP polyline through the POI centres at the vehicle's altitude. The path
through a region is its 2r chord (r in along the incoming link's direction to the centre, r out
along the outgoing one); the links join the chords. Speed is piecewise constant with
instantaneous jumps and zero acceleration and jerk feed-forward (shared/reference/
experiment-setup.md, "The baselines, as the authors ran them"):

- ``constant``: v_max everywhere.
- ``linear`` (after Smith, Schwager, Rus 2012): inverse speeds ``alpha_j >= 1 / v_max`` on the
  2N segments (N chords of length 2r, N links) from a linear program (``scipy.optimize.linprog``,
  HiGHS): minimise B subject to ``p_i (T - tau_i) <= B`` and ``c_i tau_i - p_i T >= 0`` with
  ``T = sum_j L_j alpha_j``, ``tau_i = 2 r alpha_chord(i)``, ``p_i = w_i`` and
  ``c_i = T0 w_i f_s`` (``T0 = sum_i max(2r / v_max, 1 / f_s) + links / v_max``). The LP is
  degenerate (the chord of the POI that sets B can be slowed without changing B); among its
  optima the one with the shortest loop is taken (a second LP: minimise T with B fixed at its
  optimum + 1e-9 relative), so the result is deterministic. In the paper's setup the stability
  constraints are inactive for v_max <= 2 r f_s and Linear coincides with Constant.
- ``gka2019``: the Greedy Knockdown Algorithm with region time ``2r / v_max`` (minimum dwell)
  and the links at v_max as travel time gives d_i; the chord speed is
  ``min(v_max, 2 r f_s / d_i)``, links at v_max.

``peak_variance`` of a baseline plan is a closed-form bound, not the exact bound of the drifting
pattern (the baselines' loop periods are not multiples of 1/f_s, so the sampling phase drifts
from loop to loop): ``steady_state_peak(w, v, f_s, K = ceil(T f_s), d_i)`` with
``d_i = floor(tau_i f_s)``, the observations a chord of ``tau_i`` seconds gets at *every*
sampling phase (``inf`` when that is 0). For gka2019 these are GKA's own d_i and bound (its loop
model gives the same K). ``observations`` holds these d_i.

``plan_baseline(problem, "ftop")`` hands over to :func:`ftop_core.planning.plan.plan`.
"""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import linprog

from ..errors import PlanningError
from ..planning.gka import GkaInput, greedy_knockdown
from ..planning.planfile import Plan
from ..planning.problem import Problem
from ..planning.tour import TourGeometry, tour_geometry, visit_order
from ..planning.trajectory import LineSegment, Trajectory
from ..planning.uncertainty import steady_state_peak

__all__ = ["BASELINE_METHODS", "METHODS", "plan_baseline", "polyline_plan", "linear_speeds"]

BASELINE_METHODS = ("constant", "linear", "gka2019")
METHODS = ("constant", "linear", "gka2019", "ftop")
_SAMPLE_TOLERANCE = 1e-9


def _geometry(problem: Problem, seed: int = 0) -> TourGeometry:
    order = visit_order(problem.centres_xy, seed=seed)
    return tour_geometry(problem.centres_xy, problem.radii, order)


def polyline_plan(
    problem: Problem,
    geometry: TourGeometry,
    chord_speed: np.ndarray,
    link_speed: np.ndarray,
    method: str,
    observations: np.ndarray | None = None,
    peak_variance: np.ndarray | None = None,
    stats: dict | None = None,
) -> Plan:
    """A Plan that flies the centre polyline with the given speeds (visit order arrays).

    The loop starts (t = 0) at the entry point of the first region of the visit order. Each
    chord is two line segments (entry -> centre -> exit) at ``chord_speed[k]``; link k at
    ``link_speed[k]``. Returns a :class:`Plan` in problem order (see the module docstring for
    ``observations`` and ``peak_variance``).
    """
    n = geometry.n
    z = float(problem.vehicle.altitude)
    segments: list[LineSegment] = []
    dwell: dict[str, tuple[float, float]] = {}
    ids = problem.ids
    clock = 0.0
    tau = np.zeros(n)

    def add(start_xy: np.ndarray, direction: np.ndarray, length: float, speed: float) -> None:
        nonlocal clock
        duration = float(length) / float(speed)
        velocity = np.array([direction[0], direction[1], 0.0]) * float(speed)
        segments.append(
            LineSegment(clock, duration, np.array([start_xy[0], start_xy[1], z]), velocity)
        )
        clock += duration

    for k in range(n):
        c, r = geometry.centres[k], float(geometry.radii[k])
        u_in, u_out = geometry.entry_direction[k], geometry.exit_direction[k]
        t_in = clock
        add(c - r * u_in, u_in, r, chord_speed[k])
        add(c, u_out, r, chord_speed[k])
        dwell[ids[int(geometry.order[k])]] = (t_in, clock)
        tau[k] = clock - t_in
        if geometry.link_length[k] > 0:
            add(geometry.exit[k], u_out, geometry.link_length[k], link_speed[k])
    period = clock
    segments = [s for s in segments if s.duration > 0]
    trajectory = Trajectory(period=period, segments=tuple(segments), dwell=dwell)

    rate = problem.sampling_rate
    w, v = problem.process_noise, problem.measurement_noise
    inverse = np.empty(n, dtype=np.intp)
    inverse[geometry.order] = np.arange(n)
    if observations is None:
        d_visit = np.floor(tau * rate + _SAMPLE_TOLERANCE).astype(np.int64)
        observations = d_visit[inverse]
    observations = np.asarray(observations, dtype=np.int64)
    if peak_variance is None:
        k = max(1, math.ceil(period * rate - _SAMPLE_TOLERANCE * max(1.0, period * rate)))
        peak_variance = np.full(n, math.inf)
        seen = observations >= 1
        if np.any(seen):
            peak_variance[seen] = steady_state_peak(
                w[seen], v[seen], rate, k, np.minimum(observations[seen], k)
            )
    peak_variance = np.asarray(peak_variance, dtype=float)
    return Plan(
        method=method,
        trajectory=trajectory,
        poi_ids=tuple(ids),
        order=tuple(ids[int(i)] for i in geometry.order),
        observations=observations,
        peak_variance=peak_variance,
        max_variance=float(np.max(peak_variance)),
        loop_time=float(period),
        v_max=float(problem.vehicle.v_max),
        a_max=None,
        j_max=None,
        sampling_rate=float(rate),
        stats=dict(stats or {}),
    )


def linear_speeds(problem: Problem, geometry: TourGeometry) -> tuple[np.ndarray, np.ndarray, dict]:
    """Chord and link speeds (visit order) of the Linear baseline, from the LP.

    Returns ``(chord_speed, link_speed, stats)``; raises :class:`PlanningError` if the LP fails.
    """
    n = geometry.n
    v_max, rate = float(problem.vehicle.v_max), float(problem.sampling_rate)
    w = problem.process_noise[geometry.order]
    chord = 2.0 * geometry.radii
    links = np.asarray(geometry.link_length, dtype=float)
    lengths = np.concatenate((chord, links))  # unknowns: alpha (2N), then B
    t0 = float(np.sum(np.maximum(chord / v_max, 1.0 / rate)) + links.sum() / v_max)
    scale = float(np.max(w))
    rows, rhs = [], []
    for i in range(n):
        # w_i (T - tau_i) - B <= 0  (scaled by 1 / max w)
        row = np.zeros(2 * n + 1)
        row[: 2 * n] = w[i] * lengths / scale
        row[i] -= w[i] * chord[i] / scale
        row[-1] = -1.0
        rows.append(row)
        rhs.append(0.0)
    for i in range(n):
        # w_i T - c_i tau_i <= 0, c_i = T0 w_i f_s  (divided by w_i)
        row = np.zeros(2 * n + 1)
        row[: 2 * n] = lengths
        row[i] -= t0 * rate * chord[i]
        rows.append(row)
        rhs.append(0.0)
    a_ub, b_ub = np.array(rows), np.array(rhs)
    bounds = [(1.0 / v_max, 1e3 / v_max)] * (2 * n) + [(0.0, None)]
    cost = np.zeros(2 * n + 1)
    cost[-1] = 1.0
    first = linprog(cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    if first.status != 0:
        raise PlanningError(f"linear baseline: the LP failed ({first.message})")
    best = float(first.x[-1])
    # among the optima, the shortest loop
    second_cost = np.concatenate((lengths, [0.0]))
    bounds[-1] = (0.0, best * (1.0 + 1e-9) + 1e-12)
    second = linprog(second_cost, A_ub=a_ub, b_ub=b_ub, bounds=bounds, method="highs")
    x = second.x if second.status == 0 else first.x
    alpha = x[: 2 * n]
    stats = {
        "lp_bound": best * scale,
        "lp_T0": t0,
        "lp_loop_time": float(lengths @ alpha),
        "lp_iterations": int(first.nit) + (int(second.nit) if second.status == 0 else 0),
    }
    return 1.0 / alpha[:n], 1.0 / alpha[n:], stats


def plan_baseline(problem: Problem, method: str) -> Plan:
    """Plan with one of the paper's methods: "constant", "linear", "gka2019" or "ftop".

    Raises:
        ValueError: unknown method.
        PlanningError: the planner failed.
    """
    if method == "ftop":
        from ..planning.plan import plan  # lazy: the f-TOP planner is heavier

        return plan(problem)
    if method not in BASELINE_METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    started = time.perf_counter()
    geometry = _geometry(problem)
    n = geometry.n
    v_max, rate = float(problem.vehicle.v_max), float(problem.sampling_rate)
    full = np.full(n, v_max)
    stats: dict = {"tour_length_centres": float(np.sum(geometry.link_length)
                                                + 2.0 * np.sum(geometry.radii))}
    if method == "constant":
        result = polyline_plan(problem, geometry, full, full, method, stats=stats)
    elif method == "linear":
        chord_speed, link_speed, lp_stats = linear_speeds(problem, geometry)
        stats.update(lp_stats)
        result = polyline_plan(problem, geometry, chord_speed, link_speed, method, stats=stats)
    else:
        chord = 2.0 * geometry.radii
        w = problem.process_noise[geometry.order]
        v = problem.measurement_noise[geometry.order]
        gka = greedy_knockdown(
            GkaInput(w, v, rate, float(np.sum(geometry.link_length)) / v_max, chord / v_max)
        )
        d = gka.observations
        chord_speed = np.minimum(v_max, chord * rate / d)
        inverse = np.empty(n, dtype=np.intp)
        inverse[geometry.order] = np.arange(n)
        stats.update({"gka_iterations": gka.iterations, "gka_stopped_by": gka.stopped_by,
                      "gka_loop_samples": gka.loop_samples})
        result = polyline_plan(
            problem, geometry, chord_speed, full, method,
            observations=d[inverse], peak_variance=gka.peak_variance[inverse], stats=stats,
        )
    result.stats["plan_seconds"] = time.perf_counter() - started  # type: ignore[index]
    return result
