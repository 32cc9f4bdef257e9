"""Neighbour searches in the x-y plane (m): dense for few points, a k-d tree for many.

Importing ``scipy.spatial`` costs about 0.2 s (it pulls in scipy.linalg, scipy.special, qhull),
more than a dense search over a few hundred points. So below :data:`DENSE_MAX` points the
searches are dense numpy (exact, the same results), above it they use
``scipy.spatial.cKDTree`` (near-linear), imported only then.
"""

from __future__ import annotations

import numpy as np

__all__ = ["DENSE_MAX", "ball_pairs", "nearest", "pairs_within"]

#: Largest point count searched densely (N^2 distances, a few MB).
DENSE_MAX = 600


def _tree(points: np.ndarray):  # noqa: ANN202 (scipy type, imported lazily)
    from scipy.spatial import cKDTree

    return cKDTree(points)


def nearest(points: np.ndarray, k: int) -> np.ndarray:
    """(N, k) indices of the k nearest other points of every point (any order of ties)."""
    n = points.shape[0]
    k = min(k, n - 1)
    if n <= DENSE_MAX:
        diff = points[:, None, :] - points[None, :, :]
        dist = np.einsum("ijk,ijk->ij", diff, diff)
        np.fill_diagonal(dist, np.inf)
        return np.argpartition(dist, k - 1, axis=1)[:, :k]
    _, found = _tree(points).query(points, k=k + 1)
    found = np.asarray(found, dtype=np.intp).reshape(n, k + 1)
    keep = found != np.arange(n)[:, None]
    keep[np.flatnonzero(keep.sum(axis=1) > k), -1] = False  # duplicates of a point
    return found[keep].reshape(n, k)


def pairs_within(points: np.ndarray, radius: float) -> np.ndarray:
    """(P, 2) index pairs ``i < j`` with distance <= ``radius`` (m)."""
    n = points.shape[0]
    if n <= DENSE_MAX:
        diff = points[:, None, :] - points[None, :, :]
        dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        i, j = np.nonzero(np.triu(dist <= radius, k=1))
        return np.column_stack([i, j]).astype(np.intp)
    pairs = _tree(points).query_pairs(radius, output_type="ndarray")
    return np.asarray(pairs, dtype=np.intp).reshape(-1, 2)


def ball_pairs(centres: np.ndarray, probes: np.ndarray, radii: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """(probe index, centre index) of every centre within ``radii[probe]`` of a probe (m)."""
    radii = np.broadcast_to(np.asarray(radii, dtype=float), (probes.shape[0],))
    if centres.shape[0] <= DENSE_MAX:  # probes in blocks: memory stays bounded
        probe_index, centre_index = [], []
        block = max(1, (DENSE_MAX * DENSE_MAX) // max(1, centres.shape[0]) // 4)
        for start in range(0, probes.shape[0], block):
            part = probes[start:start + block]
            diff = part[:, None, :] - centres[None, :, :]
            dist = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            p, c = np.nonzero(dist <= radii[start:start + block, None])
            probe_index.append(p + start)
            centre_index.append(c)
        return np.concatenate(probe_index), np.concatenate(centre_index)
    found = _tree(centres).query_ball_point(probes, radii)
    counts = np.fromiter((len(f) for f in found), dtype=np.intp, count=len(found))
    probe_index = np.repeat(np.arange(len(found)), counts)
    centre_index = (np.concatenate([np.asarray(f, dtype=np.intp) for f in found if len(f)])
                    if counts.sum() else np.zeros(0, np.intp))
    return probe_index, centre_index
