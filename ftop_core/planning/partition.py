"""POIs partitioned among K vehicles to minimise the fleet's WORST bound (min-max).

Each vehicle flies its own f-TOP loop over its part; the fleet's bound is the largest of the
vehicles' bounds (a POI observed by another vehicle's link too only gets a lower variance, so
each part's own bound is an upper bound on the fleet filter's).

Method:

1. First partitions (:func:`initial_partitions`): the single tour over all POIs cut into K
   contiguous pieces of equal estimated loop time, k-means on the centres, and K angular
   sectors around the centroid; each is scored and the best kept.
2. Parts are matched to vehicles (their own limits, and nearest their start or base) by
   :func:`assign_parts` (min-max bound, then the shortest sum of distances from home).
3. Local search (:func:`improve_partition`): the worst vehicle's boundary POIs (one of their
   nearest neighbours belongs to another vehicle) are moved to that vehicle, or swapped with
   one of its POIs; a move is taken when both changed vehicles end below the bound of the
   vehicle the POIs leave (the sorted vector of bounds then falls lexicographically, so the
   search cannot cycle). When the worst vehicle has no such move, the next two are tried
   (POIs flow on towards the least loaded vehicle and make room next to the worst).
   Moves are ranked by a fast proxy and the best few are judged by the planner's own bound
   for the part (:func:`planned_bound`: the exact optimal observations of ``plan()`` for the
   part's tour, its link times at v_max and dwells of at least the physical lower bound).

Separation: POIs whose observation discs are closer than ``min_separation_m`` (rim to rim)
are glued into one group that only moves as a whole: two vehicles' region trajectories then
never come closer than the separation (each stays inside its discs). A vehicle's path lies in
the union of its tour's centre-to-centre segments and its discs (links run on the centre
lines, Eq. 20-22), so :func:`tour_conflicts` finds every place where two vehicles' tours may
come too close; their POIs are glued too and the search repeated until there are none
(:func:`partition_pois`). The final tours are the ones the vehicles fly
(``PlanOptions.visit_order``); the planned trajectories are checked again
(:mod:`.separation`).

Positions are x-y ENU metres, times seconds, variances in the problem's units.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .gka import GkaInput, greedy_knockdown, optimal_observations
from .spatial import ball_pairs, nearest
from .tour import visit_order
from .uncertainty import steady_state_peak

__all__ = ["PartitionInput", "Partition", "planned_bound", "proxy_bound", "loop_model",
           "initial_partitions", "assign_parts", "improve_partition", "partition_pois",
           "separation_groups"]

_NEIGHBOURS = 6  # nearest neighbours that decide whether a POI is on a boundary
_JUDGED = 3  # best proxy moves judged by the planned bound per step
_MAX_STEPS = 400  # accepted moves, at most
_SOURCES = 3  # vehicles (by falling bound) whose boundary POIs are tried


@dataclass(frozen=True)
class PartitionInput:
    """POIs (N) and vehicles (K) of a partition problem.

    Attributes:
        centres: (N, 2) disc centres, m ENU.
        radii: (N,) observation radii, m.
        process_noise, measurement_noise: (N,) w_i (/s) and v_i.
        sampling_rate: f_s, Hz.
        v_max, a_max: (K,) each vehicle's limits (m/s, m/s^2).
        homes: (K, 2) where each vehicle starts (m), or None.
        min_separation_m: discs closer than this rim to rim stay with one vehicle.
        glue: pairs of POIs (indices) that must stay with one vehicle (links of two
            vehicles' plans that came too close: :func:`.fleet.plan_fleet` retries with them).
    """

    centres: np.ndarray
    radii: np.ndarray
    process_noise: np.ndarray
    measurement_noise: np.ndarray
    sampling_rate: float
    v_max: np.ndarray
    a_max: np.ndarray
    homes: np.ndarray | None = None
    min_separation_m: float = 0.0
    glue: tuple[tuple[int, int], ...] = ()

    @property
    def count(self) -> int:
        """Number of POIs N."""
        return int(self.radii.size)

    @property
    def vehicles(self) -> int:
        """Number of vehicles K."""
        return int(self.v_max.size)


@dataclass(frozen=True)
class Partition:
    """POIs of each vehicle (indices into the input) in visit order, and their bounds."""

    orders: tuple[np.ndarray, ...]
    bounds: np.ndarray  # (K,) planned bound of each vehicle's part
    method: str
    steps: int  # accepted moves and swaps

    @property
    def labels(self) -> np.ndarray:
        """(N,) vehicle index of every POI."""
        count = sum(order.size for order in self.orders)
        labels = np.full(count, -1, dtype=np.intp)
        for k, order in enumerate(self.orders):
            labels[order] = k
        return labels


def loop_model(data: PartitionInput, order: np.ndarray, vehicle: int
               ) -> tuple[float, np.ndarray]:
    """(travel time s, per-region dwell lower bound s) of a loop through ``order`` at v_max.

    As ``plan()``'s first step: links ``|c_k+1 - c_k| - r_k - r_k+1`` at v_max, and region k
    at least ``max(|p_out - p_in| / v_max, |v_out - v_in| / a_max)``
    (:func:`.region.duration_lower_bound`, here from the centre-line directions).
    """
    v, a = float(data.v_max[vehicle]), float(data.a_max[vehicle])
    c, r = data.centres[order], data.radii[order]
    step = np.roll(c, -1, axis=0) - c
    length = np.hypot(step[:, 0], step[:, 1])
    links = np.maximum(length - r - np.roll(r, -1), 0.0)
    out = step / np.maximum(length, 1e-12)[:, None]
    into = np.roll(out, 1, axis=0)
    chord = r * np.hypot(*(out + into).T)
    turn = v * np.hypot(*(out - into).T)
    dwell = np.maximum(chord / v, turn / a)
    return float(links.sum() / v), dwell


def proxy_bound(data: PartitionInput, order: np.ndarray, vehicle: int) -> float:
    """Fast ranking score: the worst peak with the observations the dwells give for free."""
    if order.size == 0:
        return 0.0
    travel, dwell = loop_model(data, order, vehicle)
    rate = data.sampling_rate
    samples = math.ceil(rate * (travel + float(dwell.sum())) - 1e-9)
    free = np.maximum(1, np.floor(dwell * rate + 1e-9)).astype(np.int64)
    samples = max(samples, int(free.sum()))
    peaks = steady_state_peak(data.process_noise[order], data.measurement_noise[order], rate,
                              samples, free)
    return float(peaks.max())


def planned_bound(data: PartitionInput, order: np.ndarray, vehicle: int) -> float:
    """The bound ``plan()``'s observation stage plans for this part (exact optimum of d)."""
    if order.size == 0:
        return 0.0
    travel, dwell = loop_model(data, order, vehicle)
    gka = GkaInput(data.process_noise[order], data.measurement_noise[order],
                   data.sampling_rate, travel, dwell)
    return float(optimal_observations(gka, start=greedy_knockdown(gka)).max_variance)


def separation_groups(data: PartitionInput) -> np.ndarray:
    """(N,) group of every POI: discs closer than the separation (rim to rim) share one."""
    count = data.count
    parent = np.arange(count)

    def find(i: int) -> int:
        while parent[i] != i:
            parent[i] = parent[parent[i]]
            i = parent[i]
        return i

    if data.min_separation_m > 0 and count > 1:
        reach = 2.0 * data.radii + data.min_separation_m
        probe, found = ball_pairs(data.centres, data.centres, reach)
        for i, j in zip(probe.tolist(), found.tolist(), strict=True):
            if i == j:
                continue
            gap = math.hypot(*(data.centres[i] - data.centres[j]))
            if gap < data.radii[i] + data.radii[j] + data.min_separation_m:
                a, b = find(i), find(j)
                if a != b:
                    parent[max(a, b)] = min(a, b)
    for i, j in data.glue:
        a, b = find(int(i)), find(int(j))
        if a != b:
            parent[max(a, b)] = min(a, b)
    return np.array([find(i) for i in range(count)], dtype=np.intp)


def _quick_order(data: PartitionInput, members: np.ndarray, seed: int,
                 kicks_per_node: float = 0.25) -> np.ndarray:
    """A good tour of ``members`` (indices), cheaper than ``plan()``'s."""
    if members.size <= 3:
        return members.copy()
    order = visit_order(data.centres[members], seed=seed, kicks_per_node=kicks_per_node,
                        min_kicks=10)
    return members[order]


_CONFLICT_STEP = 1.0  # m between the points a tour's segments are sampled at


def _segment_samples(data: PartitionInput, order: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, np.ndarray], Any]:
    """(points, their segments' end POIs, bounding box, k-d tree) of one tour's segments."""
    from scipy.spatial import cKDTree

    reach = float(data.radii.max()) + data.min_separation_m + _CONFLICT_STEP
    a, b = data.centres[order], data.centres[np.roll(order, -1)]
    length = np.hypot(*(b - a).T)
    steps = np.maximum(1, np.ceil(length / _CONFLICT_STEP)).astype(np.intp)
    segment = np.repeat(np.arange(order.size), steps + 1)
    first = np.cumsum(steps + 1) - (steps + 1)
    fraction = (np.arange(segment.size) - first[segment]) / steps[segment]
    points = a[segment] + (b - a)[segment] * fraction[:, None]
    ends = np.column_stack([order[segment], np.roll(order, -1)[segment]])
    return points, ends, (a.min(axis=0) - reach, a.max(axis=0) + reach), cKDTree(points)


