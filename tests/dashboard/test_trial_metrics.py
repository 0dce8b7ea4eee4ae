"""Trial metrics (paper Eq. 16-19, SPARC) pinned to hand-computed values."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.tasks import WORKSPACE_CENTER, get_path
from myoreach_dashboard.trial_metrics import MetricsError, compute_trial_metrics, sparc


def _circle(radius: float, n: int) -> np.ndarray:
    a = np.pi / 2 - np.linspace(0.0, 2 * np.pi, n)  # clockwise from target 1, as the path
    return WORKSPACE_CENTER + radius * np.column_stack([np.cos(a), np.sin(a)])


def test_on_path_at_constant_speed() -> None:
    path = get_path("circle")
    n = 2001
    xy = _circle(0.1, n)
    t = np.linspace(0.0, 8.0, n)
    m = compute_trial_metrics(t, xy, path)
    assert m["smoothness"] == pytest.approx(1.0, abs=1e-6)
    assert m["range_deviation"] == pytest.approx(1.0, abs=1e-6)
    assert m["normalized_path_length"] == pytest.approx(1.0, abs=1e-5)
    assert m["mean_speed"] == pytest.approx(2 * np.pi * 0.1 / 8.0, rel=1e-5)
    assert m["movement_time"] == pytest.approx(8.0)


def test_constant_offset_gives_hand_computed_range_deviation() -> None:
    path = get_path("circle")
    d, n = 0.01, 1001
    xy = _circle(0.1 + d, n)
    m = compute_trial_metrics(np.linspace(0.0, 8.0, n), xy, path)
    # Every sample is d from the path: Rx = (1/L) sqrt(N d^2 / (N - 1)).
    rx = np.sqrt(n * d**2 / (n - 1)) / (2 * np.pi * 0.1)
    assert m["range_deviation"] == pytest.approx(1.0 / (1.0 + rx), rel=1e-4)
    # Length of the 1000-chord polygon of radius 0.11 over the circle's length.
    chord = 2 * 0.11 * np.sin(np.pi / (n - 1)) * (n - 1)
    assert m["normalized_path_length"] == pytest.approx(chord / (2 * np.pi * 0.1), rel=1e-5)


def test_smoothness_is_mean_over_max_speed() -> None:
    path = get_path("sine2")
    x = np.linspace(-0.2, 0.2, 5)
    xy = np.column_stack([x, 0.1 * np.sin(5 * np.pi * x) - 0.525])
    t = np.array([0.0, 1.0, 2.0, 4.0, 5.0])
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    m = compute_trial_metrics(t, xy, path)
    assert m["smoothness"] == pytest.approx((step.sum() / 5.0) / (step / np.diff(t)).max())


def test_sparc_prefers_one_smooth_movement_to_submovements() -> None:
    fs = 100.0
    t = np.arange(0.0, 2.0, 1 / fs)
    bell = np.exp(-((t - 1.0) ** 2) / (2 * 0.15**2))
    bumps = sum(np.exp(-((t - c) ** 2) / (2 * 0.07**2)) for c in (0.5, 1.0, 1.5))
    s_bell, s_bumps = sparc(bell, fs), sparc(bumps, fs)
    assert s_bell < 0 and s_bumps < 0
    assert s_bumps < s_bell - 0.5


def test_sparc_of_a_gaussian_matches_its_analytic_spectrum() -> None:
    # |FFT| of a Gaussian of std sigma is exp(-(2 pi f sigma)^2 / 2): integrate that curve's
    # arc length on [0, f_c], f normalised by f_c, with f_c where it falls to 0.05.
    fs, sigma = 200.0, 0.1
    t = np.arange(0.0, 4.0, 1 / fs)
    speed = np.exp(-((t - 2.0) ** 2) / (2 * sigma**2))
    fc = np.sqrt(-2 * np.log(0.05)) / (2 * np.pi * sigma)
    f = np.linspace(0.0, fc, 20001)
    mag = np.exp(-((2 * np.pi * f * sigma) ** 2) / 2)
    expected = -np.sum(np.hypot(np.diff(f) / fc, np.diff(mag)))
    assert sparc(speed, fs) == pytest.approx(expected, abs=0.01)


@pytest.mark.parametrize(
    ("t", "xy", "message"),
    [
        (np.arange(2.0), np.zeros((2, 2)), "at least 3"),
        (np.arange(4.0), np.zeros((3, 2)), "expected"),
        (np.array([0.0, 1.0, 1.0]), np.zeros((3, 2)), "increasing"),
        (np.arange(3.0), np.array([[0, 0], [np.nan, 0], [0, 0]]), "non-finite"),
    ],
)
def test_bad_trajectories_raise(t, xy, message) -> None:
    with pytest.raises(MetricsError, match=message):
        compute_trial_metrics(t, xy, get_path("circle"))
