"""Free space of a site: inflated zones, a visibility graph and shortest paths around them.

Frames and units: x-y metres in the problem's ENU frame.

Every zone becomes convex obstacles (CCW polygons) that contain all points within
``clearance_m`` of it (:func:`.geometry2d.inflate_convex`, conservative by at most 8 % of the
clearance):

- a circle keep-out: the regular polygon around the circle of radius ``radius + clearance``;
- a polygon keep-out: its triangles (ear clipping), each inflated;
- the fence: each edge inflated into a capsule; outside the fence polygon is not free.

A point is free when it is inside the fence (if any) and inside no obstacle. The shortest
path between two free points is the shortest path in the visibility graph of the obstacles'
free vertices (the classic result: a shortest path among polygons bends only at their
vertices); a segment is in the graph when it enters the interior of no obstacle.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import geometry2d as g2
from .zones import Zones

__all__ = ["FreeDisc", "FreeSpace", "Obstacle", "zone_distance"]


@dataclass(frozen=True)
class Obstacle:
    """A convex inflated piece of a zone: CCW ``polygon`` (m) and the zone it comes from."""

    polygon: np.ndarray
    source: str


@dataclass(frozen=True)
class FreeDisc:
    """The largest free disc found inside an observation disc (centre m, radius m).

    ``limited_by``: the zone that touches it ("" when the whole observation disc is free).
    """

    centre: np.ndarray
    radius: float
    limited_by: str


class FreeSpace:
    """Obstacles of ``zones``, their visibility graph and all-pairs shortest paths."""

    def __init__(self, zones: Zones) -> None:
        self.zones = zones
        clearance = zones.clearance_m
        obstacles: list[Obstacle] = []
        for zone in zones.keep_out:
            source = f"keep_out {zone.id!r}"
            if zone.is_circle:
                assert zone.center is not None and zone.radius is not None
                obstacles.append(Obstacle(g2.circle_polygon(np.array(zone.center),
                                                            zone.radius + clearance), source))
            else:
                for triangle in g2.triangulate(np.array(zone.polygon, dtype=float)):
                    obstacles.append(Obstacle(g2.inflate_convex(triangle, clearance), source))
        self.fence = None
        if zones.fence is not None:
            self.fence = np.array(zones.fence.polygon, dtype=float)
            starts, ends = g2.polygon_edges(self.fence)
            for a, b in zip(starts, ends, strict=True):
                obstacles.append(Obstacle(g2.inflate_convex(np.array([a, b]), clearance),
                                          "the fence"))
        self.obstacles = tuple(obstacles)
        points = [o.polygon for o in obstacles]
        extent = max([1.0] + [float(np.max(np.abs(p))) for p in points])
        #: Tolerance of the segment and point tests, m.
        self.tolerance = 1e-9 * extent
        self._planes = [g2.halfplanes(o.polygon) for o in obstacles]
        vertices = np.concatenate(points) if points else np.zeros((0, 2))
        self.nodes = vertices[self.is_free(vertices)] if vertices.size else vertices
        self._graph_cache: tuple[np.ndarray, np.ndarray] | None = None

    # -- point and segment tests ---------------------------------------------------------------

    def depth(self, points: np.ndarray) -> np.ndarray:
        """(n, obstacles) how far each point is inside each obstacle (m; <= 0: outside or on it)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        out = np.empty((pts.shape[0], len(self._planes)))
        for k, (normals, offsets) in enumerate(self._planes):
            out[:, k] = np.min(offsets[None, :] - pts @ normals.T, axis=1)
        return out

    def is_free(self, points: np.ndarray) -> np.ndarray:
        """(n,) True where a point is inside the fence and strictly inside no obstacle."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        free = np.ones(pts.shape[0], dtype=bool)
        if self._planes:
            free &= np.all(self.depth(pts) <= self.tolerance, axis=1)
        if self.fence is not None:
            free &= g2.point_in_polygon(pts, self.fence)
        return free

    def visible(self, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
        """(n,) True where segment ``starts[i]-ends[i]`` enters no obstacle's interior.

        Both ends are assumed free (inside the fence): a segment between them that leaves the
        fence crosses an edge's capsule.
        """
        a = np.atleast_2d(np.asarray(starts, dtype=float))
        b = np.atleast_2d(np.asarray(ends, dtype=float))
        clear = np.ones(a.shape[0], dtype=bool)
        for obstacle in self.obstacles:
            if not np.any(clear):
                break
            low, high = obstacle.polygon.min(axis=0), obstacle.polygon.max(axis=0)
            near = clear & ~((np.maximum(a, b) < low).any(axis=1)
                             | (np.minimum(a, b) > high).any(axis=1))
            if np.any(near):
                index = np.flatnonzero(near)
                hit = g2.segments_cross_convex(a[index], b[index], obstacle.polygon,
                                               self.tolerance)
                clear[index[hit]] = False
        return clear

    def clearance(self, points: np.ndarray) -> np.ndarray:
        """(n,) distance (m) from each point to the nearest obstacle; 0 outside the fence."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        if not self.obstacles:
            return np.full(pts.shape[0], math.inf)
        out = np.min(np.column_stack([g2.distance_to_convex(pts, o.polygon)
                                      for o in self.obstacles]), axis=1)
        if self.fence is not None:
            out = np.where(g2.point_in_polygon(pts, self.fence), out, 0.0)
        return out

    # -- shortest paths ------------------------------------------------------------------------

    @property
    def _graph(self) -> tuple[np.ndarray, np.ndarray]:
        """(distances, predecessors) between the nodes (built on first use)."""
        if self._graph_cache is None:
            self._graph_cache = self._node_distances()
        return self._graph_cache

    def _node_distances(self) -> tuple[np.ndarray, np.ndarray]:
        from scipy.sparse.csgraph import dijkstra  # slow to import: only where paths are needed

        n = self.nodes.shape[0]
        if n == 0:
            return np.zeros((0, 0)), np.zeros((0, 0), dtype=np.int64)
        i, j = np.triu_indices(n, k=1)
        ok = self.visible(self.nodes[i], self.nodes[j])
        weights = np.full((n, n), np.inf)
        length = np.linalg.norm(self.nodes[i] - self.nodes[j], axis=1)
        weights[i[ok], j[ok]] = length[ok]
        weights[j[ok], i[ok]] = length[ok]
        dense = np.where(np.isfinite(weights), weights, 0.0)
        dense[(dense == 0) & np.isfinite(weights)] = 1e-300  # coincident nodes stay linked
        distance, predecessors = dijkstra(dense, directed=False, return_predecessors=True)
        return distance, predecessors

    def paths(self, points: np.ndarray) -> tuple[np.ndarray, list[list[np.ndarray | None]]]:
        """Shortest free paths between every pair of free ``points``.

        Returns ``(length (n, n) m, polylines)``: ``polylines[i][j]`` is the (m, 2) array from
        ``points[i]`` to ``points[j]`` (None on the diagonal); a pair with no path has length
        inf and polyline None.
        """
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        n, v = pts.shape[0], self.nodes.shape[0]
        distance, predecessors = self._graph
        i, j = np.triu_indices(n, k=1)
        direct = self.visible(pts[i], pts[j])
        to_node = np.full((n, v), np.inf)
        if v:
            a = np.repeat(np.arange(n), v)
            b = np.tile(np.arange(v), n)
            seen = self.visible(pts[a], self.nodes[b])
            lengths = np.linalg.norm(pts[a] - self.nodes[b], axis=1)
            to_node[a[seen], b[seen]] = lengths[seen]
        length = np.full((n, n), np.inf)
        np.fill_diagonal(length, 0.0)
        polylines: list[list[np.ndarray | None]] = [[None] * n for _ in range(n)]
        # via[s] (v,): best distance from point s to every node through the graph, and the
        # first node of that route
        via = []
        for s in range(n):
            if v:
                total = to_node[s][:, None] + distance
                first = np.argmin(total, axis=0)
                via.append((total[first, np.arange(v)], first))
        for a_, b_, ok in zip(i.tolist(), j.tolist(), direct.tolist(), strict=True):
            if ok:
                d = float(np.linalg.norm(pts[b_] - pts[a_]))
                length[a_, b_] = length[b_, a_] = d
                line = np.array([pts[a_], pts[b_]])
            elif v:
                reach, first = via[a_]
                total = reach + to_node[b_]
                last = int(np.argmin(total))
                if not np.isfinite(total[last]):
                    continue
                length[a_, b_] = length[b_, a_] = float(total[last])
                route = [last]
                start = int(first[last])
                while route[-1] != start:
                    route.append(int(predecessors[start, route[-1]]))
                line = np.concatenate([pts[a_][None], self.nodes[route[::-1]], pts[b_][None]])
            else:
                continue
            polylines[a_][b_] = line
            polylines[b_][a_] = line[::-1].copy()
        return length, polylines

    # -- free discs ----------------------------------------------------------------------------

    def free_disc(self, centre: np.ndarray, radius: float) -> FreeDisc:
        """The largest free disc found inside the disc (``centre``, ``radius``).

        The whole disc when it is free (then ``centre`` and ``radius`` exactly); else the best
        of a grid of centres over the disc refined by a pattern search (not proven largest; the
        disc returned is free: its radius is the exact distance to the obstacles).
        """
        c = np.asarray(centre, dtype=float)
        room = self.clearance(c[None])[0]
        if room >= radius:
            return FreeDisc(c, float(radius), "")

        def score(x: np.ndarray) -> np.ndarray:
            return np.minimum(self.clearance(x), radius - np.linalg.norm(x - c, axis=1))

        steps = np.linspace(-radius, radius, 41)
        grid = c + np.array([[dx, dy] for dx in steps for dy in steps])
        grid = grid[np.linalg.norm(grid - c, axis=1) < radius]
        values = score(grid)
        best = grid[int(np.argmax(values))]
        value = float(values.max())
        step = radius / 20.0
        directions = np.array([[math.cos(a), math.sin(a)]
                               for a in np.linspace(0, 2 * math.pi, 16, endpoint=False)])
        for _ in range(40):
            trial = best + step * directions
            scores = score(trial)
            k = int(np.argmax(scores))
            if scores[k] > value:
                best, value = trial[k], float(scores[k])
            else:
                step /= 2.0
                if step < 1e-6 * radius:
                    break
        value = max(0.0, value) * (1.0 - 1e-6)
        blocker = ""
        if self.obstacles:
            near = [float(g2.distance_to_convex(best[None], o.polygon)[0])
                    for o in self.obstacles]
            blocker = self.obstacles[int(np.argmin(near))].source
        if self.fence is not None and not g2.point_in_polygon(best[None], self.fence)[0]:
            blocker = "the fence"
        return FreeDisc(best, value, blocker)


