"""What a trajectory actually observes: in-region intervals and the worst-phase exact bound.

The Kalman filter samples at ``t = phi + m / f_s`` for an unknown phase ``phi`` (the planner
cannot choose when the sensor fires, Problem 1: "for any initial sampling position"). For each
POI, the time intervals of one loop during which the vehicle is within its observation disc
(x-y distance <= r) decide which samples observe it. The observation pattern of a POI only
changes when a sample instant crosses one of its interval ends, so the supremum over all phases
of its steady-state peak is a maximum over finitely many phases: one between every two
consecutive interval ends (mod 1/f_s). At an end itself a closed interval holds one sample
more than on either side, which only lowers the peak. This is exact, counts the extra
observations of straight links that cross other regions, and needs a loop that is a whole
number of samples.

Cost (near-linear in the number of POIs): line segments meet discs in closed form (a quadratic
in t), and only discs near a segment are tried (:mod:`.spatial`); spline pieces whose four
Bezier points lie inside a disc are inside it throughout (convex hull), the others are sampled
densely and bisected. The bound composes each pattern's runs of consecutive observations in
closed form (:func:`.uncertainty.predict_update_power`), so its cost does not
grow with the number of samples per loop.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from . import bspline
from .spatial import ball_pairs
from .trajectory import LineSegment, Trajectory
from .uncertainty import Moebius, predict_update_power

__all__ = ["INSIDE_TOLERANCE", "RegionIntervals", "merge_intervals", "observed_pattern",
           "pass_intervals", "region_intervals", "worst_phase_bound"]

# A position is inside a disc when its x-y distance is <= r (1 + INSIDE_TOLERANCE): the planned
# in-region splines touch the circle exactly at entry and exit.
INSIDE_TOLERANCE = 1e-9
_PIECE_SAMPLES = 24  # samples per spline piece that no Bezier certificate decides
_BISECTIONS = 40  # refinement of an entry or exit time inside a piece
_CHUNK = 4096  # pairs handled per vectorised step (memory bound)

Progress = Callable[[float], None]


@dataclass(frozen=True)
class RegionIntervals:
    """Per POI, the closed intervals [start, end] (s, within one loop) spent inside its disc.

    Sorted and disjoint; an interval across the loop end is one interval ``[b, period + f]``.
    """

    starts: tuple[np.ndarray, ...]
    ends: tuple[np.ndarray, ...]
    period: float


def _line_intervals(
    lines: list[LineSegment], centres: np.ndarray, reach: np.ndarray, r_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poi, t_in, t_out) of the closed-form crossings of straight segments (loop times)."""
    lines = [segment for segment in lines if segment.duration > 0.0]
    if not lines:
        return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
    start = np.array([segment.start[:2] for segment in lines])
    velocity = np.array([segment.velocity[:2] for segment in lines])
    duration = np.array([segment.duration for segment in lines])
    begin = np.array([segment.start_time for segment in lines])
    length = np.hypot(*velocity.T) * duration
    # probes along each segment, at most 4 r_max apart (64 per segment at most)
    pieces = np.minimum(np.maximum(1, np.ceil(length / (4.0 * r_max))), 64).astype(np.intp)
    owner = np.repeat(np.arange(len(lines)), pieces)
    first = np.cumsum(pieces) - pieces
    fraction = (np.arange(owner.size) - first[owner] + 0.5) / pieces[owner]
    probes = start[owner] + (velocity * duration[:, None])[owner] * fraction[:, None]
    spacing = length[owner] / pieces[owner]
    probe, candidate = ball_pairs(centres, probes, r_max * (1.0 + 1e-6) + 0.5 * spacing + 1e-9)
    pair = np.unique(owner[probe].astype(np.int64) * centres.shape[0] + candidate)
    line, poi = pair // centres.shape[0], pair % centres.shape[0]
    offset = start[line] - centres[poi]
    v = velocity[line]
    a = np.einsum("ij,ij->i", v, v)
    b = np.einsum("ij,ij->i", offset, v)
    c = np.einsum("ij,ij->i", offset, offset) - reach[poi] ** 2
    with np.errstate(divide="ignore", invalid="ignore"):
        discriminant = b * b - a * c
        root = np.sqrt(np.maximum(discriminant, 0.0))
        # cancellation-free roots of a t^2 + 2 b t + c = 0
        big = -(b + np.where(b >= 0.0, root, -root))
        one = big / a
        other = np.where(big != 0.0, c / big, one)
    low, high = np.minimum(one, other), np.maximum(one, other)
    hover = a == 0.0  # hovering: inside throughout or never
    low = np.where(hover, 0.0, low)
    high = np.where(hover, duration[line], high)
    meets = np.where(hover, c <= 0.0, (discriminant >= 0.0) & (low <= duration[line])
                     & (high >= 0.0))
    line, poi, low, high = line[meets], poi[meets], low[meets], high[meets]
    t_in = begin[line] + np.clip(low, 0.0, duration[line])
    t_out = begin[line] + np.clip(high, 0.0, duration[line])
    return poi.astype(np.intp), t_in, t_out


