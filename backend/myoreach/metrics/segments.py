"""Metrics per segment of a path: per CO-PTP reach (one per direction 1–8) and beyond.

Each sample is assigned to a segment by its :class:`~myoreach.tasks.PathTracker` progress
(the same rule the live session uses), and each segment is scored against its own piece of
the path with :func:`~myoreach.metrics.compute_metrics`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.metrics.trajectory import TrajectoryMetrics, compute_metrics
from myoreach.metrics.validation import MIN_SAMPLES, as_trajectory
from myoreach.tasks import PathTracker, TaskPath, get_path


def tracker_progress(path: TaskPath, xy: ArrayLike) -> NDArray[np.float64]:
    """Progress [m] along ``path`` after each sample of ``xy`` (n_samples, 2) [m] → (n,)."""
    tracker = PathTracker(path)
    return np.array([tracker.update(q).progress for q in np.asarray(xy, dtype=np.float64)])


def sub_path(path: TaskPath, s0: float, s1: float, name: str) -> TaskPath:
    """The piece of ``path`` between arc lengths s0 < s1 [m] as a path of its own."""
    if not 0.0 <= s0 < s1 <= path.polyline_length + 1e-12:
        raise ValueError(f"need 0 <= s0 < s1 <= {path.polyline_length}, got {s0}, {s1}")
    inner = (path.arc > s0) & (path.arc < s1)
    pts = np.vstack([path.point_at(s0), path.points[inner], path.point_at(s1)])
    closed = bool(np.allclose(pts[0], pts[-1]))
    length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
    return TaskPath(name, pts, length, closed=closed)


def segment_metrics(
    t: ArrayLike, xy: ArrayLike, path: TaskPath, bounds: ArrayLike
) -> list[TrajectoryMetrics | None]:
    """Metrics of the samples in each segment [bounds[i], bounds[i + 1]) of progress [m].

    A sample belongs to the segment holding its tracker progress (the last one includes its
    end). The tracker passes a corner up to ``corner_tolerance`` early, so a sample whose
    progress is just past a boundary goes to the earlier segment if it is at least as near
    to that segment's piece of path. A segment with fewer than 3 samples gives None.
    """
    tt, p = as_trajectory(t, xy)
    b = np.asarray(bounds, dtype=np.float64)
    if b.ndim != 1 or b.size < 2 or np.any(np.diff(b) <= 0):
        raise ValueError("bounds must be at least 2 strictly increasing arc lengths [m]")
    tracker = PathTracker(path)
    prog = np.array([tracker.update(q).progress for q in p])
    seg = np.clip(np.searchsorted(b, prog, side="right") - 1, 0, b.size - 2)
    pieces = [
        sub_path(path, float(b[i]), float(b[i + 1]), f"{path.name}[{i}]") for i in range(b.size - 1)
    ]
    near = np.nonzero((seg > 0) & (prog - b[seg] <= 2.0 * tracker.corner_tolerance))[0]
    for j in near:
        i = int(seg[j])
        if pieces[i - 1].distance(p[j])[0] <= pieces[i].distance(p[j])[0]:
            seg[j] = i - 1
    out: list[TrajectoryMetrics | None] = []
    for i, piece in enumerate(pieces):
        idx = np.nonzero(seg == i)[0]
        out.append(compute_metrics(tt[idx], p[idx], piece) if idx.size >= MIN_SAMPLES else None)
    return out


def reach_metrics(t: ArrayLike, xy: ArrayLike) -> dict[int, TrajectoryMetrics | None]:
    """Metrics of each CO-PTP reach (centre → target k → centre), keyed by direction k = 1..8.

    Each reach is scored against its own 0.2 m out-and-back leg.
    """
    path = get_path("co-ptp")
    bounds = 0.2 * np.arange(9)
    bounds[-1] = path.polyline_length
    per = segment_metrics(t, xy, path, bounds)
    return {k + 1: m for k, m in enumerate(per)}
