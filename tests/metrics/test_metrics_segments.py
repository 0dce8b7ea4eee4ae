"""Per-reach metrics of a CO-PTP trajectory."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.metrics import reach_metrics, segment_metrics
from myoreach.metrics.segments import sub_path
from myoreach.tasks import DIRECTIONS, TARGETS, get_path

C = TARGETS[0]


def _co_ptp_trajectory(fs: float = 60.0) -> tuple[np.ndarray, np.ndarray]:
    """Min-jerk out and back for each target; reach k runs k mm to the side of its leg."""
    tau = np.arange(1, int(fs) + 1) / fs
    mj = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    parts = [C[None, :] + 1e-3 * np.array([[DIRECTIONS[1][1], -DIRECTIONS[1][0]]])]
    for k in range(1, 9):
        side = 1e-3 * k * np.array([DIRECTIONS[k][1], -DIRECTIONS[k][0]])
        leg = TARGETS[k] - C
        parts.append(C + side + mj[:, None] * leg)
        parts.append(TARGETS[k] + side - mj[:, None] * leg)
    xy = np.vstack(parts)
    return np.arange(xy.shape[0]) / fs, xy


def test_reach_metrics_per_direction() -> None:
    t, xy = _co_ptp_trajectory()
    per = reach_metrics(t, xy)
    assert sorted(per) == list(range(1, 9))
    rx = []
    for k, m in per.items():
        assert m is not None, k
        # Reach k is scored against its 0.2 m out-and-back leg, k mm off to the side.
        assert m.normalized_path_length == pytest.approx(1.0, abs=0.06), k
        assert m.range_error == pytest.approx(1e-3 * k / 0.2, rel=0.2), k
        # 2 s per reach; samples within a few mm of the centre are ambiguous between two
        # reaches and go to the nearer leg (with these side offsets, often the next one).
        assert 1.8 < m.duration < 2.2, k
        rx.append(m.range_error)
    assert np.all(np.diff(rx) > 0)


def test_segments_with_too_few_samples_are_none() -> None:
    t, xy = _co_ptp_trajectory()
    per = reach_metrics(t[:150], xy[:150])  # only reaches 1 and part of 2
    assert per[1] is not None
    assert per[8] is None


def test_sub_path() -> None:
    p = get_path("co-ptp")
    leg = sub_path(p, 0.2, 0.4, "reach 2")
    assert leg.length == pytest.approx(0.2, abs=1e-12)
    assert leg.closed
    np.testing.assert_allclose(leg.point_at(0.1), TARGETS[2], atol=1e-12)
    arc = sub_path(get_path("circle"), 0.1, 0.2, "arc")
    assert arc.length == pytest.approx(0.1, abs=1e-5)
    assert not arc.closed
    with pytest.raises(ValueError, match="s0 < s1"):
        sub_path(p, 0.4, 0.2, "bad")
    with pytest.raises(ValueError, match="strictly increasing"):
        segment_metrics(np.arange(5.0), np.zeros((5, 2)), p, [0.0, 0.0])
