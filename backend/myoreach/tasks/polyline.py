"""Polyline geometry in the plane: arc length, resampling, exact point-to-polyline distance.

A polyline is an array of vertices of shape (n, 2) [m]; segment i joins vertex i to i + 1.
"""

from __future__ import annotations

from itertools import pairwise

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree


def cumulative_length(points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Arc length at each vertex of ``points`` (n, 2) [m] → (n,) [m], starting at 0."""
    seg = np.linalg.norm(np.diff(points, axis=0), axis=1)
    return np.concatenate([[0.0], np.cumsum(seg)])


def densify(points: NDArray[np.float64], max_step: float) -> NDArray[np.float64]:
    """Insert vertices on each segment so no segment is longer than ``max_step`` [m].

    The original vertices are kept; zero-length segments are dropped.
    """
    out = [points[:1]]
    for a, b in pairwise(points):
        d = float(np.linalg.norm(b - a))
        if d == 0.0:
            continue
        k = max(1, int(np.ceil(d / max_step)))
        s = np.linspace(0.0, 1.0, k + 1)[1:, None]
        out.append(a + s * (b - a))
    return np.vstack(out)


def point_at(
    points: NDArray[np.float64], arc: NDArray[np.float64], s: float
) -> NDArray[np.float64]:
    """Point at arc length ``s`` [m] (clipped to the polyline) → shape (2,) [m].

    ``arc`` is :func:`cumulative_length` of ``points``.
    """
    s = float(np.clip(s, 0.0, arc[-1]))
    return np.array([np.interp(s, arc, points[:, 0]), np.interp(s, arc, points[:, 1])])


def _segment_distances(
    q: NDArray[np.float64], a: NDArray[np.float64], b: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance of points ``q`` (..., 2) to segments [a, b] (..., 2), broadcast → (...)."""
    ab = b - a
    den = np.einsum("...i,...i->...", ab, ab)
    num = np.einsum("...i,...i->...", q - a, ab)
    t = np.clip(np.divide(num, den, out=np.zeros_like(num), where=den > 0), 0.0, 1.0)
    proj = a + t[..., None] * ab
    return np.linalg.norm(q - proj, axis=-1)


class PolylineDistance:
    """Exact distance from many points to one polyline, fast for 10^4–10^5 query points.

    A KD-tree over the vertices gives candidates: the k nearest vertices and the segments
    next to them, whose minimum distance is d. The nearest segment has an endpoint e with
    |q − e|² ≤ d² + (h/2)² (Pythagoras at the foot of the perpendicular, h the longest
    segment), so the result is exact whenever the k-th nearest vertex is farther than
    sqrt(d² + h²/4). Points where that check fails are redone with a larger k.
    """

    def __init__(self, points: NDArray[np.float64]) -> None:
        """Build the index for ``points`` (n, 2) [m], n ≥ 2."""
        self._pts = np.ascontiguousarray(points, dtype=np.float64)
        self._n_seg = self._pts.shape[0] - 1
        self._tree = cKDTree(self._pts)
        self._max_seg = float(np.max(np.linalg.norm(np.diff(self._pts, axis=0), axis=1)))

    def __call__(self, xy: NDArray[np.float64], k: int = 8) -> NDArray[np.float64]:
        """Distance of each point ``xy`` (m, 2) [m] to the polyline → (m,) [m]."""
        q = np.asarray(xy, dtype=np.float64)
        out = np.empty(q.shape[0])
        todo = np.arange(q.shape[0])
        n_pts = self._pts.shape[0]
        while todo.size:
            kk = min(k, n_pts)
            dv, iv = self._tree.query(q[todo], k=kk)
            dv = dv.reshape(todo.size, kk)
            iv = iv.reshape(todo.size, kk)
            # Segments adjacent to each candidate vertex: (i - 1, i) and (i, i + 1).
            seg = np.concatenate([iv - 1, iv], axis=1).clip(0, self._n_seg - 1)
            d = _segment_distances(q[todo][:, None, :], self._pts[seg], self._pts[seg + 1])
            best = d.min(axis=1)
            out[todo] = best
            if kk == n_pts:
                break
            exact = dv[:, -1] ** 2 > best**2 + 0.25 * self._max_seg**2
            todo = todo[~exact]
            k *= 4
        return out
