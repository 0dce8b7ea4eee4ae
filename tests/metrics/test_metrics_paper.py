"""The paper's metrics (Eq. 16–19) on trajectories with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.metrics import (
    compute_metrics,
    lowpass_positions,
    normalized_path_length,
    range_deviation,
    range_error,
    smoothness,
    speeds,
    trajectory_length,
)
from myoreach.tasks import get_path

C = np.array([0.0, -0.525])


def _circle(radius: float, n: int = 601, duration: float = 10.0) -> tuple[np.ndarray, np.ndarray]:
    """One clockwise turn from the top at constant speed."""
    t = np.linspace(0.0, duration, n)
    th = np.pi / 2 - 2 * np.pi * t / duration
    return t, C + radius * np.column_stack([np.cos(th), np.sin(th)])


def test_speeds_hand_computed() -> None:
    t = np.array([0.0, 1.0, 3.0, 4.0])
    xy = np.array([[0.0, 0.0], [3.0, 4.0], [3.0, 4.0], [3.0, 5.0]])
    # ends one-sided: |(3,4)|/1 = 5 and |(0,1)|/1 = 1; inside: np.gradient's non-uniform
    # second-order central formula.
    v = speeds(t, xy)
    ref = np.linalg.norm(np.gradient(xy, t, axis=0), axis=1)
    np.testing.assert_allclose(v, ref)
    assert v[0] == pytest.approx(5.0)
    assert v[-1] == pytest.approx(1.0)
    # Uniform steps: plain central differences.
    t = np.arange(5) * 0.5
    xy = np.column_stack([t**2, np.zeros(5)])
    np.testing.assert_allclose(speeds(t, xy), [0.5, 1.0, 2.0, 3.0, 3.5])


def test_circle_at_constant_speed_is_perfect() -> None:
    t, xy = _circle(0.1)
    path = get_path("circle")
    assert smoothness(t, xy) == pytest.approx(1.0, abs=1e-4)
    assert range_deviation(xy, path) == pytest.approx(1.0, abs=1e-5)
    assert normalized_path_length(xy, path) == pytest.approx(1.0, abs=1e-4)
    m = compute_metrics(t, xy, path)
    assert m.smoothness == pytest.approx(1.0, abs=1e-4)
    assert m.range_deviation == pytest.approx(1.0, abs=1e-5)
    assert m.normalized_path_length == pytest.approx(1.0, abs=1e-4)
    assert m.mean_speed == pytest.approx(2 * np.pi * 0.1 / 10.0, rel=1e-4)
    assert m.duration == 10.0
    assert m.n_speed_peaks == 0  # flat profile: no interior peak
    assert m.movement_time == pytest.approx(10.0)


def test_offset_circle_known_rx() -> None:
    delta = 0.01
    _, xy = _circle(0.1 + delta)
    path = get_path("circle")
    n = xy.shape[0]
    rx = delta * np.sqrt(n / (n - 1)) / (2 * np.pi * 0.1)
    assert range_error(xy, path) == pytest.approx(rx, rel=1e-4)
    assert range_deviation(xy, path) == pytest.approx(1 / (1 + rx), rel=1e-6)
    # Polygon of n - 1 chords on radius 0.11: 2 (n-1) r sin(π/(n-1)), over 2π 0.1.
    lr = 2 * (n - 1) * 0.11 * np.sin(np.pi / (n - 1))
    assert trajectory_length(xy) == pytest.approx(lr, rel=1e-12)
    assert normalized_path_length(xy, path) == pytest.approx(lr / (0.2 * np.pi), rel=1e-9)


def test_offset_co_ptp_leg_known_rx() -> None:
    # 5 mm to the right of leg 1, from 2 cm to 10 cm out: Δs = 5 mm everywhere.
    s = np.linspace(0.02, 0.1, 81)
    xy = C + np.column_stack([np.full_like(s, 0.005), s])
    path = get_path("co-ptp")
    rx = 0.005 * np.sqrt(81 / 80) / 1.6
    assert range_error(xy, path) == pytest.approx(rx, rel=1e-12)
    assert normalized_path_length(xy, path) == pytest.approx(0.08 / 1.6, rel=1e-12)


def test_smoothness_hand_computed() -> None:
    # Speeds (gradient) 1, 1, 2, 3, 3 → mean 2, max 3.
    t = np.arange(5.0)
    x = np.array([0.0, 1.0, 2.0, 5.0, 8.0])
    xy = np.column_stack([x, np.zeros(5)])
    np.testing.assert_allclose(speeds(t, xy), [1.0, 1.0, 2.0, 3.0, 3.0])
    assert smoothness(t, xy) == pytest.approx(2.0 / 3.0)


@pytest.mark.parametrize(
    ("t", "xy", "match"),
    [
        (np.arange(2.0), np.zeros((2, 2)), "at least 3"),
        (np.arange(4.0), np.zeros((4, 3)), "shape"),
        (np.arange(4.0), np.zeros((5, 2)), "4 times but 5"),
        (np.array([0.0, 1.0, 1.0, 2.0]), np.zeros((4, 2)), "strictly increasing"),
        (np.array([0.0, 2.0, 1.0, 3.0]), np.zeros((4, 2)), "strictly increasing"),
        (np.array([0.0, 1.0, np.nan, 3.0]), np.zeros((4, 2)), "finite"),
        (np.arange(4.0), np.array([[0, 0], [0, np.inf], [0, 0], [0, 0]]), "finite"),
        (np.zeros((4, 1)), np.zeros((4, 2)), "shape"),
    ],
)
def test_bad_trajectories_rejected(t: np.ndarray, xy: np.ndarray, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        compute_metrics(t, xy, get_path("circle"))


def test_stationary_trajectory_undefined_smoothness() -> None:
    t = np.arange(10) / 60.0
    xy = np.tile(C, (10, 1))
    m = compute_metrics(t, xy, get_path("circle"))
    d = m.as_dict()
    assert d["smoothness"] is None
    assert d["sparc"] is None
    assert d["max_speed"] == 0.0
    assert d["movement_time"] == 0.0
    assert d["n_speed_peaks"] == 0
    # The centre is 0.1 m (minus the polyline chord error, < 1 µm) from the circle.
    assert d["range_error"] == pytest.approx(0.1 * np.sqrt(10 / 9) / (0.2 * np.pi), rel=1e-5)


def test_as_dict_keys() -> None:
    t, xy = _circle(0.1, n=61)
    d = compute_metrics(t, xy, get_path("circle")).as_dict()
    for key in (
        "smoothness",
        "range_deviation",
        "normalized_path_length",
        "sparc",
        "n_speed_peaks",
        "movement_time",
        "mean_speed",
        "max_speed",
        "duration",
    ):
        assert key in d
    assert d["path"] == "circle"
    assert d["n_samples"] == 61


def test_lowpass_removes_sensor_noise_from_speed_metrics() -> None:
    t, xy = _circle(0.1, n=601)
    noisy = xy + np.random.default_rng(0).normal(0.0, 2e-4, xy.shape)
    path = get_path("circle")
    raw = compute_metrics(t, noisy, path)
    filt = compute_metrics(t, noisy, path, lowpass_hz=2.0)
    assert raw.smoothness < 0.8  # noise inflates the max speed
    assert filt.smoothness > 0.9
    assert raw.n_speed_peaks > 50
    assert filt.n_speed_peaks < raw.n_speed_peaks / 5
    # Path metrics always use the raw samples.
    assert filt.range_error == raw.range_error
    assert filt.normalized_path_length == raw.normalized_path_length
    # A clean constant-speed circle is left alone (away from the ends).
    clean = lowpass_positions(t, xy, 2.0)
    np.testing.assert_allclose(clean[60:-60], xy[60:-60], atol=2e-6)
    with pytest.raises(ValueError, match="cut-off"):
        compute_metrics(t, noisy, path, lowpass_hz=40.0)
    with pytest.raises(ValueError, match="more than"):
        lowpass_positions(t[:5], xy[:5], 2.0)
