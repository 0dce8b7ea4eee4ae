"""Input checks shared by the offline and streaming paths."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from myoreach.signal.errors import SignalError


def validate_chunk(chunk: npt.ArrayLike, n_channels: int) -> npt.NDArray[np.float64]:
    """Check a block of samples and return it as float64.

    Args:
        chunk: (n_samples, n_channels) real numbers, n_samples >= 1.
        n_channels: the expected number of channels.

    Returns:
        (n_samples, n_channels) float64 array (the input itself when it already is one).

    Raises:
        SignalError: not 2-D, wrong channel count, empty, not real numbers, NaN or inf.
    """
    if n_channels < 1:
        raise SignalError(f"n_channels must be >= 1, got {n_channels}")
    try:
        arr = np.asarray(chunk)
    except (ValueError, TypeError) as exc:  # ragged nested lists
        raise SignalError(f"chunk is not an array of numbers: {exc}") from None
    if arr.dtype.kind not in "iuf":
        raise SignalError(f"chunk must hold real numbers, got dtype {arr.dtype}")
    if arr.ndim != 2:
        raise SignalError(f"chunk must be (n_samples, n_channels), got shape {arr.shape}")
    if arr.shape[1] != n_channels:
        raise SignalError(f"chunk has {arr.shape[1]} channels, expected {n_channels}")
    if arr.shape[0] == 0:
        raise SignalError("chunk is empty (0 samples)")
    out = np.asarray(arr, dtype=np.float64)
    if not np.isfinite(out).all():
        bad = np.argwhere(~np.isfinite(out))[0]
        raise SignalError(f"chunk contains NaN or inf (first at sample {bad[0]}, channel {bad[1]})")
    return out