def _piece_positions(coefficients: np.ndarray, local: np.ndarray) -> np.ndarray:
    """x-y of power-basis pieces ``(n, 4, 2)`` at local times ``(n, s)``: ``(n, s, 2)``."""
    s = local[:, :, None]
    c = coefficients[:, None, :, :]
    return c[:, :, 0] + s * (c[:, :, 1] + s * (c[:, :, 2] + s * c[:, :, 3]))


def _spline_intervals(
    trajectory: Trajectory, centres: np.ndarray, reach: np.ndarray, r_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poi, t_in, t_out) of every spline piece of the loop against the discs near it."""
    pieces_start, pieces_length, coefficients, bezier = [], [], [], []
    for segment in trajectory.segments:
        if isinstance(segment, LineSegment) or segment.duration <= 0.0:
            continue
        starts, coeffs = segment.pieces()
        pieces_start.append(starts)
        pieces_length.append(np.full(starts.size, segment.knot_spacing))
        coefficients.append(coeffs[:, :, :2])
        bezier.append(bspline.bezier_points(segment.control_points[:, :2]))
    if not pieces_start:
        return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
    t0 = np.concatenate(pieces_start)
    length = np.concatenate(pieces_length)
    coefficients_all = np.concatenate(coefficients)
    hull = np.concatenate(bezier)  # (pieces, 4, 2): the curve piece is in their convex hull
    middle = hull.mean(axis=1)
    spread = np.linalg.norm(hull - middle[:, None, :], axis=2).max(axis=1)
    piece, poi = ball_pairs(centres, middle, spread + r_max * (1.0 + 1e-6) + 1e-9)
    if piece.size == 0:
        return np.zeros(0, np.intp), np.zeros(0), np.zeros(0)
    distance = np.linalg.norm(hull[piece] - centres[poi][:, None, :], axis=2)  # (pairs, 4)
    limit = reach[poi]
    whole = np.all(distance <= limit[:, None], axis=1)
    # the piece's hull is within the circle of radius spread around middle: outside the disc
    # when that circle is (no sampling needed)
    away = np.linalg.norm(middle[piece] - centres[poi], axis=1) > spread[piece] + limit
    out_poi = [poi[whole]]
    out_in = [t0[piece[whole]]]
    out_out = [t0[piece[whole]] + length[piece[whole]]]
    unsure = ~whole & ~away
    u_piece, u_poi = piece[unsure], poi[unsure]
    for chunk in range(0, u_piece.size, _CHUNK):
        p_idx, i_idx = u_piece[chunk:chunk + _CHUNK], u_poi[chunk:chunk + _CHUNK]
        grid = np.linspace(0.0, 1.0, _PIECE_SAMPLES + 1)[None, :] * length[p_idx][:, None]
        xy = _piece_positions(coefficients_all[p_idx], grid)
        inside = np.linalg.norm(xy - centres[i_idx][:, None, :], axis=2) <= reach[i_idx][:, None]
        change = np.diff(inside.astype(np.int8), axis=1)
        rise_r, rise_c = np.nonzero(change == 1)
        fall_r, fall_c = np.nonzero(change == -1)
        rise_t = _refine(coefficients_all[p_idx[rise_r]], centres[i_idx[rise_r]],
                         reach[i_idx[rise_r]], grid[rise_r, rise_c + 1], grid[rise_r, rise_c])
        fall_t = _refine(coefficients_all[p_idx[fall_r]], centres[i_idx[fall_r]],
                         reach[i_idx[fall_r]], grid[fall_r, fall_c], grid[fall_r, fall_c + 1])
        # per pair: interval starts (piece start if inside there, else each rise) and ends
        starts_r = np.concatenate([np.nonzero(inside[:, 0])[0], rise_r])
        starts_t = np.concatenate([np.zeros(int(inside[:, 0].sum())), rise_t])
        ends_r = np.concatenate([fall_r, np.nonzero(inside[:, -1])[0]])
        ends_t = np.concatenate([fall_t, length[p_idx][inside[:, -1]]])
        order_s = np.lexsort((starts_t, starts_r))
        order_e = np.lexsort((ends_t, ends_r))
        rows = starts_r[order_s]
        base = t0[p_idx[rows]]
        out_poi.append(i_idx[rows])
        out_in.append(base + starts_t[order_s])
        out_out.append(base + ends_t[order_e])
    return np.concatenate(out_poi), np.concatenate(out_in), np.concatenate(out_out)


def _refine(coefficients: np.ndarray, centres: np.ndarray, reach: np.ndarray,
            inside_t: np.ndarray, outside_t: np.ndarray) -> np.ndarray:
    """Bisection between inside and outside local times: the inside end (vectorised)."""
    a, b = inside_t.astype(float).copy(), outside_t.astype(float).copy()
    for _ in range(_BISECTIONS):
        middle = 0.5 * (a + b)
        xy = _piece_positions(coefficients, middle[:, None])[:, 0, :]
        ok = np.linalg.norm(xy - centres, axis=1) <= reach
        a = np.where(ok, middle, a)
        b = np.where(ok, b, middle)
    return a


def _merge(poi: np.ndarray, t_in: np.ndarray, t_out: np.ndarray, count: int,
           period: float) -> RegionIntervals:
    """Disjoint sorted intervals per POI; touching pieces and the loop end are joined."""
    join = 1e-9 * max(1.0, period)  # pieces of one pass meet at segment ends
    order = np.lexsort((t_in, poi))
    poi, t_in, t_out = poi[order], t_in[order], t_out[order]
    bounds = np.searchsorted(poi, np.arange(count + 1))
    starts: list[np.ndarray] = []
    ends: list[np.ndarray] = []
    for index in range(count):
        lo, hi = bounds[index], bounds[index + 1]
        begin, finish = t_in[lo:hi], t_out[lo:hi]
        if begin.size:
            running = np.maximum.accumulate(finish)
            new = np.empty(begin.size, dtype=bool)
            new[0] = True
            new[1:] = begin[1:] > running[:-1] + join
            begin = begin[new]
            finish = np.maximum.reduceat(finish, np.flatnonzero(new))
            if begin.size > 1 and begin[0] <= join and finish[-1] >= period - join:
                # [b_last, period] and [0, f_0] are one interval across the loop end
                finish = np.append(finish[1:-1], finish[0] + period)
                begin = begin[1:]
        starts.append(np.asarray(begin, dtype=float))
        ends.append(np.asarray(finish, dtype=float))
    return RegionIntervals(tuple(starts), tuple(ends), period)


def region_intervals(
    trajectory: Trajectory, centres_xy: np.ndarray, radii: np.ndarray,
    step: float | None = None, progress: Progress | None = None,
) -> RegionIntervals:
    """Intervals of one loop inside each disc (ENU x-y centres in m, radii in m).

    Line segments: exact (closed form). Spline pieces: inside throughout when their Bezier
    points are (convex hull), outside when the hull's bounding circle misses the disc, else
    ``_PIECE_SAMPLES`` samples per piece and bisection of every change to ~1e-12 of the piece.
    A grazing pass shorter than a sample spacing of a piece can be missed; pieces of a
    trajectory planned inside its own disc only graze other (non-overlapping) discs at points.
    ``step`` is accepted for compatibility and ignored. ``progress(fraction)`` is called
    between steps (it may raise).
    """
    del step
    centres = np.asarray(centres_xy, float)[:, :2]
    radii = np.asarray(radii, float)
    reach = radii * (1.0 + INSIDE_TOLERANCE)
    r_max = float(radii.max())
    lines = [s for s in trajectory.segments if isinstance(s, LineSegment)]
    found = []
    for chunk in range(0, len(lines), _CHUNK):
        if progress is not None:
            progress(0.5 * chunk / max(1, len(lines)))
        found.append(_line_intervals(lines[chunk:chunk + _CHUNK], centres, reach, r_max))
    if progress is not None:
        progress(0.5)
    found.append(_spline_intervals(trajectory, centres, reach, r_max))
    poi = np.concatenate([f[0] for f in found])
    t_in = np.concatenate([f[1] for f in found])
    t_out = np.concatenate([f[2] for f in found])
    return _merge(poi, t_in, t_out, len(radii), trajectory.period)


def pass_intervals(
    trajectory: Trajectory, centres_xy: np.ndarray, radii: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(poi index, t_in, t_out) of every pass of ``trajectory``'s segments through each disc.

    As :func:`region_intervals`, but not merged and not wrapped at the period: the passes of
    a stretch of flight that is not a loop on its own (a flight to or from a base), to be
    merged with others by :func:`merge_intervals`. Times are those of the segments.
    """
    centres = np.asarray(centres_xy, float)[:, :2]
    radii = np.asarray(radii, float)
    reach = radii * (1.0 + INSIDE_TOLERANCE)
    r_max = float(radii.max())
    lines = [s for s in trajectory.segments if isinstance(s, LineSegment)]
    found = [_line_intervals(lines, centres, reach, r_max),
             _spline_intervals(trajectory, centres, reach, r_max)]
    return (np.concatenate([f[0] for f in found]), np.concatenate([f[1] for f in found]),
            np.concatenate([f[2] for f in found]))