def tour_conflicts(data: PartitionInput, orders: list[np.ndarray],
                   involving: tuple[int, ...] | None = None,
                   cache: dict | None = None) -> list[set[int]]:
    """Sets of POIs (indices) where two vehicles' tours may come closer than the separation.

    Each vehicle's shape: the segments between consecutive centres of its tour and its discs.
    Segments are sampled every ``_CONFLICT_STEP`` m; a sample of one vehicle closer than the
    separation plus the step to a sample of another, or closer than ``r + separation + step``
    to another vehicle's centre, is a conflict: the POIs of both segments (or the disc) are
    returned together. ``involving``: only conflicts of these vehicles. ``cache``: a dict
    kept by the caller across calls (the samples of unchanged tours are reused).
    """
    if data.min_separation_m <= 0 or len(orders) < 2:
        return []
    reach = data.min_separation_m + _CONFLICT_STEP
    disc_reach = float(data.radii.max()) + reach
    cache = {} if cache is None else cache
    if len(cache) > 256:
        cache.clear()

    def samples(k: int) -> tuple | None:
        order = orders[k]
        if order.size < 2:
            return None
        key = order.tobytes()
        if key not in cache:
            cache[key] = _segment_samples(data, order)
        return cache[key]

    boxes = []
    for order in orders:
        if order.size < 2:
            boxes.append(None)
            continue
        c = data.centres[order]
        boxes.append((c.min(axis=0) - disc_reach, c.max(axis=0) + disc_reach))
    found: set[frozenset[int]] = set()
    mine = range(len(orders)) if involving is None else involving
    for a in mine:
        if boxes[a] is None:
            continue
        low, high = boxes[a]
        for b in range(len(orders)):
            if b == a or boxes[b] is None or (involving is None and b < a):
                continue
            if np.any(boxes[b][0] > high) or np.any(boxes[b][1] < low):
                continue
            points_a, ends_a, _, tree_a = samples(a)
            points_b, ends_b, _, tree_b = samples(b)
            distance, index = tree_a.query(points_b, k=1, distance_upper_bound=reach)
            close = np.flatnonzero(np.isfinite(distance))
            if close.size:
                quads = np.unique(np.column_stack([ends_b[close], ends_a[index[close]]]),
                                  axis=0)
                found.update(frozenset(row) for row in quads.tolist())
            for tree, ends, far in ((tree_a, ends_a, b), (tree_b, ends_b, a)):
                centres = data.centres[orders[far]]  # one's samples near the other's discs
                distance, index = tree.query(centres, k=1, distance_upper_bound=disc_reach)
                close = np.isfinite(distance)
                close[close] = distance[close] < data.radii[orders[far]][close] + reach
                hits = np.flatnonzero(close)
                if hits.size:
                    rows = np.column_stack([orders[far][hits], ends[index[hits]]])
                    found.update(frozenset(row) for row in np.unique(rows, axis=0).tolist())
    return [set(members) for members in found]


