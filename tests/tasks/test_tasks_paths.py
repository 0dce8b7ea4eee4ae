"""The four paths of section 4.2: lengths, shapes, distances."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from myoreach.tasks import DEFAULT_WORKSPACE, PATH_NAMES, TARGETS, get_path, sine_arc_length
from myoreach.tasks.paths import CHORD_TOLERANCE, MAX_STEP

C = np.array([0.0, -0.525])


def _quad_sine_length(k: float) -> float:
    val, _ = quad(
        lambda x: np.sqrt(1.0 + (0.1 * k * np.cos(k * x)) ** 2),
        -0.2,
        0.2,
        limit=400,
        epsabs=1e-13,
        epsrel=1e-13,
    )
    return float(val)


def test_path_names() -> None:
    assert PATH_NAMES == ("circle", "co-ptp", "sine1", "sine2")
    with pytest.raises(ValueError, match="circle, co-ptp, sine1, sine2"):
        get_path("square")


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("circle", 2.0 * np.pi * 0.1),
        ("co-ptp", 1.6),
        ("sine1", _quad_sine_length(10.0 * np.pi)),
        ("sine2", _quad_sine_length(5.0 * np.pi)),
    ],
)
def test_lengths(name: str, expected: float) -> None:
    p = get_path(name)
    assert p.length == pytest.approx(expected, rel=1e-12)
    # The polyline lies within 1 µm of the curve; its length is a hair shorter.
    assert p.polyline_length == pytest.approx(expected, rel=5e-6)
    assert p.polyline_length <= expected + 1e-12


def test_sine_length_values() -> None:
    # Independent values: quad above; also ~0.922 m and ~0.585 m by eye from Fig. 24's scale.
    assert get_path("sine1").length == pytest.approx(0.92195706, abs=1e-8)
    assert get_path("sine2").length == pytest.approx(0.58547819, abs=1e-8)
    # Partial range, not a whole number of periods.
    k = 7.0
    ref, _ = quad(lambda x: np.sqrt(1.0 + (0.3 * k * np.cos(k * x)) ** 2), 0.1, 0.9)
    assert sine_arc_length(0.3, k, 0.1, 0.9) == pytest.approx(ref, rel=1e-10)


def test_circle_shape() -> None:
    p = get_path("circle")
    r = np.linalg.norm(p.points - C, axis=1)
    np.testing.assert_allclose(r, 0.1, atol=1e-12)
    assert p.closed
    np.testing.assert_allclose(p.start, TARGETS[1], atol=1e-15)
    np.testing.assert_allclose(p.end, p.start)
    # Clockwise seen from above: the signed area is negative.
    x, y = p.points[:, 0], p.points[:, 1] - C[1]
    assert 0.5 * np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]) == pytest.approx(-np.pi * 0.01, rel=1e-4)
    # A quarter of the way along is target 3 (right).
    np.testing.assert_allclose(p.point_at(p.polyline_length / 4), TARGETS[3], atol=1e-6)


def test_co_ptp_shape() -> None:
    p = get_path("co-ptp")
    assert p.closed
    np.testing.assert_allclose(p.start, C)
    np.testing.assert_allclose(p.end, C)
    for k in range(1, 9):
        np.testing.assert_allclose(p.point_at(0.2 * k - 0.1), TARGETS[k], atol=1e-12)
        np.testing.assert_allclose(p.point_at(0.2 * k), C, atol=1e-12)
    # Halfway along the 3rd outgoing leg.
    np.testing.assert_allclose(p.point_at(0.45), C + np.array([0.05, 0.0]), atol=1e-12)


@pytest.mark.parametrize(("name", "k"), [("sine1", 10.0 * np.pi), ("sine2", 5.0 * np.pi)])
def test_sine_shape(name: str, k: float) -> None:
    p = get_path(name)
    x, y = p.points[:, 0], p.points[:, 1]
    np.testing.assert_allclose(y, 0.1 * np.sin(k * x) - 0.525, atol=1e-12)
    assert not p.closed
    np.testing.assert_allclose(p.start, [-0.2, -0.525], atol=1e-12)
    np.testing.assert_allclose(p.end, [0.2, -0.525], atol=1e-12)
    assert np.all(np.diff(x) > 0)
    assert y.max() == pytest.approx(-0.425, abs=1e-6)
    assert y.min() == pytest.approx(-0.625, abs=1e-6)


@pytest.mark.parametrize("name", PATH_NAMES)
def test_paths_inside_workspace(name: str) -> None:
    assert DEFAULT_WORKSPACE.contains_points(get_path(name).points).all()


def test_points_read_only() -> None:
    p = get_path("circle")
    with pytest.raises(ValueError, match="read-only"):
        p.points[0, 0] = 1.0


def test_distance_hand_made_points() -> None:
    circle = get_path("circle")
    d = circle.distance(
        [C, C + np.array([0.3, 0.0]), C + np.array([0.0, 0.05]), C + np.array([0.06, 0.08])]
    )
    np.testing.assert_allclose(d, [0.1, 0.2, 0.05, 0.0], atol=CHORD_TOLERANCE)
    co = get_path("co-ptp")
    h = np.sqrt(0.5)
    pts = [
        C,  # on every leg
        C + np.array([0.01, 0.08]),  # 0.01 from leg 1 (x = 0); leg 2 is 0.07/√2 away
        C + np.array([0.2, 0.0]),  # 0.1 beyond target 3
        C + np.array([0.0, -0.15]),  # 0.05 beyond target 5
        C + 0.05 * np.array([h, h]) + 0.01 * np.array([h, -h]),  # 0.01 off leg 2
    ]
    np.testing.assert_allclose(co.distance(pts), [0.0, 0.01, 0.1, 0.05, 0.01], atol=1e-12)
    s1 = get_path("sine1")
    # Crest at x = 0.05 (y = -0.425); a point 0.02 above it (convex side) is 0.02 away, up to
    # the polyline's chord error at the crest.
    assert s1.distance([0.05, -0.405])[0] == pytest.approx(0.02, abs=CHORD_TOLERANCE)
    # Beyond the left end along -x.
    assert s1.distance([-0.25, -0.525])[0] == pytest.approx(0.05, abs=1e-6)


@pytest.mark.parametrize("name", PATH_NAMES)
def test_distance_matches_brute_force(name: str) -> None:
    p = get_path(name)
    rng = np.random.default_rng(1)
    q = rng.uniform(DEFAULT_WORKSPACE.lower - 0.05, DEFAULT_WORKSPACE.upper + 0.05, (200, 2))
    q = np.vstack([q, p.points[::97] + rng.normal(0.0, 1e-3, (len(p.points[::97]), 2)), [C]])
    a, b = p.points[:-1], p.points[1:]
    ab = b - a
    t = np.clip(((q[:, None, :] - a) * ab).sum(-1) / (ab * ab).sum(-1), 0.0, 1.0)
    ref = np.linalg.norm(q[:, None, :] - (a + t[..., None] * ab), axis=-1).min(axis=1)
    np.testing.assert_allclose(p.distance(q), ref, rtol=0, atol=1e-15)


def test_distance_bad_input() -> None:
    p = get_path("sine2")
    with pytest.raises(ValueError, match="shape"):
        p.distance(np.zeros((4, 3)))
    with pytest.raises(ValueError, match="finite"):
        p.distance([[0.0, np.inf]])


def test_chord_error_and_step() -> None:
    mid = lambda p: 0.5 * (p.points[1:] + p.points[:-1])  # noqa: E731
    circle = get_path("circle")
    r = np.linalg.norm(mid(circle) - C, axis=1)
    assert 0.1 - r.min() <= CHORD_TOLERANCE
    for name, k in (("sine1", 10.0 * np.pi), ("sine2", 5.0 * np.pi)):
        p = get_path(name)
        m = mid(p)
        # Vertical gap times the cosine of the slope: the normal distance to first order.
        gap = np.abs(m[:, 1] - (0.1 * np.sin(k * m[:, 0]) - 0.525))
        normal = gap / np.sqrt(1.0 + (0.1 * k * np.cos(k * m[:, 0])) ** 2)
        assert normal.max() <= CHORD_TOLERANCE
        assert normal.max() >= 0.5 * CHORD_TOLERANCE  # not needlessly dense
    for name in PATH_NAMES:
        steps = np.linalg.norm(np.diff(get_path(name).points, axis=0), axis=1)
        assert steps.max() <= MAX_STEP + 1e-12
        assert steps.min() > 0.0


def test_points_at() -> None:
    p = get_path("co-ptp")
    pts = p.points_at([-1.0, 0.05, 0.1, 0.45, 9.0])
    expected = [C, C + np.array([0.0, 0.05]), TARGETS[1], C + np.array([0.05, 0.0]), C]
    np.testing.assert_allclose(pts, expected, atol=1e-12)
    with pytest.raises(ValueError, match="shape"):
        p.points_at(np.zeros((2, 2)))
