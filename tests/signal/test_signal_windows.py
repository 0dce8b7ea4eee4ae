"""Sliding windows: counts, positions, labels, and the streaming buffer."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.signal import (
    SignalError,
    WindowBuffer,
    n_windows,
    sliding_windows,
    window_end_indices,
    window_labels,
)


def _ramp(n: int, n_ch: int = 3) -> np.ndarray:
    """x[i, c] = 1000 c + i: every value names its sample and channel."""
    return (np.arange(n)[:, None] + 1000.0 * np.arange(n_ch)[None, :]).astype(np.float64)


def test_default_geometry_counts_and_ends() -> None:
    # 2000 samples, length 450, increment 50: (2000 - 450) // 50 + 1 = 32 windows.
    assert n_windows(2000, 450, 50) == 32
    ends = window_end_indices(2000)
    assert ends.shape == (32,)
    assert ends[0] == 449 and ends[1] == 499 and ends[-1] == 449 + 31 * 50 == 1999
    assert sliding_windows(_ramp(2000)).shape == (32, 3, 450)


def test_window_contents_and_positions() -> None:
    x = _ramp(23)
    w = sliding_windows(x, length=5, increment=4)
    # windows start at 0, 4, 8, 12, 16 (16 + 5 = 21 <= 23); 20 + 5 > 23.
    assert w.shape == (5, 3, 5)
    np.testing.assert_array_equal(w[2, 1], 1000.0 + np.arange(8, 13))
    np.testing.assert_array_equal(window_end_indices(23, 5, 4), [4, 8, 12, 16, 20])
    for k, end in enumerate(window_end_indices(23, 5, 4)):
        np.testing.assert_array_equal(w[k].T, x[end - 4 : end + 1])


def test_sliding_windows_is_a_read_only_view() -> None:
    x = _ramp(100)
    w = sliding_windows(x, 10, 3)
    assert np.shares_memory(w, x)
    assert not w.flags.writeable


def test_too_short_gives_zero_windows() -> None:
    assert sliding_windows(_ramp(449), 450, 50).shape == (0, 3, 450)
    assert sliding_windows(np.zeros((0, 2)), 450, 50).shape == (0, 2, 450)
    assert window_end_indices(449).shape == (0,)
    assert sliding_windows(_ramp(450), 450, 50).shape == (1, 3, 450)


def test_window_labels_take_the_last_sample() -> None:
    labels = np.repeat(np.arange(4), 10).astype(np.int8)  # 0*10, 1*10, 2*10, 3*10
    np.testing.assert_array_equal(window_labels(labels, 10, 5), [0, 1, 1, 2, 2, 3, 3])
    with pytest.raises(SignalError, match="1-D integer"):
        window_labels(np.zeros(10), 5, 5)


@pytest.mark.parametrize(("length", "increment"), [(450, 50), (5, 1), (5, 7), (8, 8), (1, 1)])
@pytest.mark.parametrize("seed", [0, 1])
def test_window_buffer_equals_offline(length: int, increment: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    x = rng.standard_normal((1300, 4))
    buf = WindowBuffer(4, length, increment)
    got, ends, i = [], [], 0
    while i < len(x):
        n = int(rng.choice([1, 1, 2, 7, 49, 50, 333]))
        got.append(buf.push(x[i : i + n]))
        ends.append(buf.last_end_indices)
        assert ends[-1].shape == (got[-1].shape[0],)
        i += n
    np.testing.assert_array_equal(
        np.concatenate(ends), window_end_indices(len(x), length, increment)
    )
    assert all(g.shape[1:] == (4, length) for g in got)
    windows = np.concatenate(got)
    np.testing.assert_array_equal(windows, sliding_windows(x, length, increment))
    assert buf.n_seen == len(x)
    assert buf.next_end == length - 1 + increment * n_windows(len(x), length, increment)


def test_window_buffer_output_owns_its_memory() -> None:
    buf = WindowBuffer(2, 4, 2)
    x = np.arange(20.0).reshape(10, 2)
    w = buf.push(x)
    assert w.shape == (4, 2, 4) and not np.shares_memory(w, x)
    w[:] = -1.0  # writing to the output must not touch the buffer's samples
    nxt = buf.push(np.arange(4.0).reshape(2, 2))  # window 4 = samples 8..11
    np.testing.assert_array_equal(nxt[0, 0], [16.0, 18.0, 0.0, 2.0])


def test_window_buffer_keeps_bounded_memory() -> None:
    buf = WindowBuffer(3, 450, 50)
    for _ in range(200):
        buf.push(np.zeros((50, 3)))
    assert buf._buf.shape[0] < 450


def test_window_buffer_rejects_bad_chunks_and_keeps_state() -> None:
    buf = WindowBuffer(3, 5, 2)
    buf.push(np.ones((3, 3)))
    for bad in (np.ones((2, 4)), np.zeros((0, 3)), np.full((2, 3), np.nan)):
        with pytest.raises(SignalError):
            buf.push(bad)
    assert buf.n_seen == 3
    assert buf.push(np.ones((2, 3))).shape == (1, 3, 5)


def test_window_buffer_reset() -> None:
    buf = WindowBuffer(1, 3, 1)
    buf.push(np.ones((5, 1)))
    buf.reset()
    assert buf.n_seen == 0 and buf.push(np.ones((2, 1))).shape == (0, 1, 3)


@pytest.mark.parametrize(("length", "increment"), [(0, 1), (5, 0), (-3, 2)])
def test_bad_geometry(length: int, increment: int) -> None:
    with pytest.raises(SignalError, match="length and increment"):
        sliding_windows(_ramp(10), length, increment)
    with pytest.raises(SignalError, match="length and increment"):
        WindowBuffer(2, length, increment)


def test_bad_signal() -> None:
    with pytest.raises(SignalError):
        sliding_windows(np.zeros(100))
    bad = _ramp(600)
    bad[10, 1] = np.inf
    with pytest.raises(SignalError, match="NaN or inf"):
        sliding_windows(bad)
    with pytest.raises(SignalError):
        WindowBuffer(0)
