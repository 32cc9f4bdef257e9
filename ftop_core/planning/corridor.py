"""Convex safe cells along a free path: one convex polygon-like cell per path edge.

Frames and units: x-y metres, ENU. A :class:`Cell` is an intersection of half-planes
``normals @ x <= offsets``. The cell of edge ``[p_i, p_{i+1}]`` of a visibility path holds the
edge and none of the interior of any obstacle of the :class:`.free_space.FreeSpace`: for every
obstacle near the edge, the separating half-plane of :func:`.geometry2d.separating_halfplane`
(pushed against the obstacle), and a box ``reach`` metres around the edge. The cell is
therefore free (inside the fence too: it is convex, holds a point inside the fence and
crosses none of the fence's capsules). Consecutive cells share the vertex between their
edges, so a curve can pass from one to the next (around the outside of a corner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import geometry2d as g2
from .free_space import FreeSpace

__all__ = ["Cell", "corridor_cells"]


@dataclass(frozen=True)
class Cell:
    """``normals @ x <= offsets`` (unit normals (k, 2), offsets (k,) m)."""

    normals: np.ndarray
    offsets: np.ndarray

    def slack(self, points: np.ndarray) -> np.ndarray:
        """(n,) smallest ``offset - normal . x`` over the half-planes (m; >= 0 inside)."""
        pts = np.atleast_2d(np.asarray(points, dtype=float))
        return np.min(self.offsets[None, :] - pts @ self.normals.T, axis=1)


def corridor_cells(path: np.ndarray, space: FreeSpace, reach: float) -> list[Cell]:
    """The cell of every edge of ``path`` ((m, 2) free polyline, m >= 2), see the module doc.

    ``reach`` (m): the box around each edge, and obstacles farther than it are left out.

    Raises:
        ValueError: an edge enters an obstacle (the path is not free).
    """
    points = np.asarray(path, dtype=float)
    cells = []
    for a, b in zip(points[:-1], points[1:], strict=True):
        edge = np.array([a, b])
        low, high = edge.min(axis=0) - reach, edge.max(axis=0) + reach
        normals = [np.array([1.0, 0.0]), np.array([-1.0, 0.0]), np.array([0.0, 1.0]),
                   np.array([0.0, -1.0])]
        offsets = [high[0], -low[0], high[1], -low[1]]
        for obstacle in space.obstacles:
            polygon = obstacle.polygon
            if np.any(polygon.max(axis=0) < low) or np.any(polygon.min(axis=0) > high):
                continue
            normal, offset, gap = g2.separating_halfplane(edge, polygon)
            if gap < -max(space.tolerance, 1e-9 * float(np.linalg.norm(b - a))):
                raise ValueError(f"path edge ({a[0]:.3f}, {a[1]:.3f}) -> ({b[0]:.3f}, "
                                 f"{b[1]:.3f}) enters {obstacle.source} by {-gap:.3g} m")
            normals.append(normal)
            offsets.append(max(offset, float(np.max(edge @ normal))))
        cells.append(Cell(np.array(normals), np.array(offsets, dtype=float)))
    return cells
