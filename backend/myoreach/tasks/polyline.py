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
        pts = np.ascontiguousarray(points, dtype=np.float64)
        self._n_pts = pts.shape[0]
        self._n_seg = self._n_pts - 1
        self._tree = cKDTree(pts, leafsize=32)
        d = np.diff(pts, axis=0)
        len2 = np.einsum("ij,ij->i", d, d)
        self._max_seg2 = float(len2.max())
        self._ax, self._ay = pts[:-1, 0].copy(), pts[:-1, 1].copy()
        self._dx, self._dy = d[:, 0].copy(), d[:, 1].copy()
        self._inv_len2 = np.divide(1.0, len2, out=np.zeros_like(len2), where=len2 > 0)

    def _to_segments(
        self, qx: NDArray[np.float64], qy: NDArray[np.float64], seg: NDArray[np.intp]
    ) -> NDArray[np.float64]:
        """Squared distance of points (m, 1) to segments ``seg`` (m, j) → (m, j) [m²]."""
        ex = qx - self._ax[seg]
        ey = qy - self._ay[seg]
        dx, dy = self._dx[seg], self._dy[seg]
        t = np.clip((ex * dx + ey * dy) * self._inv_len2[seg], 0.0, 1.0)
        ex -= t * dx
        ey -= t * dy
        return ex * ex + ey * ey

    def __call__(self, xy: NDArray[np.float64], k: int = 4) -> NDArray[np.float64]:
        """Distance of each point ``xy`` (m, 2) [m] to the polyline → (m,) [m]."""
        q = np.asarray(xy, dtype=np.float64)
        out2 = np.empty(q.shape[0])
        todo = np.arange(q.shape[0])
        while todo.size:
            kk = min(k, self._n_pts)
            dv, iv = self._tree.query(q[todo], k=kk)
            dv = dv.reshape(todo.size, kk)
            iv = iv.reshape(todo.size, kk)
            # Segments adjacent to each candidate vertex: (i - 1, i) and (i, i + 1).
            seg = np.concatenate([iv - 1, iv], axis=1).clip(0, self._n_seg - 1)
            best2 = self._to_segments(q[todo, :1], q[todo, 1:], seg).min(axis=1)
            out2[todo] = best2
            if kk == self._n_pts:
                break
            exact = dv[:, -1] ** 2 > best2 + 0.25 * self._max_seg2
            todo = todo[~exact]
            k *= 4
        return np.sqrt(out2)