def merge_intervals(poi: np.ndarray, t_in: np.ndarray, t_out: np.ndarray, count: int,
                    period: float) -> RegionIntervals:
    """Per POI, the disjoint sorted intervals of passes over a periodic flight of ``period`` s.

    Overlapping and touching passes are joined, and so are a pass ending at ``period`` and one
    starting at 0 (one interval across the period's end).
    """
    return _merge(np.asarray(poi, np.intp), np.asarray(t_in, float), np.asarray(t_out, float),
                  count, period)


def observed_pattern(
    starts: np.ndarray, ends: np.ndarray, period: float, phase: float, sampling_rate: float,
    samples: int,
) -> np.ndarray:
    """Boolean (samples,) pattern: sample m at ``phase + m / f_s`` is inside an interval."""
    t = np.mod(phase + np.arange(samples) / sampling_rate, period)
    observed = np.zeros(samples, dtype=bool)
    for shift in (0.0, -period):  # intervals may end past the loop end (wrapped)
        local = t - shift
        index = np.searchsorted(starts, local, side="right") - 1
        valid = index >= 0
        observed[valid] |= local[valid] <= ends[index[valid]]
    return observed


def _compose(second: Moebius, first: Moebius) -> Moebius:
    """``second o first`` (matrix product), normalised so that nothing overflows."""
    a = second.a * first.a + second.b * first.c
    b = second.a * first.b + second.b * first.e
    c = second.c * first.a + second.e * first.c
    e = second.c * first.b + second.e * first.e
    norm = np.maximum(np.abs(a) + np.abs(b), np.abs(c) + np.abs(e))
    norm = np.where(norm > 0, norm, 1.0)
    return Moebius(a / norm, b / norm, c / norm, e / norm)


