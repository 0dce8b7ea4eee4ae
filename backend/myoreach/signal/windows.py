"""Sliding analysis windows, offline (views of a whole array) and streaming (a buffer).

Window ``k`` covers samples ``[k * increment, k * increment + length)``, so it ends at
sample index ``length - 1 + k * increment``; only complete windows are produced.
Layout is LibEMG's: (n_windows, n_channels, length).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from myoreach.signal.errors import SignalError
from myoreach.signal.validation import validate_chunk

DEFAULT_WINDOW_LENGTH = 450
"""The paper's classifier input: 450 samples (225 ms at 2000 Hz), section 3.3."""

DEFAULT_WINDOW_INCREMENT = 50
"""Default hop between windows [samples] (25 ms at 2000 Hz)."""


def _check_geometry(length: int, increment: int) -> None:
    if length < 1 or increment < 1:
        raise SignalError(f"length and increment must be >= 1, got {length}, {increment}")


def n_windows(n_samples: int, length: int, increment: int) -> int:
    """Number of complete windows in ``n_samples`` samples."""
    _check_geometry(length, increment)
    return 0 if n_samples < length else (n_samples - length) // increment + 1


def window_end_indices(
    n_samples: int,
    length: int = DEFAULT_WINDOW_LENGTH,
    increment: int = DEFAULT_WINDOW_INCREMENT,
) -> npt.NDArray[np.int64]:
    """Index of the last sample of each window of :func:`sliding_windows`.

    Returns:
        (n_windows,) int64: ``length - 1 + k * increment``.
    """
    count = n_windows(n_samples, length, increment)
    return (length - 1 + increment * np.arange(count)).astype(np.int64)


def window_labels(
    labels: npt.ArrayLike,
    length: int = DEFAULT_WINDOW_LENGTH,
    increment: int = DEFAULT_WINDOW_INCREMENT,
) -> npt.NDArray[np.int64]:
    """Label of each window: the per-sample label at the window's last sample (what a live
    classifier sees at that instant).

    Args:
        labels: (n_samples,) per-sample class.

    Returns:
        (n_windows,) int64.
    """
    lab = np.asarray(labels)
    if lab.ndim != 1 or lab.dtype.kind not in "iu":
        raise SignalError(f"labels must be a 1-D integer array, got {lab.dtype} {lab.shape}")
    return lab[window_end_indices(lab.shape[0], length, increment)].astype(np.int64)


def sliding_windows(
    x: npt.ArrayLike,
    length: int = DEFAULT_WINDOW_LENGTH,
    increment: int = DEFAULT_WINDOW_INCREMENT,
) -> npt.NDArray[np.float64]:
    """Cut a signal into overlapping windows (a read-only strided view, no copy).

    Args:
        x: (n_samples, n_channels) signal.
        length: window length [samples].
        increment: hop between window starts [samples].

    Returns:
        (n_windows, n_channels, length) view; ``[k, c, :] = x[k*increment : k*increment +
        length, c]``. Zero windows (shape (0, n_channels, length)) when n_samples < length.

    Raises:
        SignalError: x not 2-D numbers with >= 1 channel, NaN/inf, length or increment < 1.
    """
    _check_geometry(length, increment)
    arr = np.asarray(x) if isinstance(x, np.ndarray) else np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise SignalError(f"x must be (n_samples, n_channels), got shape {arr.shape}")
    n_ch = arr.shape[1]
    if arr.shape[0] > 0:
        arr = validate_chunk(arr, n_ch)
    if arr.shape[0] < length:
        return np.zeros((0, n_ch, length), dtype=np.float64)
    view = np.lib.stride_tricks.sliding_window_view(arr, length, axis=0)
    return view[::increment]


class WindowBuffer:
    """Streaming counterpart of :func:`sliding_windows`.

    Pushing the chunks of a stream returns, concatenated along axis 0, exactly the windows
    :func:`sliding_windows` gives for the whole stream (same positions, same values).

    Args:
        n_channels: channels of every chunk.
        length: window length [samples].
        increment: hop between window starts [samples].
    """

    def __init__(
        self,
        n_channels: int,
        length: int = DEFAULT_WINDOW_LENGTH,
        increment: int = DEFAULT_WINDOW_INCREMENT,
    ) -> None:
        _check_geometry(length, increment)
        if n_channels < 1:
            raise SignalError(f"n_channels must be >= 1, got {n_channels}")
        self.n_channels = n_channels
        self.length = length
        self.increment = increment
        self.reset()

    def reset(self) -> None:
        """Forget every sample (as at construction)."""
        self._buf = np.zeros((0, self.n_channels), dtype=np.float64)
        self._buf_start = 0  # stream index of self._buf[0]
        self._n_seen = 0
        self._next_end = self.length - 1  # stream index where the next window ends
        self._last_ends = np.zeros(0, dtype=np.int64)

    @property
    def n_seen(self) -> int:
        """Samples pushed since construction or the last :meth:`reset`."""
        return self._n_seen

    @property
    def last_end_indices(self) -> npt.NDArray[np.int64]:
        """(n,) stream index of the last sample of each window the last :meth:`push`
        returned (the same numbers :func:`window_end_indices` gives offline)."""
        return self._last_ends.copy()

    @property
    def next_end(self) -> int:
        """Stream index of the last sample of the next window to be produced."""
        return self._next_end

    def push(self, chunk: npt.ArrayLike) -> npt.NDArray[np.float64]:
        """Append samples and return the windows they complete.

        Args:
            chunk: (n_samples, n_channels), n_samples >= 1.

        Returns:
            (n_new_windows, n_channels, length) float64 array (its own memory), possibly
            with 0 windows.

        Raises:
            SignalError: bad chunk (buffer unchanged).
        """
        x = validate_chunk(chunk, self.n_channels)
        buf = np.concatenate((self._buf, x), axis=0) if self._buf.shape[0] else x
        n_seen = self._n_seen + x.shape[0]
        last = n_seen - 1
        if last >= self._next_end:
            count = (last - self._next_end) // self.increment + 1
            first_start = self._next_end - self.length + 1 - self._buf_start
            if count <= 8:  # the live case (one window per chunk): plain slices are cheaper
                out = np.empty((count, self.n_channels, self.length), dtype=np.float64)
                for k in range(count):
                    begin = first_start + k * self.increment
                    out[k] = buf[begin : begin + self.length].T
            else:
                view = np.lib.stride_tricks.sliding_window_view(buf, self.length, axis=0)
                stop = first_start + (count - 1) * self.increment + 1
                out = np.array(view[first_start : stop : self.increment], dtype=np.float64)
            ends = self._next_end + self.increment * np.arange(count, dtype=np.int64)
            self._next_end += count * self.increment
        else:
            out = np.zeros((0, self.n_channels, self.length), dtype=np.float64)
            ends = np.zeros(0, dtype=np.int64)
        # Keep only what the next window needs (nothing, if it starts after this chunk).
        keep_from = max(self._next_end - self.length + 1 - self._buf_start, 0)
        keep_from = min(keep_from, buf.shape[0])
        self._buf = buf[keep_from:].copy()
        self._buf_start += keep_from
        self._n_seen = n_seen
        self._last_ends = ends
        return out
