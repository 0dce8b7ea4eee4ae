"""MVC reference and normalisation."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.signal import SignalError, check_mvc, mvc_from_envelope, normalise


def test_mvc_is_the_percentile_of_each_channel() -> None:
    env = np.column_stack([np.arange(101.0), 2.0 * np.arange(101.0)])  # 0..100, 0..200
    np.testing.assert_allclose(mvc_from_envelope(env, percentile=99.0), [99.0, 198.0])
    np.testing.assert_allclose(mvc_from_envelope(env, percentile=100.0), [100.0, 200.0])
    np.testing.assert_allclose(mvc_from_envelope(env), [99.0, 198.0])  # default 99th


def test_normalise_divides_per_channel() -> None:
    env = np.array([[1.0, 4.0], [2.0, 8.0]])
    np.testing.assert_allclose(normalise(env, [2.0, 4.0]), [[0.5, 1.0], [1.0, 2.0]])


def test_mvc_then_normalise_puts_the_percentile_at_one() -> None:
    env = np.abs(np.random.default_rng(0).standard_normal((5000, 3))) * [1e-4, 2e-4, 5e-5]
    norm = normalise(env, mvc_from_envelope(env, 95.0))
    np.testing.assert_allclose(np.percentile(norm, 95.0, axis=0), 1.0, rtol=1e-12)


@pytest.mark.parametrize(
    ("env", "pct", "message"),
    [
        (np.zeros((10, 2)), 99.0, r"not positive on channel\(s\) \[0, 1\]"),
        (np.column_stack([np.ones(10), np.zeros(10)]), 99.0, r"channel\(s\) \[1\]"),
        (np.ones((10, 2)), 0.0, "percentile"),
        (np.ones((10, 2)), 101.0, "percentile"),
        (np.ones(10), 99.0, "non-empty"),
        (np.ones((0, 2)), 99.0, "non-empty"),
        (np.full((3, 2), np.nan), 99.0, "NaN or inf"),
    ],
)
def test_bad_mvc_input(env: np.ndarray, pct: float, message: str) -> None:
    with pytest.raises(SignalError, match=message):
        mvc_from_envelope(env, pct)


def test_bad_normalise_input() -> None:
    with pytest.raises(SignalError, match=r"shape \(2,\)"):
        normalise(np.ones((3, 2)), [1.0, 1.0, 1.0])
    with pytest.raises(SignalError, match="> 0"):
        normalise(np.ones((3, 2)), [1.0, 0.0])
    with pytest.raises(SignalError, match="NaN or inf"):
        normalise(np.full((3, 2), np.inf), [1.0, 1.0])
    with pytest.raises(SignalError):
        check_mvc(["a", "b"], 2)