def _runs_peaks(first: np.ndarray, count: np.ndarray, valid: np.ndarray, w: np.ndarray,
                v: np.ndarray, rate: float, samples: int) -> np.ndarray:
    """Steady-state peak of periodic patterns given as runs of consecutive observations.

    ``first``/``count`` (rows, runs): index of the first observed sample of each run (sorted,
    in ``[0, samples)``) and its length, ``valid`` which runs exist (the valid ones come
    first). Each run is ``d`` updates with one-sample predictions between them (closed form),
    followed by the prediction over the gap to the next run (cyclically).
    """
    rows, slots = first.shape
    q = (w / rate)[:, None]
    used = valid.sum(axis=1)
    d = np.where(valid, count, 1)
    power = predict_update_power(np.broadcast_to(w[:, None], d.shape),
                                 np.broadcast_to(v[:, None], d.shape), rate, d - 1)
    vv = np.broadcast_to(v[:, None], d.shape)
    block = Moebius(vv * power.a, vv * power.b, power.a + vv * power.c, power.b + vv * power.e)
    # gap (sample intervals) from the last observation of run j to the first of run j + 1
    following = np.roll(first, -1, axis=1)
    wrap_to = first[:, 0] + samples
    last_valid = np.clip(used - 1, 0, slots - 1)
    following[np.arange(rows), last_valid] = wrap_to
    gap = following - (first + d - 1)
    loop = Moebius(np.ones(rows), np.zeros(rows), np.zeros(rows), np.ones(rows))
    for j in range(slots):
        step = Moebius(block.a[:, j], block.b[:, j], block.c[:, j],
                       block.e[:, j]).then_predict(gap[:, j] * q[:, 0])
        composed = _compose(step, loop)
        keep = valid[:, j]
        loop = Moebius(*(np.where(keep, getattr(composed, n), getattr(loop, n))
                         for n in ("a", "b", "c", "e")))
    prior = loop.fixed_point()
    best = np.full(rows, -np.inf)
    for j in range(slots):
        keep = valid[:, j]
        last = Moebius(power.a[:, j], power.b[:, j], power.c[:, j], power.e[:, j])(prior)
        best = np.where(keep, np.maximum(best, np.maximum(prior, last)), best)
        after = Moebius(block.a[:, j], block.b[:, j], block.c[:, j], block.e[:, j])(prior)
        prior = np.where(keep, after + gap[:, j] * q[:, 0], prior)
    return np.where(used > 0, best, np.inf)


