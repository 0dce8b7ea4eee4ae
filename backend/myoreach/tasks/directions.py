"""Motion-intent directions of classes 1–8 and the 9 targets (section 4.2, Fig. 2).

Seen from above with the patient facing the robot: 1 forward (+y, away from the patient),
2 forward-right, 3 right (+x), 4 back-right, 5 back (−y), 6 back-left, 7 left (−x),
8 forward-left, i.e. clockwise in steps of 45° starting at +y. Class 0 is rest.
"""

from __future__ import annotations

from typing import Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.tasks.workspace import WORKSPACE_CENTER

#: Number of movement directions (classes 1..8).
N_DIRECTIONS: Final[int] = 8

#: Human-readable names of classes 0..8.
DIRECTION_NAMES: Final[tuple[str, ...]] = (
    "rest",
    "forward",
    "forward-right",
    "right",
    "back-right",
    "back",
    "back-left",
    "left",
    "forward-left",
)

#: Angle of class k = 1..8 from +x, counter-clockwise [rad]: 90° − 45°·(k − 1).
DIRECTION_ANGLES: Final[NDArray[np.float64]] = np.deg2rad(90.0 - 45.0 * np.arange(N_DIRECTIONS))

#: Unit direction vectors, shape (9, 2); row 0 (rest) is zero, row k is class k.
DIRECTIONS: Final[NDArray[np.float64]] = np.vstack(
    [np.zeros(2), np.column_stack([np.cos(DIRECTION_ANGLES), np.sin(DIRECTION_ANGLES)])]
)
# Remove the 1e-17 residues of cos/sin so the axis directions are exact.
DIRECTIONS[np.abs(DIRECTIONS) < 1e-15] = 0.0
DIRECTIONS.setflags(write=False)

#: Radius of the target circle (circle path, CO-PTP outer points) [m].
TARGET_RADIUS: Final[float] = 0.1

#: Targets 0..8 in the robot base frame [m], shape (9, 2): 0 the centre, k = centre + 0.1·dir_k.
TARGETS: Final[NDArray[np.float64]] = WORKSPACE_CENTER + TARGET_RADIUS * DIRECTIONS
TARGETS.setflags(write=False)

_ZERO_NORM: Final[float] = 1e-12


def direction_classes(vectors: ArrayLike) -> NDArray[np.int64]:
    """Vectorised :func:`direction_class`: ``vectors`` (n, 2) → classes (n,) in 0..8."""
    v = np.asarray(vectors, dtype=np.float64)
    if v.ndim != 2 or v.shape[1] != 2:
        raise ValueError(f"expected vectors of shape (n, 2), got shape {v.shape}")
    if not np.all(np.isfinite(v)):
        raise ValueError("direction vectors must be finite")
    norms = np.linalg.norm(v, axis=1)
    # Largest cosine = smallest angle; ties (exactly between two classes) go to the lower class.
    cls = np.argmax(v @ DIRECTIONS[1:].T, axis=1).astype(np.int64) + 1
    cls[norms <= _ZERO_NORM] = 0
    return cls


def direction_class(vector: ArrayLike) -> int:
    """The class 1..8 whose direction is closest in angle to ``vector`` (shape (2,)).

    Returns 0 (rest) for a zero vector (norm ≤ 1e-12). The magnitude is otherwise ignored.
    """
    v = np.asarray(vector, dtype=np.float64)
    if v.shape != (2,):
        raise ValueError(f"expected one (x, y) vector of shape (2,), got shape {v.shape}")
    return int(direction_classes(v[None, :])[0])
