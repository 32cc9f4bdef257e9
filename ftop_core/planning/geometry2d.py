"""Plane geometry of zones: polygons, inflation, segment tests and separating half-planes.

Points are x-y metres in the problem's ENU frame (x east, y north), arrays of shape (n, 2).
Polygons are (n, 2) vertex arrays without a repeated first vertex. Convex polygons used for
planning are counter-clockwise. A half-plane is ``normal . x <= offset`` with a unit normal.
Pure functions of numpy arrays; no solver, no state.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "circle_polygon",
    "convex_hull",
    "distance_to_convex",
    "distance_to_segments",
    "first_self_intersection",
    "halfplanes",
    "inflate_convex",
    "point_in_polygon",
    "segments_cross_convex",
    "separating_halfplane",
    "signed_area",
    "triangulate",
]

#: Sides of the polygons that stand for discs around vertices (inflation, circle zones).
DISC_SIDES = 8


def signed_area(polygon: np.ndarray) -> float:
    """Area (m^2) of a simple polygon, positive when its vertices run counter-clockwise."""
    p = np.asarray(polygon, dtype=float)
    q = np.roll(p, -1, axis=0)
    return 0.5 * float(np.sum(p[:, 0] * q[:, 1] - q[:, 0] * p[:, 1]))


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (
        b[..., 0] - o[..., 0])


def first_self_intersection(polygon: np.ndarray) -> tuple[int, int, np.ndarray] | None:
    """The first pair of edges (i < j) of a closed polygon that meet, and where; None if simple.

    Edge i runs from vertex i to vertex i + 1 (cyclic). Adjacent edges may share their common
    vertex only (a fold back along the same line counts as meeting); other edges must not
    touch at all. Brute force over all pairs (O(n^2), polygons of a few hundred vertices).
    """
    p = np.asarray(polygon, dtype=float)
    n = p.shape[0]
    a, b = p, np.roll(p, -1, axis=0)
    scale = max(1.0, float(np.max(np.abs(p))))
    eps = 1e-12 * scale * scale
    for i in range(n):
        for j in range(i + 1, n):
            adjacent = j == i + 1 or (i == 0 and j == n - 1)
            point = _segments_meet(a[i], b[i], a[j], b[j], eps)
            if point is None:
                continue
            if adjacent:
                shared = b[i] if j == i + 1 else a[i]
                # only the shared vertex: fine; a collinear overlap is a fold
                d1, d2 = b[i] - a[i], b[j] - a[j]
                collinear = abs(float(d1[0] * d2[1] - d1[1] * d2[0])) <= eps
                if not (collinear and float(d1 @ d2) < 0):
                    continue
                point = shared
            return i, j, point
    return None


def _segments_meet(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray,
                   eps: float) -> np.ndarray | None:
    """A point common to segments ab and cd, or None (touching counts)."""
    d1 = float(_cross(c, d, a))
    d2 = float(_cross(c, d, b))
    d3 = float(_cross(a, b, c))
    d4 = float(_cross(a, b, d))
    if ((d1 > eps and d2 < -eps) or (d1 < -eps and d2 > eps)) and (
            (d3 > eps and d4 < -eps) or (d3 < -eps and d4 > eps)):
        t = d1 / (d1 - d2)
        return a + t * (b - a)

    def on(p: np.ndarray, q: np.ndarray, r: np.ndarray, side: float) -> bool:
        return abs(side) <= eps and min(p[0], q[0]) - 1e-12 <= r[0] <= max(p[0], q[0]) + 1e-12 \
            and min(p[1], q[1]) - 1e-12 <= r[1] <= max(p[1], q[1]) + 1e-12

    for p, q, r, side in ((c, d, a, d1), (c, d, b, d2), (a, b, c, d3), (a, b, d, d4)):
        if on(p, q, r, side):
            return np.array(r, dtype=float)
    return None


def point_in_polygon(points: np.ndarray, polygon: np.ndarray) -> np.ndarray:
    """(n,) True where a point is inside a simple polygon (even-odd rule; edges are ambiguous)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    p = np.asarray(polygon, dtype=float)
    a, b = p, np.roll(p, -1, axis=0)
    x, y = pts[:, 0:1], pts[:, 1:2]
    straddle = (a[None, :, 1] > y) != (b[None, :, 1] > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        x_cross = a[None, :, 0] + (y - a[None, :, 1]) * (b[None, :, 0] - a[None, :, 0]) / (
            b[None, :, 1] - a[None, :, 1])
    hits = straddle & (x < x_cross)
    return (np.count_nonzero(hits, axis=1) % 2) == 1


def distance_to_segments(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(n,) distance (m) of every point to the nearest of the segments ``starts[k]-ends[k]``."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    a = np.asarray(starts, dtype=float)
    d = np.asarray(ends, dtype=float) - a
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    rel = pts[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("nkj,kj->nk", rel, d) / length2, 0.0, 1.0)
    nearest = a[None, :, :] + t[..., None] * d[None, :, :]
    return np.min(np.linalg.norm(pts[:, None, :] - nearest, axis=2), axis=1)


def polygon_edges(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(starts, ends) of the closed polygon's edges."""
    p = np.asarray(polygon, dtype=float)
    return p, np.roll(p, -1, axis=0)


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain), collinear points dropped."""
    pts = np.unique(np.asarray(points, dtype=float), axis=0)
    if pts.shape[0] <= 2:
        return pts
    ordered = sorted(map(tuple, pts))

    def chain(seq: list) -> list:
        out: list = []
        for q in seq:
            while len(out) >= 2 and _cross(np.array(out[-2]), np.array(out[-1]),
                                           np.array(q)) <= 0:
                out.pop()
            out.append(q)
        return out

    lower, upper = chain(ordered), chain(ordered[::-1])
    return np.array(lower[:-1] + upper[:-1], dtype=float)


def circle_polygon(centre: np.ndarray, radius: float, sides: int = DISC_SIDES) -> np.ndarray:
    """A regular polygon that contains the disc (its edges touch the circle), CCW."""
    angles = 2.0 * math.pi * (np.arange(sides) + 0.5) / sides
    reach = radius / math.cos(math.pi / sides)
    return np.asarray(centre, dtype=float)[None, :] + reach * np.column_stack(
        [np.cos(angles), np.sin(angles)])


def inflate_convex(polygon: np.ndarray, radius: float, sides: int = DISC_SIDES) -> np.ndarray:
    """A convex polygon containing every point within ``radius`` (m) of the convex ``polygon``.

    The hull of a circumscribed regular polygon around every vertex: it contains the
    Minkowski sum of the polygon and the disc (the hull of the discs at the vertices), and is
    at most ``radius (1 / cos(pi / sides) - 1)`` larger. ``radius`` 0 gives the hull itself.
    Also takes a segment (two points) or a point.
    """
    p = np.atleast_2d(np.asarray(polygon, dtype=float))
    if radius <= 0:
        return convex_hull(p)
    return convex_hull(np.concatenate([circle_polygon(v, radius, sides) for v in p]))


def triangulate(polygon: np.ndarray) -> list[np.ndarray]:
    """Convex pieces covering a simple polygon: triangles by ear clipping (O(n^3) worst case).

    CCW (3, 2) arrays; should round-off leave no ear, the rest is covered by its convex hull
    (a piece that covers more than the polygon, never less: keep-outs stay conservative).
    """
    p = np.asarray(polygon, dtype=float)
    if signed_area(p) < 0:
        p = p[::-1]
    index = list(range(p.shape[0]))
    triangles: list[np.ndarray] = []
    scale = max(1.0, float(np.max(np.abs(p))))
    eps = 1e-12 * scale * scale
    guard = 0
    while len(index) > 3 and guard < 10 * p.shape[0] ** 2:
        guard += 1
        m = len(index)
        for k in range(m):
            i0, i1, i2 = index[k - 1], index[k], index[(k + 1) % m]
            a, b, c = p[i0], p[i1], p[i2]
            if float(_cross(a, b, c)) <= eps:
                continue  # reflex or flat: no ear
            others = [p[j] for j in index if j not in (i0, i1, i2)]
            if others:
                q = np.array(others)
                inside = ((_cross(a, b, q) >= -eps) & (_cross(b, c, q) >= -eps)
                          & (_cross(c, a, q) >= -eps))
                if np.any(inside):
                    continue
            triangles.append(np.array([a, b, c]))
            del index[k]
            break
        else:  # no ear found (round-off on near-collinear vertices): cover what is left
            triangles.append(convex_hull(p[index]))  # by its hull, larger, never smaller
            return triangles
    if len(index) == 3:
        tri = p[index]
        if abs(signed_area(tri)) > eps:
            triangles.append(tri if signed_area(tri) > 0 else tri[::-1])
    return triangles


def halfplanes(convex: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normals (k, 2), offsets (k,)) of a CCW convex polygon: inside ``normals @ x <= offsets``."""
    a, b = polygon_edges(convex)
    d = b - a
    normals = np.column_stack([d[:, 1], -d[:, 0]])
    length = np.linalg.norm(normals, axis=1)
    keep = length > 0
    normals = normals[keep] / length[keep, None]
    return normals, np.einsum("ij,ij->i", normals, a[keep])


def distance_to_convex(points: np.ndarray, convex: np.ndarray) -> np.ndarray:
    """(n,) distance (m) of every point to a CCW convex polygon (0 inside and on it)."""
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    normals, offsets = halfplanes(convex)
    inside = np.all(pts @ normals.T <= offsets[None, :], axis=1)
    a, b = polygon_edges(convex)
    return np.where(inside, 0.0, distance_to_segments(pts, a, b))


def segments_cross_convex(starts: np.ndarray, ends: np.ndarray, convex: np.ndarray,
                          tolerance: float) -> np.ndarray:
    """(n,) True where segment ``starts[i]-ends[i]`` enters the interior of ``convex``.

    Liang-Barsky clipping against the polygon shrunk by ``tolerance`` (m): segments that run
    along an edge or through a vertex (the paths of a visibility graph) do not count.
    """
    a = np.atleast_2d(np.asarray(starts, dtype=float))
    d = np.atleast_2d(np.asarray(ends, dtype=float)) - a
    normals, offsets = halfplanes(convex)
    num = (offsets - tolerance)[None, :] - a @ normals.T  # inside where t * den < num
    den = d @ normals.T
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = num / den
    t_in = np.max(np.where(den < 0, ratio, -np.inf), axis=1, initial=-np.inf)
    t_out = np.min(np.where(den > 0, ratio, np.inf), axis=1, initial=np.inf)
    parallel_out = np.any((den == 0) & (num <= 0), axis=1)
    lo, hi = np.maximum(t_in, 0.0), np.minimum(t_out, 1.0)
    return (lo < hi) & ~parallel_out


def separating_halfplane(seed: np.ndarray, convex: np.ndarray) -> tuple[np.ndarray, float, float]:
    """A half-plane containing the convex hull of ``seed`` points and none of ``convex``'s interior.

    Returns ``(normal, offset, gap)``: ``normal . x <= offset`` holds on ``seed`` (up to
    ``gap`` < 0 when they overlap) and ``offset = min over convex of normal . x``, so the line
    is pushed as far as it goes against the obstacle. Candidates: the obstacle's edge normals,
    the seed's edge normals and the direction between the nearest points; the one with the
    largest gap (separating axis theorem) wins.
    """
    s = np.atleast_2d(np.asarray(seed, dtype=float))
    o = np.asarray(convex, dtype=float)
    candidates = [halfplanes(o)[0] * -1.0]  # outward obstacle normal n: obstacle on n.x >= ...
    if s.shape[0] >= 2:
        hull = convex_hull(s) if s.shape[0] > 2 else s
        d = np.roll(hull, -1, axis=0) - hull
        normal = np.column_stack([d[:, 1], -d[:, 0]])
        length = np.linalg.norm(normal, axis=1)
        normal = normal[length > 0] / length[length > 0, None]
        candidates += [normal, -normal]
    # nearest points: seed vertices to obstacle edges and obstacle vertices to seed edges
    a, b = polygon_edges(o)
    near = _nearest_on_segments(s, a, b)
    pair = np.argmin(np.linalg.norm(near - s, axis=1))
    direction = near[pair] - s[pair]
    if s.shape[0] >= 2:
        sa, sb = (s, np.roll(s, -1, axis=0)) if s.shape[0] > 2 else (s[:1], s[1:2])
        near_s = _nearest_on_segments(o, sa, sb)
        pick = np.argmin(np.linalg.norm(o - near_s, axis=1))
        other = o[pick] - near_s[pick]
        if np.linalg.norm(other) < np.linalg.norm(direction):
            direction = other
    length = float(np.linalg.norm(direction))
    if length > 0:
        candidates.append((direction / length)[None, :])
    normals = np.concatenate(candidates)
    gaps = np.min(o @ normals.T, axis=0) - np.max(s @ normals.T, axis=0)
    best = int(np.argmax(gaps))
    normal = normals[best]
    return normal, float(np.min(o @ normal)), float(gaps[best])


def _nearest_on_segments(points: np.ndarray, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """(n, 2) the point nearest to each of ``points`` on any of the segments."""
    d = ends - starts
    length2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    rel = points[:, None, :] - starts[None, :, :]
    t = np.clip(np.einsum("nkj,kj->nk", rel, d) / length2, 0.0, 1.0)
    near = starts[None, :, :] + t[..., None] * d[None, :, :]
    k = np.argmin(np.linalg.norm(points[:, None, :] - near, axis=2), axis=1)
    return near[np.arange(points.shape[0]), k]
