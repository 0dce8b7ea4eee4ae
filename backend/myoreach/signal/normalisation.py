"""MVC normalisation: envelope amplitudes as fractions of a maximum voluntary contraction."""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from myoreach.signal.errors import SignalError

DEFAULT_MVC_PERCENTILE = 99.0
"""Percentile of the MVC-trial envelope taken as the MVC reference (robust to spikes)."""


def mvc_from_envelope(
    envelope: npt.ArrayLike, percentile: float = DEFAULT_MVC_PERCENTILE
) -> npt.NDArray[np.float64]:
    """MVC reference of each channel from the envelope of an MVC trial.

    Args:
        envelope: (n_samples, n_channels) rectified, low-passed signal of the MVC
            contractions (e.g. ``preprocess(x_mvc, cfg).envelope``) [V].
        percentile: percentile of each channel's envelope taken as its MVC, in (0, 100]
            (100 = the peak).

    Returns:
        (n_channels,) MVC reference [V], every entry > 0.

    Raises:
        SignalError: bad shape, NaN/inf, percentile out of range, or a channel whose
            reference is not positive (a flat or disconnected channel).
    """
    env = np.asarray(envelope, dtype=np.float64) if _is_numeric(envelope) else None
    if env is None or env.ndim != 2 or env.shape[0] == 0 or env.shape[1] == 0:
        shape = None if env is None else env.shape
        raise SignalError(
            f"envelope must be a non-empty (n_samples, n_channels) array, got {shape}"
        )
    if not np.isfinite(env).all():
        raise SignalError("envelope contains NaN or inf")
    if not (0.0 < percentile <= 100.0):
        raise SignalError(f"percentile must be in (0, 100], got {percentile}")
    mvc = np.percentile(env, percentile, axis=0)
    flat = np.flatnonzero(mvc <= 0.0)
    if flat.size:
        raise SignalError(f"MVC reference is not positive on channel(s) {flat.tolist()}")
    return np.asarray(mvc, dtype=np.float64)


def check_mvc(mvc: npt.ArrayLike, n_channels: int) -> npt.NDArray[np.float64]:
    """Validate an MVC vector: (n_channels,), finite, every entry > 0.

    Returns:
        (n_channels,) float64 copy.

    Raises:
        SignalError: wrong shape, NaN/inf, or an entry <= 0.
    """
    if not _is_numeric(mvc):
        raise SignalError("mvc must be an array of real numbers")
    ref = np.array(mvc, dtype=np.float64)
    if ref.shape != (n_channels,):
        raise SignalError(f"mvc must have shape ({n_channels},), got {ref.shape}")
    if not np.isfinite(ref).all() or (ref <= 0.0).any():
        raise SignalError(f"mvc entries must be finite and > 0, got {ref.tolist()}")
    return ref


def normalise(envelope: npt.ArrayLike, mvc: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """Divide each channel of ``envelope`` by its MVC reference.

    Args:
        envelope: (n_samples, n_channels) [V].
        mvc: (n_channels,) MVC reference [V], entries > 0.

    Returns:
        (n_samples, n_channels) envelope as a fraction of MVC [1].

    Raises:
        SignalError: shapes disagree, NaN/inf, or a non-positive MVC entry.
    """
    env = np.asarray(envelope, dtype=np.float64) if _is_numeric(envelope) else None
    if env is None or env.ndim != 2:
        raise SignalError("envelope must be a (n_samples, n_channels) array of numbers")
    if not np.isfinite(env).all():
        raise SignalError("envelope contains NaN or inf")
    return env / check_mvc(mvc, env.shape[1])


def _is_numeric(x: npt.ArrayLike) -> bool:
    try:
        return np.asarray(x).dtype.kind in "iuf"
    except (ValueError, TypeError):
        return False
