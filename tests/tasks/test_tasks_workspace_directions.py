"""Workspace, regions, directions and targets against hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.tasks import (
    DEFAULT_WORKSPACE,
    DIRECTIONS,
    TARGETS,
    WORKSPACE_CENTER,
    WORKSPACE_SIZE,
    Workspace,
    direction_class,
    direction_classes,
)


def test_workspace_bounds() -> None:
    assert np.allclose(WORKSPACE_CENTER, [0.0, -0.525])
    assert WORKSPACE_SIZE == (0.6, 0.3)
    np.testing.assert_allclose(DEFAULT_WORKSPACE.lower, [-0.3, -0.675])
    np.testing.assert_allclose(DEFAULT_WORKSPACE.upper, [0.3, -0.375])


def test_contains() -> None:
    ws = DEFAULT_WORKSPACE
    assert ws.contains([0.0, -0.525])
    assert ws.contains([0.3, -0.375])  # corner: borders included
    assert not ws.contains([0.31, -0.525])
    assert not ws.contains([0.0, -0.36])
    mask = ws.contains_points([[0.0, -0.525], [-0.35, -0.5], [0.1, -0.7]])
    assert mask.tolist() == [True, False, False]


def test_regions_are_thirds_along_x() -> None:
    ws = DEFAULT_WORKSPACE
    assert ws.region_of([-0.25, -0.5]) == "L"
    assert ws.region_of([-0.1001, -0.6]) == "L"
    assert ws.region_of([-0.1, -0.6]) == "M"
    assert ws.region_of([0.0, -0.4]) == "M"
    assert ws.region_of([0.1, -0.6]) == "M"
    assert ws.region_of([0.1001, -0.6]) == "R"
    assert ws.region_of([0.5, -0.6]) == "R"  # beyond the border: still the right third
    assert ws.regions_of([[-0.2, -0.5], [0.0, -0.5], [0.2, -0.5]]) == ["L", "M", "R"]


def test_workspace_rejects_bad_input() -> None:
    with pytest.raises(ValueError, match="shape"):
        DEFAULT_WORKSPACE.contains([1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="finite"):
        DEFAULT_WORKSPACE.region_of([np.nan, 0.0])
    with pytest.raises(ValueError, match="positive"):
        Workspace(size=(0.6, -0.3))


def test_directions_order_and_angles() -> None:
    assert DIRECTIONS.shape == (9, 2)
    np.testing.assert_array_equal(DIRECTIONS[0], [0.0, 0.0])
    np.testing.assert_allclose(np.linalg.norm(DIRECTIONS[1:], axis=1), 1.0)
    np.testing.assert_array_equal(DIRECTIONS[1], [0.0, 1.0])  # forward = +y
    np.testing.assert_array_equal(DIRECTIONS[3], [1.0, 0.0])  # right = +x
    np.testing.assert_array_equal(DIRECTIONS[5], [0.0, -1.0])  # back
    np.testing.assert_array_equal(DIRECTIONS[7], [-1.0, 0.0])  # left
    h = np.sqrt(0.5)
    np.testing.assert_allclose(DIRECTIONS[2], [h, h])  # forward-right
    np.testing.assert_allclose(DIRECTIONS[4], [h, -h])  # back-right
    np.testing.assert_allclose(DIRECTIONS[6], [-h, -h])
    np.testing.assert_allclose(DIRECTIONS[8], [-h, h])
    # Clockwise seen from above: the cross product of consecutive directions is -sin(45°).
    for k in range(1, 9):
        a, b = DIRECTIONS[k], DIRECTIONS[k % 8 + 1]
        assert a[0] * b[1] - a[1] * b[0] == pytest.approx(-h)


def test_direction_class() -> None:
    assert direction_class([0.0, 0.0]) == 0
    assert direction_class([0.0, 2.0]) == 1
    assert direction_class([1e-3, 0.0]) == 3
    assert direction_class([-1.0, 0.0]) == 7
    assert direction_class([1.0, -1.0]) == 4
    # 20° below +y towards +x is still "forward"; 25° is "forward-right".
    for deg, cls in ((20.0, 1), (25.0, 2), (70.0, 3), (-170.0, 5), (210.0, 6)):
        a = np.deg2rad(90.0 - deg)
        assert direction_class([np.cos(a), np.sin(a)]) == cls, deg
    np.testing.assert_array_equal(direction_classes(DIRECTIONS * 3.0), np.arange(9))
    with pytest.raises(ValueError, match="shape"):
        direction_class([1.0, 2.0, 3.0])


def test_targets() -> None:
    assert TARGETS.shape == (9, 2)
    np.testing.assert_allclose(TARGETS[0], [0.0, -0.525])
    np.testing.assert_allclose(TARGETS[1], [0.0, -0.425])
    np.testing.assert_allclose(TARGETS[3], [0.1, -0.525])
    np.testing.assert_allclose(TARGETS[6], [-0.1 * np.sqrt(0.5), -0.525 - 0.1 * np.sqrt(0.5)])
    np.testing.assert_allclose(np.linalg.norm(TARGETS[1:] - TARGETS[0], axis=1), 0.1)
    assert DEFAULT_WORKSPACE.contains_points(TARGETS).all()


def test_the_nearest_region_rule():
    from myoreach.tasks import nearest_region

    assert nearest_region("R", ["R", "M"]) == "R"  # its own first
    assert nearest_region("R", ["L", "M"]) == "M"
    assert nearest_region("M", ["R", "L"]) == "L"  # M borders both: L first
    assert nearest_region("L", ["R"]) == "R"
    assert nearest_region("L", []) is None
    with pytest.raises(ValueError, match="unknown region"):
        nearest_region("X", ["L"])
