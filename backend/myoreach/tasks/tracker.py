"""Follow a moving point along a task path with monotone arc-length progress.

The robot's ideal-intent source and the virtual patient's behaviour ask the tracker where to
go next. Progress is the arc length [m] of the point's projection on the path, searched only
in a short window ahead of the current progress, so it never goes back and never jumps to a
geometrically close but later part of the path (the CO-PTP return legs overlap the outgoing
legs exactly). Sharp corners (turns > 30°, i.e. the CO-PTP targets and returns to the centre)
must be reached (within ``corner_tolerance``, with the corner inside the search window)
before progress passes them, and the look-ahead
target stops at the next corner, so a follower goes all the way to each target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.tasks.paths import TaskPath

#: A vertex whose direction changes by more than this is a corner [rad].
CORNER_ANGLE: float = np.deg2rad(30.0)


@dataclass(frozen=True)
class TrackerState:
    """Tracker output after one update.

    Attributes:
        progress: arc length travelled along the path [m], non-decreasing.
        fraction: progress / path length, in [0, 1].
        target_xy: point ``lookahead`` m ahead of the progress along the path (not past the
            next corner) [m], shape (2,).
        done: the end of the path has been reached.
    """

    progress: float
    fraction: float
    target_xy: NDArray[np.float64]
    done: bool


def corner_arcs(path: TaskPath, angle: float = CORNER_ANGLE) -> NDArray[np.float64]:
    """Arc lengths [m] of the path's sharp corners, plus the end of the path (last entry)."""
    d = np.diff(path.points, axis=0)
    h = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs(np.angle(np.exp(1j * np.diff(h))))
    idx = np.nonzero(turn > angle)[0] + 1
    return np.append(path.arc[idx], path.arc[-1])


class PathTracker:
    """Tracks a moving point along ``path`` with monotone progress.

    Args:
        path: the path to follow.
        lookahead: distance of the target ahead of the progress along the path [m].
        search_window: how far ahead of the current progress a projection is searched [m]
            (the most progress can advance in one update, except at a reached corner).
        corner_tolerance: how close [m] the point must come to a corner (or the end) to pass
            it.
    """

    def __init__(
        self,
        path: TaskPath,
        lookahead: float = 0.03,
        search_window: float = 0.05,
        corner_tolerance: float = 0.01,
    ) -> None:
        for name, v in (
            ("lookahead", lookahead),
            ("search_window", search_window),
            ("corner_tolerance", corner_tolerance),
        ):
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a positive length [m], got {v}")
        self.path = path
        self.lookahead = float(lookahead)
        self.search_window = float(search_window)
        self.corner_tolerance = float(corner_tolerance)
        self._corners = corner_arcs(path)
        self._end = float(path.arc[-1])
        self._s = 0.0

    @property
    def progress(self) -> float:
        """Current progress along the path [m]."""
        return self._s

    def reset(self) -> None:
        """Start again at the beginning of the path."""
        self._s = 0.0

    def _next_corner(self) -> float:
        i = int(np.searchsorted(self._corners, self._s + 1e-12, side="left"))
        return float(self._corners[min(i, self._corners.size - 1)])

    def _project(self, q: NDArray[np.float64], s0: float, s1: float) -> float:
        """Arc length of the point of the path stretch [s0, s1] nearest to ``q``.

        Ties (within 1e-9 m) go to the smallest arc length.
        """
        arc, pts = self.path.arc, self.path.points
        i0 = max(int(np.searchsorted(arc, s0, side="right")) - 1, 0)
        i1 = min(int(np.searchsorted(arc, s1, side="left")), arc.size - 1)
        if i1 <= i0:
            return s0
        a, b = pts[i0:i1], pts[i0 + 1 : i1 + 1]
        sa, sb = arc[i0:i1], arc[i0 + 1 : i1 + 1]
        ab = b - a
        den = np.einsum("ij,ij->i", ab, ab)
        t = np.divide(np.einsum("ij,ij->i", q - a, ab), den, out=np.zeros_like(den), where=den > 0)
        s = np.clip(sa + np.clip(t, 0.0, 1.0) * (sb - sa), s0, s1)
        p = np.column_stack([np.interp(s, arc, pts[:, 0]), np.interp(s, arc, pts[:, 1])])
        d = np.linalg.norm(p - q, axis=1)
        best = np.nonzero(d <= d.min() + 1e-9)[0]
        return float(s[best].min())

    def update(self, xy: ArrayLike) -> TrackerState:
        """Advance with the current position ``xy`` (shape (2,) [m]) and return the state."""
        q = np.asarray(xy, dtype=np.float64)
        if q.shape != (2,) or not np.all(np.isfinite(q)):
            raise ValueError(f"position must be a finite (x, y) of shape (2,), got {q!r}")
        # Pass every corner already reached; then project within the window before the next.
        for _ in range(self._corners.size + 1):
            c = self._next_corner()
            near = np.linalg.norm(q - self.path.point_at(c)) <= self.corner_tolerance
            if self._s < c <= self._s + self.search_window and near:
                self._s = c
                if c >= self._end:
                    break
                continue
            s1 = min(self._s + self.search_window, c)
            self._s = max(self._s, self._project(q, self._s, s1))
            break
        return self.state()

    def state(self) -> TrackerState:
        """The current state, without updating."""
        done = self._s >= self._end
        target_s = min(self._s + self.lookahead, self._next_corner())
        return TrackerState(
            progress=self._s,
            fraction=min(self._s / self._end, 1.0),
            target_xy=self.path.point_at(target_s),
            done=done,
        )