def zone_distance(points: np.ndarray, zones: Zones) -> tuple[np.ndarray, list[str]]:
    """Signed distance (m) from every point to every zone's boundary, from the zones as given.

    Returns ``(distance (n, zones), names)``: positive where the point is where it may be
    (inside the fence, outside a keep-out), negative where it is not. No inflation, no
    polygons standing for circles: the exact shapes of the problem file.
    """
    pts = np.atleast_2d(np.asarray(points, dtype=float))
    columns, names = [], []
    if zones.fence is not None:
        fence = np.array(zones.fence.polygon, dtype=float)
        d = g2.distance_to_segments(pts, *g2.polygon_edges(fence))
        columns.append(np.where(g2.point_in_polygon(pts, fence), d, -d))
        names.append("the fence")
    for zone in zones.keep_out:
        if zone.is_circle:
            assert zone.center is not None and zone.radius is not None
            columns.append(np.linalg.norm(pts - np.array(zone.center), axis=1) - zone.radius)
        else:
            polygon = np.array(zone.polygon, dtype=float)
            d = g2.distance_to_segments(pts, *g2.polygon_edges(polygon))
            columns.append(np.where(g2.point_in_polygon(pts, polygon), -d, d))
        names.append(f"keep_out {zone.id!r}")
    if not columns:
        return np.zeros((pts.shape[0], 0)), names
    return np.column_stack(columns), names