def _group_labels(labels: np.ndarray, groups: np.ndarray) -> np.ndarray:
    """Labels made constant on every group (each group goes where most of it is)."""
    fixed = labels.copy()
    for group in np.unique(groups):
        members = np.flatnonzero(groups == group)
        if members.size > 1:
            fixed[members] = np.bincount(labels[members]).argmax()
    return fixed


def _cut_tour(data: PartitionInput, parts: int, seed: int) -> np.ndarray:
    """Labels: the single tour cut into ``parts`` pieces of equal estimated loop time."""
    order = _quick_order(data, np.arange(data.count), seed)
    travel, dwell = loop_model(data, order, 0)
    c = data.centres[order]
    links = np.hypot(*(np.roll(c, -1, axis=0) - c).T) / float(data.v_max[0])
    cost = dwell + links
    best, best_score = None, math.inf
    for offset in range(0, order.size, max(1, order.size // (4 * parts))):
        rolled = np.roll(order, -offset)
        cumulative = np.cumsum(np.roll(cost, -offset))
        cut = np.minimum((cumulative / cumulative[-1] * parts).astype(np.intp), parts - 1)
        labels = np.empty(data.count, dtype=np.intp)
        labels[rolled] = cut
        score = max(proxy_bound(data, rolled[cut == k], 0) for k in range(parts))
        if score < best_score:
            best, best_score = labels, score
    assert best is not None
    return best


def _kmeans(data: PartitionInput, parts: int, seed: int, rounds: int = 30) -> np.ndarray:
    rng = np.random.default_rng(seed)
    points = data.centres
    centres = [points[rng.integers(points.shape[0])]]
    for _ in range(1, parts):  # k-means++ seeding
        d2 = np.min([np.sum((points - c) ** 2, axis=1) for c in centres], axis=0)
        total = float(d2.sum())
        pick = rng.choice(points.shape[0], p=d2 / total) if total > 0 else rng.integers(
            points.shape[0])
        centres.append(points[pick])
    middle = np.array(centres)
    labels = np.zeros(points.shape[0], dtype=np.intp)
    for _ in range(rounds):
        labels = np.argmin(((points[:, None, :] - middle[None]) ** 2).sum(axis=2), axis=1)
        for k in range(parts):
            if np.any(labels == k):
                middle[k] = points[labels == k].mean(axis=0)
    return labels


def _sectors(data: PartitionInput, parts: int, rotation: float) -> np.ndarray:
    middle = data.centres.mean(axis=0)
    angle = np.mod(np.arctan2(*(data.centres - middle).T[::-1]) - rotation, 2 * np.pi)
    rank = np.argsort(np.argsort(angle))
    return np.minimum(rank * parts // data.count, parts - 1).astype(np.intp)


def initial_partitions(data: PartitionInput, seed: int = 0) -> list[tuple[str, np.ndarray]]:
    """(name, labels) of the first partitions: tour cuts, k-means, angular sectors."""
    parts = data.vehicles
    found = [("tour cut", _cut_tour(data, parts, seed)), ("k-means", _kmeans(data, parts, seed))]
    found += [(f"sectors {k}", _sectors(data, parts, 2 * np.pi * k / (2 * parts)))
              for k in range(2)]
    return found


def _valid(labels: np.ndarray, parts: int) -> bool:
    return bool(np.all(np.bincount(labels, minlength=parts) >= 2))


def assign_parts(data: PartitionInput, orders: list[np.ndarray]) -> list[int]:
    """Vehicle of each part: min-max proxy bound, then the least total distance from home.

    Alike vehicles without homes: in order. Else exhaustive over the K! matchings for K <= 6,
    greedy (worst part first) above.
    """
    parts = len(orders)
    alike = (np.all(data.v_max == data.v_max[0]) and np.all(data.a_max == data.a_max[0]))
    if alike and data.homes is None:
        return list(range(parts))
    score = np.array([[proxy_bound(data, order, k) for k in range(parts)] for order in orders])
    if data.homes is not None:
        middle = np.array([data.centres[order].mean(axis=0) for order in orders])
        distance = np.hypot(*(middle[:, None, :] - data.homes[None, :, :]).transpose(2, 0, 1))
    else:
        distance = np.zeros((parts, parts))
    if parts <= 6:
        best, best_key = None, (math.inf, math.inf)
        rows = np.arange(parts)
        for perm in itertools.permutations(range(parts)):
            columns = np.array(perm)
            key = (float(score[rows, columns].max()), float(distance[rows, columns].sum()))
            if key < best_key:
                best, best_key = list(perm), key
        assert best is not None
        return best
    free = set(range(parts))
    chosen = [0] * parts
    for part in np.argsort(-score.min(axis=1)):
        vehicle = min(free, key=lambda k: (score[part, k], distance[part, k]))
        chosen[int(part)] = vehicle
        free.remove(vehicle)
    return chosen


def _remove(order: np.ndarray, members: np.ndarray) -> np.ndarray:
    return order[~np.isin(order, members)]


def _insert(data: PartitionInput, order: np.ndarray, members: np.ndarray) -> np.ndarray:
    """``members`` inserted one by one where each lengthens the tour least."""
    for index in members:
        if order.size < 2:
            order = np.append(order, index)
            continue
        c = data.centres[order]
        p = data.centres[index]
        following = np.roll(c, -1, axis=0)
        extra = (np.hypot(*(c - p).T) + np.hypot(*(following - p).T)
                 - np.hypot(*(following - c).T))
        at = int(np.argmin(extra)) + 1
        order = np.insert(order, at, index)
    return order


def improve_partition(data: PartitionInput, orders: list[np.ndarray], groups: np.ndarray,
                      judge=planned_bound, max_steps: int = _MAX_STEPS,
                      separate: bool = False, max_judged: int | None = None,
                      ) -> tuple[list[np.ndarray], np.ndarray, int]:
    """Moves and swaps of boundary groups from the worst vehicle (module docstring).

    ``judge(data, order, vehicle)`` is the bound a move is judged by; with ``separate`` a
    move that makes the two vehicles' tours conflict (:func:`tour_conflicts`) is not taken.
    ``max_judged``: most candidate moves judged in all (a work budget for large problems,
    where one judgement costs 0.1 s; None: no limit). Returns the orders, their judged bounds
    and the number of accepted moves.
    """
    parts = len(orders)
    orders = [o.copy() for o in orders]
    labels = np.empty(data.count, dtype=np.intp)
    for k, order in enumerate(orders):
        labels[order] = k
    members_of = {int(g): np.flatnonzero(groups == g) for g in np.unique(groups)}
    neighbours = nearest(data.centres, min(_NEIGHBOURS, data.count - 1))
    bounds = np.array([judge(data, order, k) for k, order in enumerate(orders)])
    steps = 0
    tiny = 1e-9
    budget = [math.inf if max_judged is None else max_judged]
    conflict_cache: dict = {}

    def best_move(worst: int) -> tuple | None:
        """The first judged move or swap from vehicle ``worst`` that keeps both below it."""
        ceiling = bounds[worst] * (1.0 - tiny)
        own = orders[worst]
        boundary: dict[int, set[int]] = {}  # group -> other vehicles next to it
        for index in own:
            others = {int(labels[j]) for j in neighbours[index]
                      if labels[j] != worst and bounds[labels[j]] < bounds[worst]}
            if others:
                boundary.setdefault(int(groups[index]), set()).update(others)
        candidates: list[tuple[float, int, np.ndarray, np.ndarray]] = []
        for group, others in boundary.items():
            moving = members_of[group]
            if own.size - moving.size < 2:
                continue
            reduced = _remove(own, moving)
            for other in others:
                grown = _insert(data, orders[other], moving)
                score = max(proxy_bound(data, reduced, worst), proxy_bound(data, grown, other))
                candidates.append((score, other, reduced, grown))
                # swaps: a boundary group of the other vehicle next to this one comes back
                near = {int(groups[j]) for i in moving for j in neighbours[i]
                        if labels[j] == other}
                for back in near:
                    returning = members_of[back]
                    if orders[other].size - returning.size + moving.size < 2:
                        continue
                    swapped_own = _insert(data, reduced, returning)
                    swapped_other = _insert(data, _remove(orders[other], returning), moving)
                    score = max(proxy_bound(data, swapped_own, worst),
                                proxy_bound(data, swapped_other, other))
                    candidates.append((score, other, swapped_own, swapped_other))
        candidates.sort(key=lambda item: item[0])
        judged = checked = 0
        for _, other, new_own, new_other in candidates:
            if judged >= _JUDGED or checked >= 2 * _JUDGED or budget[0] <= 0:
                break
            if separate:
                checked += 1
                trial = list(orders)
                trial[worst], trial[other] = new_own, new_other
                if tour_conflicts(data, trial, (worst, other), conflict_cache):
                    continue
            judged += 1
            budget[0] -= 1
            judged_own, judged_other = judge(data, new_own, worst), judge(data, new_other, other)
            if max(judged_own, judged_other) < ceiling:
                return other, new_own, new_other, judged_own, judged_other
        return None

    while steps < max_steps and budget[0] > 0:
        # from the worst vehicle first; from the next ones when it is stuck (a move from any
        # vehicle to a lower one that leaves both below it lowers the sorted bounds too, and
        # frees room next to the worst)
        accepted = None
        for worst in np.argsort(-bounds, kind="stable")[:_SOURCES].tolist():
            accepted = best_move(worst)
            if accepted is not None:
                break
        if accepted is None:
            break
        other, new_own, new_other, judged_own, judged_other = accepted
        orders[worst], orders[other] = new_own, new_other
        labels[new_own], labels[new_other] = worst, other
        bounds[worst], bounds[other] = judged_own, judged_other
        steps += 1
    del parts
    return orders, bounds, steps


#: Above this many POIs the local search has a budget of judged moves (:func:`judge_budget`).
LARGE = 300


def judge_budget(data: PartitionInput) -> int | None:
    """Judged moves per local search: unlimited up to :data:`LARGE` POIs, else 6 per vehicle.

    A judgement (the optimal observations of a part) costs about 0.1 s at 125 POIs a part;
    the budget keeps 1000 POIs among 8 vehicles within seconds (the first moves gain most).
    """
    return None if data.count <= LARGE else 6 * data.vehicles


def partition_pois(data: PartitionInput, seed: int = 0, judge=planned_bound,
                   start: np.ndarray | None = None) -> Partition:
    """The best partition found (module docstring); parts of at least 2 POIs each.

    ``start``: labels (N,) of a partition to improve instead of the first partitions (its
    groups, e.g. new glue, are moved whole to the vehicle holding most of each).

    Raises ValueError when the POIs cannot be split into K parts of 2 or more (N < 2K, or
    groups of POIs too close to be separated leave too few).
    """
    parts = data.vehicles
    if data.count < 2 * parts:
        raise ValueError(f"{data.count} POIs cannot be split among {parts} vehicles (each "
                         "needs 2 or more)")
    groups = separation_groups(data)
    best: Partition | None = None
    starts = []
    firsts = initial_partitions(data, seed) if start is None else [("repaired", start)]
    for name, labels in firsts:
        labels = _group_labels(labels, groups)
        if not _valid(labels, parts):
            continue
        orders = [_quick_order(data, np.flatnonzero(labels == k), seed) for k in range(parts)]
        assignment = assign_parts(data, orders) if start is None else list(range(parts))
        placed = [np.empty(0, dtype=np.intp)] * parts
        for part, vehicle in enumerate(assignment):
            placed[vehicle] = orders[part]
        score = max(proxy_bound(data, order, k) for k, order in enumerate(placed))
        starts.append((score, name, placed))
    if not starts:
        raise ValueError(f"the POIs cannot be split among {parts} vehicles with the discs of "
                         f"each group closer than {data.min_separation_m:g} m kept together")
    separate = data.min_separation_m > 0
    budget = judge_budget(data)
    repaired = []
    starts.sort(key=lambda item: item[0])
    for _, name, placed in starts[:3]:  # conflicts removed first, then scored again
        try:
            orders, groups_now, steps = _separate(data, placed, groups, seed)
        except ValueError:
            continue
        score = max(proxy_bound(data, order, k) for k, order in enumerate(orders))
        repaired.append((score, name, orders, groups_now, steps))
    repaired.sort(key=lambda item: item[0])
    # the two best first partitions are improved (the best alone for large problems)
    for _, name, orders, groups_now, steps in repaired[:2 if data.count <= 300 else 1]:
        try:
            orders, bounds, more = improve_partition(data, orders, groups_now, judge,
                                                     separate=separate, max_judged=budget)
            steps += more
            for _ in range(2):  # better tours of every part, then the search again
                orders = [_quick_order(data, order, seed, kicks_per_node=2.0)
                          for order in orders]
                orders, groups_now, repairs = _separate(data, orders, groups_now, seed)
                orders, bounds, more = improve_partition(data, orders, groups_now, judge,
                                                         separate=separate, max_judged=budget)
                steps += repairs + more
                if not tour_conflicts(data, orders):
                    break
            else:
                continue
        except ValueError:
            continue
        candidate = Partition(tuple(orders), bounds, name, steps)
        if best is None or candidate.bounds.max() < best.bounds.max():
            best = candidate
    if best is None:
        raise ValueError(f"the POIs cannot be split among {parts} vehicles whose tours stay "
                         f"{data.min_separation_m:g} m apart")
    return best


_REPAIR_ROUNDS = 40


def _separate(data: PartitionInput, orders: list[np.ndarray], groups: np.ndarray,
              seed: int) -> tuple[list[np.ndarray], np.ndarray, int]:
    """Glue and move POIs until no two tours conflict (:func:`tour_conflicts`).

    Each conflict's POIs become one group, moved whole to the vehicle holding most of it;
    only the changed vehicles get new tours. Returns the orders, the groups and the number
    of rounds; raises ValueError when conflicts remain or a part falls below 2 POIs.
    """
    parts = len(orders)
    groups = groups.copy()
    orders = list(orders)
    for rounds in range(_REPAIR_ROUNDS):
        conflicts = tour_conflicts(data, orders)
        if not conflicts:
            return orders, groups, rounds
        for members in conflicts:  # one group per conflict, with the groups it touches
            touched = np.isin(groups, groups[list(members)])
            groups[touched] = groups[touched].min()
        labels = np.empty(data.count, dtype=np.intp)
        for k, order in enumerate(orders):
            labels[order] = k
        moved = _group_labels(labels, groups)
        if not _valid(moved, parts):
            raise ValueError("parts too small")
        changed = np.flatnonzero(moved != labels)
        for k in set(labels[changed].tolist()):  # the tours change only where POIs move
            orders[k] = _remove(orders[k], changed)
        for k in set(moved[changed].tolist()):
            orders[k] = _insert(data, orders[k], changed[moved[changed] == k])
    raise ValueError("conflicts remain")
