"""LibEMG-style online metrics of a decision stream: CA, active error, instability, rejection.

Definitions follow LibEMG's ``OfflineMetrics`` (Hargrove et al.): rejected decisions
(:data:`~myoreach_models.postprocess.REJECTED`) are removed before CA, AER and INS and counted
by the rejection rate.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from myoreach_models.postprocess import REJECTED, PostProcessError


@dataclass(frozen=True)
class OnlineMetrics:
    """Metrics of one decision sequence, all in [0, 1].

    Attributes:
        classification_accuracy: correct / accepted decisions (CA).
        active_error: error among accepted decisions that are not the rest class (AER).
        instability: (decision changes − true label changes) / accepted decisions, floored at
            0 (INS).
        rejection_rate: rejected / all decisions.
    """

    classification_accuracy: float
    active_error: float
    instability: float
    rejection_rate: float

    def to_dict(self) -> dict[str, float]:
        """Plain-JSON form."""
        return asdict(self)


def online_metrics(
    y_true: npt.NDArray[np.integer[Any]],
    decisions: npt.NDArray[np.integer[Any]],
    rest: int = 0,
) -> OnlineMetrics:
    """Compute :class:`OnlineMetrics` of ``decisions`` against ``y_true`` (both ``(n,)``).

    An empty set (e.g. every decision rejected, or no active decision) gives NaN for the
    metric that would divide by zero.
    """
    t = np.asarray(y_true, dtype=np.int64)
    d = np.asarray(decisions, dtype=np.int64)
    if t.shape != d.shape or t.ndim != 1 or len(t) == 0:
        raise PostProcessError(
            f"y_true and decisions must be equal-length non-empty 1-D, got {t.shape}, {d.shape}"
        )
    rejection_rate = float(np.mean(d == REJECTED))
    keep = d != REJECTED
    t, d = t[keep], d[keep]
    n = len(d)
    ca = float(np.mean(t == d)) if n else float("nan")
    active = d != rest
    aer = float(1.0 - np.mean(t[active] == d[active])) if active.any() else float("nan")
    if n:
        changes = np.count_nonzero(d[1:] != d[:-1]) - np.count_nonzero(t[1:] != t[:-1])
        ins = max(0.0, changes / n)
    else:
        ins = float("nan")
    return OnlineMetrics(ca, aer, float(ins), rejection_rate)
