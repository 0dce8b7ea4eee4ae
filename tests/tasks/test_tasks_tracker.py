"""PathTracker: monotone progress, corners, look-ahead target, done."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.tasks import PATH_NAMES, TARGETS, PathTracker, get_path
from myoreach.tasks.tracker import corner_arcs


def _follow(name: str, speed: float = 0.2, fs: float = 60.0) -> tuple[list[float], bool, list]:
    """A point that moves towards the tracker's target at ``speed`` [m/s]."""
    p = get_path(name)
    tr = PathTracker(p)
    x = p.start.copy()
    prog: list[float] = []
    visited = []
    st = tr.update(x)
    for _ in range(int(60 * fs)):
        st = tr.update(x)
        prog.append(st.progress)
        visited.append(x.copy())
        if st.done:
            break
        d = st.target_xy - x
        n = float(np.linalg.norm(d))
        if n > 0:
            x = x + d / n * min(n, speed / fs)
    return prog, st.done, visited


@pytest.mark.parametrize("name", PATH_NAMES)
def test_follower_reaches_done_monotonically(name: str) -> None:
    prog, done, _ = _follow(name)
    assert done
    assert np.all(np.diff(prog) >= 0.0)
    assert prog[-1] == pytest.approx(get_path(name).polyline_length)


def test_co_ptp_follower_visits_every_target() -> None:
    _, done, visited = _follow("co-ptp")
    v = np.array(visited)
    assert done
    for k in range(1, 9):
        assert np.linalg.norm(v - TARGETS[k], axis=1).min() <= 0.01, k


def test_co_ptp_return_leg_not_skipped() -> None:
    p = get_path("co-ptp")
    tr = PathTracker(p)
    c = TARGETS[0]
    # Out along leg 1 in 1 cm steps to 9 cm: progress follows, target stays on the leg.
    for i in range(1, 10):
        st = tr.update(c + np.array([0.0, 0.01 * i]))
        assert st.progress == pytest.approx(0.01 * i)
        assert st.target_xy[1] <= TARGETS[1][1] + 1e-12
    # Turning back before the target: progress stays (the corner was not reached).
    st = tr.update(c + np.array([0.0, 0.07]))
    assert st.progress == pytest.approx(0.09)
    np.testing.assert_allclose(st.target_xy, TARGETS[1])
    # Reach the target (within 1 cm): progress passes it, onto the return leg 5 mm back.
    st = tr.update(TARGETS[1] - np.array([0.0, 0.005]))
    assert st.progress == pytest.approx(0.105)
    st = tr.update(c + np.array([0.0, 0.06]))
    assert st.progress == pytest.approx(0.14)
    # Jumping far ahead geometrically (target 5) does not move progress past the centre.
    st = tr.update(TARGETS[5])
    assert st.progress <= 0.2
    assert not st.done


def test_circle_does_not_finish_at_start() -> None:
    p = get_path("circle")
    tr = PathTracker(p)
    st = tr.update(p.start)
    assert not st.done
    assert st.progress == 0.0
    # Look-ahead target: 3 cm along the circle, clockwise from the top (towards +x).
    a = 0.03 / 0.1
    np.testing.assert_allclose(
        st.target_xy, TARGETS[0] + 0.1 * np.array([np.sin(a), np.cos(a)]), atol=1e-6
    )
    # Going backwards (anticlockwise) leaves progress at 0.
    st = tr.update(TARGETS[0] + 0.1 * np.array([-np.sin(0.2), np.cos(0.2)]))
    assert st.progress == pytest.approx(0.0, abs=1e-9)
    assert st.fraction == pytest.approx(0.0, abs=1e-9)


def test_progress_limited_by_search_window() -> None:
    p = get_path("sine2")
    tr = PathTracker(p, search_window=0.05)
    st = tr.update(p.end)  # far ahead along the path
    assert st.progress <= 0.05 + 1e-12
    assert not st.done


def test_tracker_bad_input() -> None:
    with pytest.raises(ValueError, match="lookahead"):
        PathTracker(get_path("circle"), lookahead=0.0)
    tr = PathTracker(get_path("circle"))
    with pytest.raises(ValueError, match="position"):
        tr.update([np.nan, 0.0])
    assert tr.progress == 0.0


@pytest.mark.parametrize("name", PATH_NAMES)
def test_progress_equals_arc_length_along_the_path(name: str) -> None:
    # Samples exactly on the path at 0.1 m/s, 60 Hz: progress is their arc length.
    p = get_path(name)
    s = np.arange(0.0, p.polyline_length, 0.1 / 60.0)
    s = np.append(s, p.polyline_length)
    tr = PathTracker(p)
    prog = np.array([tr.update(q).progress for q in p.points_at(s)])
    # Within corner_tolerance (1 cm) of a corner or the end, the corner counts as reached:
    # progress may then run up to 2 cm ahead (the mirror point on the CO-PTP return leg).
    corners = corner_arcs(p)
    far = np.min(np.abs(s[:, None] - corners[None, :]), axis=1) > tr.corner_tolerance
    np.testing.assert_allclose(prog[far], s[far], atol=1e-9)
    assert np.all(prog >= s - 1e-9)
    assert np.all(prog - s <= 2 * tr.corner_tolerance + 1e-9)
    assert np.all(np.diff(prog) >= 0.0)
    assert tr.state().done
    assert tr.state().fraction == 1.0


@pytest.mark.parametrize("name", ["co-ptp", "sine1"])
def test_noisy_trajectory_progress_monotone(name: str) -> None:
    p = get_path(name)
    s = np.arange(0.0, p.polyline_length, 0.1 / 60.0)
    q = p.points_at(s) + np.random.default_rng(3).normal(0.0, 2e-3, (s.size, 2))
    tr = PathTracker(p)
    prog = np.array([tr.update(x).progress for x in q])
    assert np.all(np.diff(prog) >= 0.0)
    # Near the true arc length despite 2 mm noise (corner jumps ≤ 2 cm), never a leg ahead.
    assert np.max(np.abs(prog - s)) < 0.025


def test_corner_arcs() -> None:
    np.testing.assert_allclose(corner_arcs(get_path("co-ptp")), 0.1 * np.arange(1, 17), atol=1e-12)
    for name in ("circle", "sine1", "sine2"):  # smooth: only the end
        c = corner_arcs(get_path(name))
        assert c.tolist() == [get_path(name).polyline_length]
