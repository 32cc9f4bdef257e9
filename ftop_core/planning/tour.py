"""Visitation order and entry/exit geometry of the observation discs (paper Sec. 4.2).

Frames and units: all positions are horizontal ENU coordinates (x = east, y = north) in metres;
angles are in radians; times in seconds; velocities in metres per second.

Two jobs live here:

* :func:`visit_order` -- a closed tour over the POIs' observation discs (the TSP of Sec. 4.2),
  solved by an iterated local search written in plain Python (no TSP library), and
  :func:`exact_tour`, an exact Held-Karp dynamic program for small instances (N <= 13) used as a
  reference.
* :func:`tour_geometry` -- for a given order, the optimal exit point of each disc and entry point
  of the next one (Eq. 20), the interpoint link lengths and travel times (Eq. 21) that make up the
  interpoint segments of the trajectory decomposition (Eq. 22).
* With zones (:mod:`.free_space`): :func:`visit_order_matrix`, the tour over the shortest free
  path lengths (exact up to ``EXACT_MAX_N`` POIs), and :func:`path_tour_geometry`, whose links
  follow the free paths (the same cancellation of the radii holds: a free disc is left and
  entered radially along its path's first and last edge).

Why the TSP is over the centres
-------------------------------
The cost of the link i -> j between two non-overlapping discs (centres c_i, c_j, radii r_i, r_j)
is the distance between their nearest points, ``|c_i - c_j| - r_i - r_j`` (Eq. 20-21 with
``T_{i->j} = cost / v_max``).  Along any closed tour every disc has exactly one incoming and one
outgoing link, so the radii contribute ``-2 * sum(r)`` to the tour cost whatever the order is:

    sum_k (|c_k - c_{k+1}| - r_k - r_{k+1}) = sum_k |c_k - c_{k+1}| - 2 * sum_k r_k.

The order minimising the total interpoint travel time is therefore the Euclidean TSP tour over the
disc centres, which is what :func:`visit_order` solves (the radii are not even needed).
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass

import numpy as np

from .spatial import DENSE_MAX, nearest

__all__ = [
    "TourGeometry",
    "exact_tour",
    "link_times",
    "path_tour_geometry",
    "visit_order_matrix",
    "tour_geometry",
    "tour_length",
    "visit_order",
]

#: Largest instance accepted by :func:`exact_tour` (Held-Karp is O(2^N N^2)).
EXACT_MAX_N = 13
#: Up to this many POIs the local search looks distances up in a matrix (faster; at most
#: ~50 MB as Python floats); above, it computes them from the coordinates (memory O(N)).
MATRIX_MAX = 1200


# ----------------------------------------------------------------------------------------------
# Input handling and small helpers
# ----------------------------------------------------------------------------------------------


def _as_xy(centres_xy: np.ndarray) -> np.ndarray:
    """Return the (N, 2) float array of x-y (ENU, m) centres; an (N, 3) input is projected."""
    pts = np.asarray(centres_xy, dtype=float)
    if pts.ndim != 2 or pts.shape[1] not in (2, 3):
        raise ValueError(f"centres_xy must have shape (N, 2) or (N, 3), got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise ValueError("centres_xy must be finite")
    return pts[:, :2]


def _distance_matrix(pts: np.ndarray) -> np.ndarray:
    """Pairwise Euclidean x-y distances (m), shape (N, N)."""
    diff = pts[:, None, :] - pts[None, :, :]
    return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))


def _canonical(order: list[int] | np.ndarray) -> np.ndarray:
    """Rotate a cyclic order to start at node 0 and orient it so that ``order[1] < order[-1]``."""
    seq = np.asarray(order, dtype=np.intp)
    n = seq.size
    if n == 0:
        return seq
    k = int(np.flatnonzero(seq == 0)[0])
    seq = np.roll(seq, -k)
    if n > 2 and seq[1] > seq[-1]:
        seq = np.concatenate(([0], seq[1:][::-1]))
    return seq


def _check_order(order: np.ndarray, n: int) -> np.ndarray:
    """Validate that ``order`` is a permutation of ``range(n)``; return it as an int array."""
    seq = np.asarray(order)
    if seq.ndim != 1 or seq.size != n:
        raise ValueError(f"order must be a 1-D permutation of {n} indices, got shape {seq.shape}")
    if not np.issubdtype(seq.dtype, np.integer):
        raise ValueError("order must contain integers")
    if not np.array_equal(np.sort(seq), np.arange(n)):
        raise ValueError("order must be a permutation of range(N)")
    return seq.astype(np.intp)


def tour_length(centres_xy: np.ndarray, order: np.ndarray) -> float:
    """Length (m) of the closed tour through the centres in ``order`` (returns to the start).

    This is the centre-to-centre length; the disc-to-disc length of the same tour is this value
    minus ``2 * sum(radii)`` (see the module docstring).  For N = 2 the tour goes there and back.
    """
    pts = _as_xy(centres_xy)
    seq = _check_order(order, pts.shape[0])
    if seq.size < 2:
        return 0.0
    p = pts[seq]
    return float(np.sum(np.linalg.norm(np.roll(p, -1, axis=0) - p, axis=1)))


# ----------------------------------------------------------------------------------------------
# Exact reference: Held-Karp dynamic program
# ----------------------------------------------------------------------------------------------


def exact_tour(centres_xy: np.ndarray) -> tuple[np.ndarray, float]:
    """Optimal closed tour over the centres by the Held-Karp dynamic program.

    Exponential (O(2^N N^2) time, O(2^N N) memory), so limited to N <= ``EXACT_MAX_N``.
    Returns ``(order, length)``: a permutation starting at 0 (oriented as :func:`visit_order`)
    and the tour length in metres.
    """
    pts = _as_xy(centres_xy)
    n = pts.shape[0]
    if n == 0:
        raise ValueError("at least one centre is required")
    if n > EXACT_MAX_N:
        raise ValueError(f"exact_tour is limited to N <= {EXACT_MAX_N}, got {n}")
    if n <= 3:
        order = np.arange(n, dtype=np.intp)
        return order, tour_length(pts, order)
    return _held_karp(_distance_matrix(pts))


def _held_karp(dist: np.ndarray) -> tuple[np.ndarray, float]:
    """Held-Karp over a symmetric (n, n) distance matrix, n >= 4: (canonical order, length)."""
    n = dist.shape[0]
    m = n - 1  # node k (1..n-1) is bit k-1; the tour starts and ends at node 0
    size = 1 << m
    cost = np.full((size, m), np.inf)
    parent = np.full((size, m), -1, dtype=np.intp)
    sub = dist[1:, 1:]  # sub[k, j]: distance between nodes k+1 and j+1
    for j in range(m):
        cost[1 << j, j] = dist[0, j + 1]
    bits = np.arange(m)
    for mask in range(1, size):
        members = bits[(mask >> bits) & 1 == 1]
        if members.size < 2:
            continue
        prev = mask ^ (1 << members)  # for each end node j, the set visited before j
        cand = cost[prev] + sub[:, members].T  # cand[a, k]: ... -> k -> members[a]
        best = np.argmin(cand, axis=1)
        cost[mask, members] = cand[np.arange(members.size), best]
        parent[mask, members] = best
    full = size - 1
    closing = cost[full] + dist[1:, 0]
    last = int(np.argmin(closing))
    length = float(closing[last])
    order = []
    mask = full
    while last >= 0:
        order.append(last + 1)
        prev_last = int(parent[mask, last])
        mask ^= 1 << last
        last = prev_last
    order.append(0)
    return _canonical(order[::-1]), length


# ----------------------------------------------------------------------------------------------
# Heuristic: nearest neighbour + 2-opt/Or-opt local search + iterated local search
# ----------------------------------------------------------------------------------------------


def _nearest_neighbour(pts: np.ndarray) -> list[int]:
    """Nearest-neighbour construction starting at node 0 (ties: the lowest index).

    Exact and near-linear: a k-d tree over the unvisited nodes, rebuilt when half of its nodes
    have been visited, answers "nearest unvisited" with a growing number of neighbours.
    """
    n = pts.shape[0]
    visited = np.zeros(n, dtype=bool)
    tour = [0]
    visited[0] = True
    cur = 0
    if n <= DENSE_MAX:  # a dense row per step is cheaper than building trees
        for _ in range(n - 1):
            diff = pts - pts[cur]
            row = np.where(visited, np.inf, np.sqrt(np.einsum("ij,ij->i", diff, diff)))
            cur = int(np.argmin(row))
            visited[cur] = True
            tour.append(cur)
        return tour
    from scipy.spatial import cKDTree

    alive = np.arange(1, n)
    tree = cKDTree(pts[alive]) if alive.size else None
    stale = 0  # visited nodes still in the tree
    for _ in range(n - 1):
        assert tree is not None
        k = min(8, alive.size)
        while True:
            _, found = tree.query(pts[cur], k=k)
            found = np.atleast_1d(found)
            nodes = alive[found]
            free = nodes[~visited[nodes]]
            if free.size or k >= alive.size:
                break
            k = min(4 * k, alive.size)
        diff = pts[free] - pts[cur]
        dist = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        best = dist.min()
        cur = int(free[dist == best].min())
        visited[cur] = True
        tour.append(cur)
        stale += 1
        if 2 * stale > alive.size and len(tour) < n:
            alive = np.flatnonzero(~visited)
            tree = cKDTree(pts[alive])
            stale = 0
    return tour


class _LocalSearch:
    """Array-based tour with 2-opt and Or-opt moves driven by neighbour lists and a work queue.

    ``t`` is the tour (list of node ids), ``pos[v]`` the position of node v in ``t``; the tour is
    cyclic and its orientation may flip (2-opt reverses the shorter side).  ``length`` tracks the
    tour length (m) incrementally from the move deltas.
    """

    def __init__(self, pts: np.ndarray, neigh: list[list[int]], neigh_d: list[list[float]],
                 tour: list[int], eps: float, matrix: np.ndarray | None = None):
        self.n = len(tour)
        # small tours: distances looked up in a matrix (faster than computing them)
        if matrix is not None:
            self.d = matrix.tolist()
            self._try_two_opt = self._two_opt_matrix  # type: ignore[method-assign]
            self._try_or_opt = self._or_opt_matrix  # type: ignore[method-assign]
        xs, ys = pts[:, 0].tolist(), pts[:, 1].tolist()
        sqrt = math.sqrt

        def dist(a: int, b: int) -> float:  # as numpy's sqrt(dx * dx + dy * dy)
            dx = xs[a] - xs[b]
            dy = ys[a] - ys[b]
            return sqrt(dx * dx + dy * dy)

        self.dist = dist
        self.xs, self.ys = xs, ys
        self.neigh = neigh
        self.neigh_d = neigh_d
        self.t = list(tour)
        self.pos = [0] * self.n
        for i, v in enumerate(self.t):
            self.pos[v] = i
        self.eps = eps
        succ = self.t[1:] + self.t[:1]
        self.length = float(sum(dist(a, b) for a, b in zip(self.t, succ, strict=True)))
        self.queue: deque[int] = deque()
        self.queued = [False] * self.n
        # (position, previous node) of every write since the last mark, to undo a kick cheaply
        self.journal: list[int] | None = None

    def undo(self) -> None:
        """Restore the tour as it was when ``journal`` was started (newest write first)."""
        journal, t, pos = self.journal, self.t, self.pos
        assert journal is not None
        for k in range(len(journal) - 2, -1, -2):
            t[journal[k]] = journal[k + 1]
        for k in range(0, len(journal), 2):
            p = journal[k]
            pos[t[p]] = p

    # -- primitive operations ------------------------------------------------------------------

    def push(self, *nodes: int) -> None:
        """Mark nodes as worth re-examining (don't-look bits reset)."""
        queued, queue = self.queued, self.queue
        for v in nodes:
            if not queued[v]:
                queued[v] = True
                queue.append(v)

    def _reverse(self, i: int, j: int) -> None:
        """Reverse the forward path from position i to position j (inclusive, cyclic).

        Reversing the complementary path gives the same cyclic tour (opposite orientation), so
        the shorter of the two is reversed.
        """
        n, t, pos = self.n, self.t, self.pos
        span = (j - i) % n + 1
        if 2 * span > n:
            i, j = (j + 1) % n, (i - 1) % n
            span = n - span
        journal = self.journal
        for _ in range(span // 2):
            a = t[i]
            b = t[j]
            if journal is not None:
                journal.extend((i, a, j, b))
            t[i] = b
            pos[b] = i
            t[j] = a
            pos[a] = j
            i += 1
            if i == n:
                i = 0
            j -= 1
            if j < 0:
                j = n - 1

    def _move_segment(self, start: int, seg_len: int, after: int, rev: bool) -> None:
        """Move the segment at positions start..start+seg_len-1 between ``after`` and its successor.

        ``rev`` inserts the segment reversed.  Only the shorter stretch between the segment and
        the insertion point is rewritten.
        """
        n, t, pos = self.n, self.t, self.pos
        seg = [t[(start + k) % n] for k in range(seg_len)]
        if rev:
            seg.reverse()
        nxt_pos = (start + seg_len) % n
        m_fwd = (pos[after] - nxt_pos) % n + 1  # nodes from the segment's successor to `after`
        m_bwd = n - seg_len - m_fwd  # nodes from after's successor to the segment's predecessor
        if m_fwd <= m_bwd:
            first = start
            vals = [t[(nxt_pos + k) % n] for k in range(m_fwd)] + seg
        else:
            first = (pos[after] + 1) % n
            vals = seg + [t[(first + k) % n] for k in range(m_bwd)]
        p = first
        journal = self.journal
        for v in vals:
            if journal is not None:
                journal.extend((p, t[p]))
            t[p] = v
            pos[v] = p
            p += 1
            if p == n:
                p = 0

    # -- improvement ---------------------------------------------------------------------------

    def _try_two_opt(self, a: int) -> bool:
        """First improving 2-opt move adding an edge from ``a`` to one of its neighbours."""
        # distances are written out (no calls): this is the hot loop of the tour heuristic
        n, t, pos, eps = self.n, self.t, self.pos, self.eps
        xs, ys, sqrt = self.xs, self.ys, math.sqrt
        near, near_d = self.neigh[a], self.neigh_d[a]
        xa, ya = xs[a], ys[a]
        pa_ = pos[a]
        # successor direction: (a, sa), (c, sc) -> (a, c), (sa, sc)
        sa = t[(pa_ + 1) % n]
        dx, dy = xa - xs[sa], ya - ys[sa]
        d_a_sa = sqrt(dx * dx + dy * dy)
        for c, dac in zip(near, near_d, strict=True):
            if dac >= d_a_sa - eps:
                break
            sc = t[(pos[c] + 1) % n]
            if c == sa or sc == a:
                continue
            dx, dy = xs[sa] - xs[sc], ys[sa] - ys[sc]
            ex, ey = xs[c] - xs[sc], ys[c] - ys[sc]
            delta = dac + sqrt(dx * dx + dy * dy) - d_a_sa - sqrt(ex * ex + ey * ey)
            if delta < -eps:
                self._reverse(pos[sa], pos[c])
                self.length += delta
                self.push(a, sa, c, sc)
                return True
        # predecessor direction: (pa, a), (pc, c) -> (a, c), (pa, pc)
        pa = t[pa_ - 1]
        dx, dy = xa - xs[pa], ya - ys[pa]
        d_a_pa = sqrt(dx * dx + dy * dy)
        for c, dac in zip(near, near_d, strict=True):
            if dac >= d_a_pa - eps:
                break
            pc = t[pos[c] - 1]
            if c == pa or pc == a:
                continue
            dx, dy = xs[pa] - xs[pc], ys[pa] - ys[pc]
            ex, ey = xs[c] - xs[pc], ys[c] - ys[pc]
            delta = dac + sqrt(dx * dx + dy * dy) - d_a_pa - sqrt(ex * ex + ey * ey)
            if delta < -eps:
                self._reverse(pos[c], pos[pa])
                self.length += delta
                self.push(a, pa, c, pc)
                return True
        return False

    def _try_or_opt(self, a: int) -> bool:
        """First improving Or-opt move of a segment of 1-3 nodes with ``a`` at one end."""
        n, t, pos, eps = self.n, self.t, self.pos, self.eps
        xs, ys, sqrt = self.xs, self.ys, math.sqrt
        for seg_len in (1, 2, 3):
            if n < seg_len + 3:
                break
            starts = (pos[a],) if seg_len == 1 else (pos[a], (pos[a] - seg_len + 1) % n)
            for start in starts:
                f = t[start]
                last = t[(start + seg_len - 1) % n]
                p = t[start - 1]
                nx = t[(start + seg_len) % n]
                xp, yp, xn, yn = xs[p], ys[p], xs[nx], ys[nx]
                dx, dy = xp - xs[f], yp - ys[f]
                ex, ey = xs[last] - xn, ys[last] - yn
                fx, fy = xp - xn, yp - yn
                # saved by removing the segment
                gain = (sqrt(dx * dx + dy * dy) + sqrt(ex * ex + ey * ey)
                        - sqrt(fx * fx + fy * fy))
                if gain <= eps:
                    continue
                for x, other in ((f, last), (last, f)):
                    xo, yo = xs[other], ys[other]
                    for c, dxc in zip(self.neigh[x], self.neigh_d[x], strict=True):
                        if dxc >= gain:
                            break
                        pc_ = pos[c]
                        if (pc_ - start) % n < seg_len:
                            continue  # c inside the segment
                        sc = t[(pc_ + 1) % n]
                        prc = t[pc_ - 1]
                        xc, yc = xs[c], ys[c]
                        for e in (sc, prc):
                            if (pos[e] - start) % n < seg_len:
                                continue
                            xe, ye = xs[e], ys[e]
                            dx, dy = xo - xe, yo - ye
                            ex, ey = xc - xe, yc - ye
                            delta = dxc + sqrt(dx * dx + dy * dy) - sqrt(ex * ex + ey * ey) - gain
                            if delta < -eps:
                                # final order: c, x..other, sc   or   prc, other..x, c
                                if e == sc:
                                    after, head = c, x
                                else:
                                    after, head = prc, other
                                self._move_segment(start, seg_len, after, head != f)
                                self.length += delta
                                self.push(p, nx, f, last, c, e)
                                return True
        return False

    def _two_opt_matrix(self, a: int) -> bool:
        """As :meth:`_try_two_opt`, with distances from the matrix (small tours)."""
        n, t, pos, d, eps = self.n, self.t, self.pos, self.d, self.eps
        da = d[a]
        pa_ = pos[a]
        # successor direction: (a, sa), (c, sc) -> (a, c), (sa, sc)
        sa = t[(pa_ + 1) % n]
        d_a_sa = da[sa]
        for c in self.neigh[a]:
            dac = da[c]
            if dac >= d_a_sa - eps:
                break
            sc = t[(pos[c] + 1) % n]
            if c == sa or sc == a:
                continue
            delta = dac + d[sa][sc] - d_a_sa - d[c][sc]
            if delta < -eps:
                self._reverse(pos[sa], pos[c])
                self.length += delta
                self.push(a, sa, c, sc)
                return True
        # predecessor direction: (pa, a), (pc, c) -> (a, c), (pa, pc)
        pa = t[pa_ - 1]
        d_a_pa = da[pa]
        for c in self.neigh[a]:
            dac = da[c]
            if dac >= d_a_pa - eps:
                break
            pc = t[pos[c] - 1]
            if c == pa or pc == a:
                continue
            delta = dac + d[pa][pc] - d_a_pa - d[c][pc]
            if delta < -eps:
                self._reverse(pos[c], pos[pa])
                self.length += delta
                self.push(a, pa, c, pc)
                return True
        return False

    def _or_opt_matrix(self, a: int) -> bool:
        """As :meth:`_try_or_opt`, with distances from the matrix (small tours)."""
        n, t, pos, d, eps = self.n, self.t, self.pos, self.d, self.eps
        for seg_len in (1, 2, 3):
            if n < seg_len + 3:
                break
            starts = (pos[a],) if seg_len == 1 else (pos[a], (pos[a] - seg_len + 1) % n)
            for start in starts:
                f = t[start]
                last = t[(start + seg_len - 1) % n]
                p = t[start - 1]
                nx = t[(start + seg_len) % n]
                gain = d[p][f] + d[last][nx] - d[p][nx]  # saved by removing the segment
                if gain <= eps:
                    continue
                for x, other in ((f, last), (last, f)):
                    dx = d[x]
                    for c in self.neigh[x]:
                        dxc = dx[c]
                        if dxc >= gain:
                            break
                        pc_ = pos[c]
                        if (pc_ - start) % n < seg_len:
                            continue  # c inside the segment
                        sc = t[(pc_ + 1) % n]
                        prc = t[pc_ - 1]
                        for e in (sc, prc):
                            if (pos[e] - start) % n < seg_len:
                                continue
                            delta = dxc + d[other][e] - d[c][e] - gain
                            if delta < -eps:
                                # final order: c, x..other, sc   or   prc, other..x, c
                                if e == sc:
                                    after, head = c, x
                                else:
                                    after, head = prc, other
                                self._move_segment(start, seg_len, after, head != f)
                                self.length += delta
                                self.push(p, nx, f, last, c, e)
                                return True
        return False

    def run(self, tick: Callable[[], None] | None = None) -> None:
        """Apply improving moves until no queued node yields one (a local optimum).

        ``tick`` (no arguments) is called every 2000 examined nodes (it may raise).
        """
        queue, queued = self.queue, self.queued
        two_opt, or_opt = self._try_two_opt, self._try_or_opt
        examined = 0
        while queue:
            a = queue.popleft()
            queued[a] = False
            if not two_opt(a):
                or_opt(a)
            examined += 1
            if tick is not None and examined % 2000 == 0:
                tick()

    # -- perturbation --------------------------------------------------------------------------

    def segment_swap(self, start: int, len_b: int, len_c: int) -> None:
        """Double-bridge kick restricted to a stretch: ``A B C D -> A C B D``.

        B occupies positions start..start+len_b-1 and C the following len_c positions (cyclic).
        """
        n, t, pos, d = self.n, self.t, self.pos, self.dist
        idx = [(start + k) % n for k in range(len_b + len_c)]
        if self.journal is not None:
            for i in idx:
                self.journal.extend((i, t[i]))
        vals = [t[i] for i in idx]
        a = t[start - 1]
        dd = t[(start + len_b + len_c) % n]
        b1, b2 = vals[0], vals[len_b - 1]
        c1, c2 = vals[len_b], vals[-1]
        new = vals[len_b:] + vals[:len_b]
        for i, v in zip(idx, new, strict=True):
            t[i] = v
            pos[v] = i
        self.length += (d(a, c1) + d(c2, b1) + d(b2, dd)) - (d(a, b1) + d(b2, c1) + d(c2, dd))
        self.push(a, b1, b2, c1, c2, dd)


def visit_order(
    centres_xy: np.ndarray,
    seed: int = 0,
    kicks_per_node: float = 8.0,
    min_kicks: int = 100,
    max_kicks: int | None = None,
    neighbours: int = 8,
    max_segment: int = 50,
    accept_slack: float = 0.1,
    progress: Callable[[float], None] | None = None,
    map_parts: Callable[[Callable[[_PartJob], list[int]], list[_PartJob]],
                        Iterable[list[int]]] | None = None,
) -> np.ndarray:
    """Visitation order of the POIs: a short closed tour over the disc centres (Sec. 4.2).

    The interpoint cost of link i -> j is ``|c_i - c_j| - r_i - r_j`` (Eq. 20-21) and the radii
    add up to the constant ``2 * sum(r)`` along any closed tour, so minimising the total
    interpoint travel time is exactly the Euclidean TSP over the centres (module docstring); the
    radii are therefore not an input.

    Method: nearest-neighbour construction, then 2-opt + Or-opt (segments of 1-3 nodes, both
    orientations) local search on ``neighbours``-nearest candidate lists with a work queue
    (don't-look bits), wrapped in an iterated local search: each iteration applies a local
    double-bridge kick (swap of two adjacent random segments of at most ``max_segment`` nodes),
    re-optimises around the kick and continues from the result unless it is longer than the
    current tour by more than ``accept_slack`` times the mean edge length (threshold acceptance;
    the best tour seen is returned).  The number of kicks
    is ``max(min_kicks, kicks_per_node * N)`` capped by ``max_kicks``.  The result depends only on
    the inputs and ``seed`` (``numpy.random.default_rng(seed)``), never on timing.

    Args:
        centres_xy: (N, 2) disc centres, x-y ENU in metres ((N, 3) input is projected to x-y).
        seed: seed of the kick generator.
        kicks_per_node: iterated-local-search budget per POI.
        min_kicks: lower bound on the number of kicks (small instances).
        max_kicks: optional upper bound on the number of kicks.
        neighbours: candidate-list size for the local search.
        max_segment: largest segment length used by the kicks.
        accept_slack: threshold-acceptance slack as a fraction of the mean edge length
            (0 = accept only tours that are not longer).
        progress: called with the fraction of kicks done every 256 kicks (it may raise).
        map_parts: from SPLIT_MIN POIs the kicks run on consecutive parts of the tour (at
            most MATRIX_MAX POIs each) as paths with fixed ends, in two rounds with the seams
            moved by half a part; ``map_parts(function, jobs)`` yields ``function(job)`` for
            every job in order, e.g. from worker processes (default: one after the other
            here, same result).

    Memory and time are near-linear in N: neighbour lists from a k-d tree, distances computed
    when needed (no N x N matrix; a matrix per part of at most MATRIX_MAX POIs), a journal to
    undo a rejected kick.

    Returns:
        (N,) permutation of ``range(N)`` starting at 0 and oriented so that
        ``order[1] < order[-1]``.  For N = 2 the tour is ``[0, 1]`` (there and back).
    """
    pts = _as_xy(centres_xy)
    n = pts.shape[0]
    if n == 0:
        raise ValueError("at least one centre is required")
    if n <= 3:
        return np.arange(n, dtype=np.intp)
    near, near_d = _neighbour_lists(pts, neighbours)
    extent = float(np.max(np.ptp(pts, axis=0)))
    eps = 1e-10 * max(1.0, extent)

    matrix = _distance_matrix(pts) if n <= MATRIX_MAX else None
    ls = _LocalSearch(pts, near, near_d, _nearest_neighbour(pts), eps, matrix)
    ls.push(*range(n))
    ls.run(None if progress is None else lambda: progress(0.0))

    n_kicks = max(int(min_kicks), int(round(kicks_per_node * n)))
    if max_kicks is not None:
        n_kicks = min(n_kicks, int(max_kicks))
    if n < SPLIT_MIN:
        rng = np.random.default_rng(seed)
        return _canonical(_kicks(ls, n_kicks, rng, max_segment, accept_slack, progress))
    # consecutive parts of the tour, each a path with fixed ends improved on its own (with
    # its own distance matrix), then joined; twice, the second time with the seams moved by
    # half a part, half of the kicks each time
    count = -(-n // MATRIX_MAX)
    joined = ls.t
    for round_ in range(2):
        shift = 0 if round_ == 0 else round(n / count / 2)
        tour = joined[shift:] + joined[:shift]
        bounds = [round(k * n / count) for k in range(count + 1)]
        stretches = [tour[bounds[k]:bounds[k + 1]] for k in range(count)]
        jobs = [(pts[stretch], (seed, round_, k), round(n_kicks * len(stretch) / n / 2),
                 neighbours, max_segment, accept_slack) for k, stretch in enumerate(stretches)]
        if map_parts is None:
            def each(k: int, round_: int = round_) -> Callable[[float], None] | None:
                if progress is None:
                    return None
                return lambda fraction: progress((round_ * count + k + fraction) / (2 * count))
            paths = [_improve_part(job, each(k)) for k, job in enumerate(jobs)]
        else:
            paths = []
            for path in map_parts(_improve_part, jobs):
                paths.append(path)
                if progress is not None:
                    progress((round_ * count + len(paths)) / (2 * count))
        joined = [stretch[i] for stretch, path in zip(stretches, paths, strict=True)
                  for i in path]
    ls = _LocalSearch(pts, near, near_d, joined, eps, matrix)
    ls.push(*range(n))
    ls.run(None if progress is None else lambda: progress(1.0))
    return _canonical(ls.t)


#: From this many POIs the kicks of :func:`visit_order` run on consecutive parts of the
#: locally optimal tour (at most MATRIX_MAX POIs each) separately, as paths with fixed ends
#: (``map_parts`` may run them in several processes); a local search of the whole tour joins
#: them. Either way the tour depends only on the inputs and the seed.
SPLIT_MIN = 2000

#: A part's job: its points in path order, seed, kicks, neighbours, max_segment, accept_slack.
_PartJob = tuple[np.ndarray, tuple[int, ...], int, int, int, float]


def _neighbour_lists(pts: np.ndarray, neighbours: int) -> tuple[list, list]:
    """The ``neighbours`` nearest other points of every point and their distances, nearest first."""
    k = min(neighbours, pts.shape[0] - 1)
    near = nearest(pts, k)
    diff = pts[near] - pts[:, None, :]
    near_d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
    order = np.argsort(near_d, axis=1, kind="stable")
    near = np.take_along_axis(near, order, axis=1)
    near_d = np.take_along_axis(near_d, order, axis=1)
    return near.tolist(), near_d.tolist()


def _improve_part(job: _PartJob, progress: Callable[[float], None] | None = None) -> list[int]:
    """A part of the tour improved as a path from its first to its last point (fixed ends).

    The path is searched as a cycle whose closing edge (last -> first) has a distance of
    ``-inf`` in the part's matrix: no move removes it, and no kick cuts it. Returns the
    visiting order of the job's points, from 0 to the last one.
    """
    pts, seed, n_kicks, neighbours, max_segment, accept_slack = job
    m = pts.shape[0]
    if m > MATRIX_MAX:
        raise ValueError(f"a part has at most {MATRIX_MAX} points, got {m}")
    near, near_d = _neighbour_lists(pts, neighbours)
    eps = 1e-10 * max(1.0, float(np.max(np.ptp(pts, axis=0))))
    ls = _LocalSearch(pts, near, near_d, list(range(m)), eps, _distance_matrix(pts))
    ls.d[m - 1][0] = ls.d[0][m - 1] = -math.inf
    cycle = _kicks(ls, n_kicks, np.random.default_rng(list(seed)), max_segment, accept_slack,
                   progress, keep=(m - 1, 0))
    first = cycle.index(0)
    path = cycle[first:] + cycle[:first]
    if path[-1] != m - 1:  # the closing edge follows 0: the path runs the other way round
        path = path[:1] + path[:0:-1]
    if path[-1] != m - 1:
        raise AssertionError("the closing edge of a part was removed")
    return path


def _kicks(ls: _LocalSearch, n_kicks: int, rng: np.random.Generator, max_segment: int,
           accept_slack: float, progress: Callable[[float], None] | None,
           keep: tuple[int, int] | None = None) -> list[int]:
    """The iterated local search of :func:`visit_order` from ``ls``'s tour; the best tour.

    ``keep`` = (u, v): kicks that would cut the edge u - v are skipped (the caller gives it
    distance -inf in the matrix, so no move of the local search removes it).
    """
    n, t, eps = ls.n, ls.t, ls.eps
    seg_max = max(1, min(int(max_segment), (n - 2) // 2))
    starts = rng.integers(0, n, size=n_kicks).tolist()
    lens_b = rng.integers(1, seg_max + 1, size=n_kicks).tolist()
    lens_c = rng.integers(1, seg_max + 1, size=n_kicks).tolist()
    best_t, best_len = t[:], ls.length
    slack = float(accept_slack) * ls.length / n  # fraction of the mean edge length (m)
    small = n <= MATRIX_MAX  # small tours: copying the tour is cheaper than a journal
    pos = ls.pos

    for kick, (start, len_b, len_c) in enumerate(zip(starts, lens_b, lens_c, strict=True)):
        if progress is not None and kick % 256 == 0:
            progress(kick / n_kicks)
        if keep is not None:
            u, v = keep
            left = pos[u] if t[(pos[u] + 1) % n] == v else pos[v]  # the kept edge's left end
            if (left - start + 1) % n in (0, len_b, len_b + len_c):
                continue  # the kick cuts the edges leaving positions start - 1 + these
        saved_len = ls.length
        if small:
            saved_t, saved_pos = t[:], pos[:]
        else:
            ls.journal = []
        ls.segment_swap(start, len_b, len_c)
        ls.run()
        if ls.length < best_len - eps:
            best_t, best_len = t[:], ls.length
        elif ls.length > saved_len + eps + slack:
            if small:
                t[:] = saved_t
                pos[:] = saved_pos
            else:
                ls.undo()
            ls.length = saved_len
        ls.journal = None
    return best_t


# ----------------------------------------------------------------------------------------------
# Entry / exit geometry (Eq. 20-22)
# ----------------------------------------------------------------------------------------------


@dataclass
class TourGeometry:
    """Entry/exit points of every observation disc for a given visitation order (Eq. 20-22).

    All arrays are in visit order: row k refers to region ``order[k]``.  Link k is the straight
    interpoint segment from region k's exit point to region (k+1) mod N's entry point, flown at
    constant velocity ``v_max * exit_direction[k]`` with zero acceleration (Eq. 21-22).
    Positions are x-y ENU in metres, angles in radians.

    Attributes:
        order: (N,) POI indices in visit order.
        centres: (N, 2) disc centres in visit order (m).
        radii: (N,) disc radii in visit order (m).
        entry: (N, 2) entry point s_k^in on the circle of region k (m).
        exit: (N, 2) exit point s_k^out on the circle of region k (m).
        entry_direction: (N, 2) unit flight direction when entering region k, i.e. the direction
            of link k-1 (from the previous centre towards c_k).
        exit_direction: (N, 2) unit flight direction when leaving region k, i.e. the direction of
            link k (from c_k towards the next centre).
        link_length: (N,) length of link k, ``|c_{k+1} - c_k| - r_k - r_{k+1}`` (m).
        turn_angle: (N,) unsigned angle in [0, pi] between entry and exit directions of region k
            (0 = straight through, pi = the vehicle turns back, as for N = 2).
        turn_angle_signed: (N,) the same angle signed in (-pi, pi], positive counter-clockwise
            (a left turn in ENU).
    """

    order: np.ndarray
    centres: np.ndarray
    radii: np.ndarray
    entry: np.ndarray
    exit: np.ndarray
    entry_direction: np.ndarray
    exit_direction: np.ndarray
    link_length: np.ndarray
    turn_angle: np.ndarray
    turn_angle_signed: np.ndarray
    #: Zones only: link k's free polyline from exit[k] to entry[k + 1] ((m, 2), m) when it
    #: bends around a zone, None when it is straight; empty without zones.
    links: tuple[np.ndarray | None, ...] = ()

    @property
    def n(self) -> int:
        """Number of regions in the tour."""
        return int(self.order.size)


def tour_geometry(centres_xy: np.ndarray, radii: np.ndarray, order: np.ndarray) -> TourGeometry:
    """Optimal exit/entry points and links of the closed tour ``order`` (Eq. 20-22).

    For each consecutive pair i -> j (cyclic, j = i + 1 mod N) with unit vector
    ``u = (c_j - c_i) / |c_j - c_i|``, the nearest points of the two discs solve Eq. 20:
    ``s_i^out = c_i + r_i u`` and ``s_j^in = c_j - r_j u``; they are unique and the segment
    between them is the direct centre-to-centre path.  The link length is
    ``|c_j - c_i| - r_i - r_j``.

    For N = 2 both links lie on the same line, so each region is entered and left at the same
    point (the vehicle turns back: ``entry == exit`` and the turn angle is pi).

    Args:
        centres_xy: (N, 2) disc centres, x-y ENU in metres ((N, 3) input is projected to x-y).
        radii: (N,) or scalar observation-disc radii (m), non-negative.
        order: (N,) permutation of ``range(N)`` (e.g. from :func:`visit_order`), N >= 2.

    Raises:
        ValueError: on bad shapes, N < 2, negative radii, or overlapping consecutive discs
            (Eq. 20 assumes disjoint regions; touching discs give a zero-length link).
    """
    pts = _as_xy(centres_xy)
    n = pts.shape[0]
    if n < 2:
        raise ValueError("a tour geometry needs at least two regions")
    seq = _check_order(order, n)
    rad = np.broadcast_to(np.asarray(radii, dtype=float), (n,)).copy()
    if np.any(~np.isfinite(rad)) or np.any(rad < 0):
        raise ValueError("radii must be finite and non-negative")
    c = pts[seq]
    r = rad[seq]
    c_next = np.roll(c, -1, axis=0)
    r_next = np.roll(r, -1)
    delta = c_next - c
    centre_dist = np.linalg.norm(delta, axis=1)
    link = centre_dist - r - r_next
    scale = max(1.0, float(np.max(centre_dist)))
    if np.any(centre_dist <= 0.0) or np.any(link < -1e-9 * scale):
        bad = int(np.argmin(link))
        raise ValueError(
            f"discs {seq[bad]} and {seq[(bad + 1) % n]} overlap "
            f"(centre distance {centre_dist[bad]:.6g} m, radii {r[bad]:.6g} + {r_next[bad]:.6g} m)"
        )
    link = np.maximum(link, 0.0)
    u = delta / centre_dist[:, None]  # u[k]: direction of link k (region k -> region k+1)
    u_in = np.roll(u, 1, axis=0)  # direction of link k-1, i.e. entering region k
    exit_pts = c + r[:, None] * u
    entry_pts = c - r[:, None] * u_in
    cross = u_in[:, 0] * u[:, 1] - u_in[:, 1] * u[:, 0]
    dot = np.sum(u_in * u, axis=1)
    signed = np.arctan2(cross, dot)
    signed = np.where(signed <= -math.pi, math.pi, signed)
    return TourGeometry(
        order=seq,
        centres=c,
        radii=r,
        entry=entry_pts,
        exit=exit_pts,
        entry_direction=u_in,
        exit_direction=u,
        link_length=link,
        turn_angle=np.abs(signed),
        turn_angle_signed=signed,
    )


def link_times(geometry: TourGeometry, v_max: float) -> np.ndarray:
    """Interpoint travel times T_{k->k+1} = link_length[k] / v_max (s), Eq. 21.

    Args:
        geometry: result of :func:`tour_geometry`.
        v_max: maximum (cruise) speed in m/s, > 0.
    """
    if not (v_max > 0.0 and math.isfinite(v_max)):
        raise ValueError(f"v_max must be a positive finite speed, got {v_max}")
    return np.asarray(geometry.link_length, dtype=float) / float(v_max)


# ----------------------------------------------------------------------------------------------
# Tours over a distance matrix (shortest paths around zones)
# ----------------------------------------------------------------------------------------------


def _matrix_tour_length(dist: list[list[float]], tour: list[int]) -> float:
    return float(sum(dist[a][b] for a, b in zip(tour, tour[1:] + tour[:1], strict=True)))


def _matrix_local_search(dist: list[list[float]], tour: list[int], eps: float) -> list[int]:
    """2-opt and Or-opt (segments of 1-3) to a local optimum, first improvement, O(n^2) a pass."""
    n = len(tour)
    d = dist
    improved = True
    while improved:
        improved = False
        for i in range(n - 1):
            for j in range(i + 2, n if i > 0 else n - 1):
                a, b, c, e = tour[i], tour[i + 1], tour[j], tour[(j + 1) % n]
                if d[a][c] + d[b][e] < d[a][b] + d[c][e] - eps:
                    tour[i + 1:j + 1] = tour[i + 1:j + 1][::-1]
                    improved = True
        for length in (1, 2, 3):
            for i in range(n):
                if n < length + 3:
                    break
                seg = [tour[(i + k) % n] for k in range(length)]
                prev, nxt = tour[i - 1], tour[(i + length) % n]
                gain = d[prev][seg[0]] + d[seg[-1]][nxt] - d[prev][nxt]
                rest = [v for v in tour if v not in seg]
                for k in range(len(rest)):
                    u, w = rest[k], rest[(k + 1) % len(rest)]
                    for piece in (seg, seg[::-1]):
                        cost = d[u][piece[0]] + d[piece[-1]][w] - d[u][w]
                        if cost < gain - eps:
                            tour[:] = rest[:k + 1] + piece + rest[k + 1:]
                            improved = True
                            break
                    else:
                        continue
                    break
    return tour


def visit_order_matrix(distance: np.ndarray, seed: int = 0, kicks: int | None = None,
                       start: np.ndarray | None = None) -> np.ndarray:
    """A short closed tour for a symmetric (N, N) distance matrix (m), e.g. around zones.

    Up to ``EXACT_MAX_N`` POIs the exact Held-Karp tour; above, from ``start`` (e.g. the
    Euclidean tour of :func:`visit_order`, which zones only bend) or nearest neighbour, 2-opt
    and Or-opt, iterated with double-bridge kicks (``kicks``, default 20 up to 50 POIs, none above:
    each is a full local search in plain Python; the best tour is kept). Deterministic for a
    given ``seed``. Returns a permutation starting at 0 oriented as :func:`visit_order`.
    """
    dist = np.asarray(distance, dtype=float)
    n = dist.shape[0]
    if dist.shape != (n, n) or n == 0:
        raise ValueError(f"distance must be a square matrix, got {dist.shape}")
    if not np.all(np.isfinite(dist)):
        raise ValueError("distance must be finite (every pair connected)")
    if n <= 3:
        return np.arange(n, dtype=np.intp)
    if n <= EXACT_MAX_N:
        return _held_karp(dist)[0]
    eps = 1e-10 * max(1.0, float(dist.max()))
    if start is not None:
        tour = [int(v) for v in _check_order(start, n)]
    else:
        tour = [0]
        left = set(range(1, n))
        while left:
            here = tour[-1]
            nxt = min(left, key=lambda v: (dist[here, v], v))
            tour.append(nxt)
            left.remove(nxt)
    dist = dist.tolist()  # type: ignore[assignment]  # lists: faster element access
    tour = _matrix_local_search(dist, tour, eps)
    best, best_length = tour[:], _matrix_tour_length(dist, tour)
    rng = np.random.default_rng(seed)
    for _ in range((20 if n <= 50 else 0) if kicks is None else kicks):
        cut = np.sort(rng.choice(np.arange(1, n), size=3, replace=False))
        p1, p2, p3 = (int(c) for c in cut)
        trial = best[:p1] + best[p2:p3] + best[p1:p2] + best[p3:]
        trial = _matrix_local_search(dist, trial, eps)
        length = _matrix_tour_length(dist, trial)
        if length < best_length - eps:
            best, best_length = trial, length
    return _canonical(best)


def path_tour_geometry(centres_xy: np.ndarray, radii: np.ndarray, order: np.ndarray,
                       paths: list[list[np.ndarray | None]]) -> TourGeometry:
    """:func:`tour_geometry` with links along free paths (zones) instead of straight lines.

    ``paths[i][j]``: the free polyline ((m, 2), m) from centre i to centre j (problem order).
    Region k is left along the first edge of its path to the next region, at distance
    ``radii[k]`` from its centre (the first edge is at least that long: the disc is free and
    its path's vertices lie on obstacles), and entered along the last edge of the path from
    the previous region. ``links[k]`` is the polyline between, or None when it is straight.
    """
    pts = _as_xy(centres_xy)
    n = pts.shape[0]
    seq = _check_order(order, n)
    rad = np.broadcast_to(np.asarray(radii, dtype=float), (n,)).copy()
    c, r = pts[seq], rad[seq]
    exit_pts, entry_pts = np.empty((n, 2)), np.empty((n, 2))
    u_out, u_in = np.empty((n, 2)), np.empty((n, 2))
    link = np.empty(n)
    links: list[np.ndarray | None] = []
    for k in range(n):
        a, b = int(seq[k]), int(seq[(k + 1) % n])
        line = paths[a][b]
        if line is None:
            raise ValueError(f"no free path between regions {a} and {b}")
        first = line[1] - line[0]
        last = line[-1] - line[-2]
        first /= np.linalg.norm(first)
        last /= np.linalg.norm(last)
        start = c[k] + r[k] * first
        end = c[(k + 1) % n] - r[(k + 1) % n] * last
        exit_pts[k], entry_pts[(k + 1) % n] = start, end
        u_out[k], u_in[(k + 1) % n] = first, last
        total = float(np.sum(np.linalg.norm(np.diff(line, axis=0), axis=1)))
        link[k] = max(0.0, total - r[k] - r[(k + 1) % n])
        links.append(None if line.shape[0] == 2 else
                     np.concatenate([start[None], line[1:-1], end[None]]))
    cross = u_in[:, 0] * u_out[:, 1] - u_in[:, 1] * u_out[:, 0]
    signed = np.arctan2(cross, np.sum(u_in * u_out, axis=1))
    signed = np.where(signed <= -math.pi, math.pi, signed)
    return TourGeometry(order=seq, centres=c, radii=r, entry=entry_pts, exit=exit_pts,
                        entry_direction=u_in, exit_direction=u_out, link_length=link,
                        turn_angle=np.abs(signed), turn_angle_signed=signed,
                        links=tuple(links))