def worst_phase_bound(
    intervals: RegionIntervals,
    process_noise: np.ndarray,
    measurement_noise: np.ndarray,
    sampling_rate: float,
    loop_samples: int,
    progress: Progress | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(peak variance, guaranteed observations per loop) of each POI over all sampling phases.

    ``loop_samples`` must satisfy ``period * f_s == loop_samples`` (a whole number of samples).
    A POI never inside its disc gets ``inf`` and 0 observations. ``progress(fraction)`` is
    called between groups of POIs (it may raise).
    """
    h = 1.0 / sampling_rate
    if abs(intervals.period * sampling_rate - loop_samples) > 1e-6 * max(1.0, loop_samples):
        raise ValueError(
            f"loop of {intervals.period} s is not {loop_samples} samples at {sampling_rate} Hz"
        )
    count = len(intervals.starts)
    w_all = np.broadcast_to(np.asarray(process_noise, float), (count,))
    v_all = np.broadcast_to(np.asarray(measurement_noise, float), (count,))
    peaks = np.full(count, np.inf)
    observations = np.zeros(count, dtype=np.int64)
    sizes = np.array([s.size for s in intervals.starts])
    groups = [int(n) for n in np.unique(sizes) if n > 0]
    done = 0
    for n_runs in groups:
        members = np.flatnonzero(sizes == n_runs)
        for chunk in range(0, members.size, max(1, _CHUNK // (4 * n_runs))):
            if progress is not None:
                progress(done / max(1, count))
            pois = members[chunk:chunk + max(1, _CHUNK // (4 * n_runs))]
            done += pois.size
            starts = np.stack([intervals.starts[i] for i in pois])  # (p, n)
            ends = np.stack([intervals.ends[i] for i in pois])
            # one phase between every two consecutive interval ends (mod h)
            breaks = np.sort(np.mod(np.concatenate([starts, ends], axis=1), h), axis=1)
            gaps = np.diff(np.concatenate([breaks, breaks[:, :1] + h], axis=1), axis=1)
            phases = np.mod(breaks + 0.5 * gaps, h)  # (p, 2n)
            owner = np.repeat(np.arange(pois.size), phases.shape[1])
            phase = phases.ravel()
            s, e = starts[owner], ends[owner]  # (rows, n)
            first = np.ceil((s - phase[:, None]) / h).astype(np.int64)
            last = np.floor((e - phase[:, None]) / h).astype(np.int64)
            count_run = last - first + 1
            valid = count_run > 0
            first = np.mod(first, loop_samples)
            key = np.where(valid, first, np.iinfo(np.int64).max)
            order = np.argsort(key, axis=1, kind="stable")
            first = np.take_along_axis(first, order, axis=1)
            count_run = np.take_along_axis(count_run, order, axis=1)
            valid = np.take_along_axis(valid, order, axis=1)
            row_peaks = _runs_peaks(first, count_run, valid, w_all[pois][owner],
                                    v_all[pois][owner], sampling_rate, loop_samples)
            row_counts = np.where(valid, count_run, 0).sum(axis=1)
            per_poi = row_peaks.reshape(pois.size, -1)
            peaks[pois] = per_poi.max(axis=1)
            observations[pois] = row_counts.reshape(pois.size, -1).min(axis=1)
    return peaks, observations
