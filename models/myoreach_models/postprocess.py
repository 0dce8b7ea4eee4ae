"""Post-processing of classifier outputs for live use: confidence rejection and majority vote.

Decisions are integer class labels; :data:`REJECTED` (-1) marks a decision whose confidence
was below the threshold (LibEMG's convention). :func:`rejected_to_rest` maps those to the
rest class, which is what the host publishes: an unsure classifier must not move the robot.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Final

import numpy as np
import numpy.typing as npt

REJECTED: Final[int] = -1


class PostProcessError(ValueError):
    """Bad post-processing settings or input."""


def reject_low_confidence(
    proba: npt.NDArray[np.floating[Any]],
    classes: npt.NDArray[np.integer[Any]] | list[int] | tuple[int, ...],
    threshold: float,
) -> npt.NDArray[np.int64]:
    """Most probable class of each row, or :data:`REJECTED` where its probability < threshold.

    Args:
        proba: ``(n_windows, n_classes)`` class probabilities.
        classes: label of each column ``(n_classes,)``.
        threshold: minimum probability in [0, 1] to accept a decision.

    Returns:
        ``(n_windows,)`` decisions.
    """
    p = np.asarray(proba, dtype=np.float64)
    cls = np.asarray(classes, dtype=np.int64)
    if p.ndim != 2 or p.shape[1] != cls.shape[0]:
        raise PostProcessError(f"proba must be (n_windows, {cls.shape[0]}), got shape {p.shape}")
    if not 0.0 <= threshold <= 1.0:
        raise PostProcessError(f"threshold must be in [0, 1], got {threshold}")
    best = np.argmax(p, axis=1)
    out = cls[best].copy()
    out[p[np.arange(len(p)), best] < threshold] = REJECTED
    return out


def _vote(history: deque[int] | list[int]) -> int:
    """Most frequent decision; a tie goes to the most recent of the tied labels."""
    values, counts = np.unique(np.asarray(history), return_counts=True)
    tied = set(values[counts == counts.max()].tolist())
    for d in reversed(history):
        if d in tied:
            return int(d)
    raise AssertionError("unreachable")  # pragma: no cover


def majority_vote(decisions: npt.NDArray[np.integer[Any]], k: int) -> npt.NDArray[np.int64]:
    """Causal majority vote: output ``i`` is the most frequent of decisions ``i-k+1 .. i``.

    Fewer than ``k`` decisions exist at the start; the vote uses those available. Ties go to
    the most recent of the tied labels. ``k = 1`` returns the input unchanged.
    """
    if k < 1:
        raise PostProcessError(f"k must be >= 1, got {k}")
    d = np.asarray(decisions, dtype=np.int64)
    return np.array(
        [_vote(d[max(0, i - k + 1) : i + 1].tolist()) for i in range(len(d))], dtype=np.int64
    )


def rejected_to_rest(
    decisions: npt.NDArray[np.integer[Any]], rest: int = 0
) -> npt.NDArray[np.int64]:
    """Replace :data:`REJECTED` decisions by the ``rest`` class."""
    d = np.asarray(decisions, dtype=np.int64).copy()
    d[d == REJECTED] = rest
    return d


class PostProcessor:
    """Streaming form of rejection → majority vote, one window at a time (for the host).

    The vote runs over the last ``k`` decisions *after* rejection (a rejected decision counts
    as rest). Its output equals
    ``majority_vote(rejected_to_rest(reject_low_confidence(P, classes, t), rest), k)``.
    """

    def __init__(
        self,
        classes: npt.NDArray[np.integer[Any]] | list[int] | tuple[int, ...],
        threshold: float = 0.0,
        k: int = 1,
        rest: int = 0,
    ) -> None:
        if k < 1:
            raise PostProcessError(f"k must be >= 1, got {k}")
        if not 0.0 <= threshold <= 1.0:
            raise PostProcessError(f"threshold must be in [0, 1], got {threshold}")
        self.classes = np.asarray(classes, dtype=np.int64)
        self.threshold = float(threshold)
        self.rest = int(rest)
        self._history: deque[int] = deque(maxlen=k)
        self.last_rejected = False

    def reset(self) -> None:
        """Forget past decisions (e.g. when the region model changes)."""
        self._history.clear()

    def update(self, proba: npt.NDArray[np.floating[Any]]) -> int:
        """Decision for one window's probabilities ``(n_classes,)``."""
        d = int(reject_low_confidence(np.asarray(proba)[None, :], self.classes, self.threshold)[0])
        self.last_rejected = d == REJECTED
        self._history.append(self.rest if self.last_rejected else d)
        return _vote(self._history)
