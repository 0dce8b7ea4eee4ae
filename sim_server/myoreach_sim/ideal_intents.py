"""Ideal intent source: a perfect classifier following a task path.

Every ``period`` (25 ms) it picks the class 1..8 whose direction best points from the handle
toward the look-ahead point of the path (``myoreach.tasks.PathTracker``), and rest (0) once
the path is done. The simulated hand in closed loop pushes toward the same look-ahead point
(the continuous direction the patient sees, of which the class is the 45° quantisation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from myoreach.tasks import PathTracker, TaskPath, direction_class

INTENT_PERIOD = 0.025
"""Interval between intent messages [s] (40 Hz, the host's classification rate)."""


@dataclass(frozen=True)
class IdealIntent:
    """One intent decision."""

    cls: int
    """Class 0..8."""
    direction: np.ndarray
    """Unit vector (2,) toward the look-ahead point, zeros at rest."""
    done: bool


class IdealIntentSource:
    """Chooses intents from the handle position along ``path``."""

    def __init__(self, path: TaskPath, lookahead: float = 0.03) -> None:
        self.path = path
        self.tracker = PathTracker(path, lookahead=lookahead)

    def __call__(self, xy: np.ndarray) -> IdealIntent:
        """Intent for the handle at ``xy`` (2,) [m]."""
        state = self.tracker.update(np.asarray(xy, dtype=float))
        delta = state.target_xy - xy
        dist = float(np.hypot(delta[0], delta[1]))
        if state.done or dist < 1e-3:
            return IdealIntent(0, np.zeros(2), state.done)
        return IdealIntent(direction_class(delta), delta / dist, False)
