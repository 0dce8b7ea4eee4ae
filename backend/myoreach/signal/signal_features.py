"""Features of every sliding window of a whole signal, without cutting the windows.

Every registered feature but LS is a function of sums, over the window, of per-sample (or
per-pair, per-triple) terms: MAV of |x|, WL of |x_{i+1} - x_i|, ZC of crossing flags,
and so on. With running sums (``np.cumsum``) each window's sum is one subtraction, so the
cost no longer grows with the overlap: for the default 450/50 geometry this is about ten
times faster than :func:`~myoreach.signal.features.extract_features` on
:func:`~myoreach.signal.windows.sliding_windows`, and gives the same numbers (counts
exactly, sums to ~1e-12 relative). Features without a running-sum form (LS) are computed
on the windows.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import fields
from functools import cached_property

import numpy as np
import numpy.typing as npt

from myoreach.signal.errors import SignalError
from myoreach.signal.features import FEATURES, FeatureParams, extract_features, resolve_features
from myoreach.signal.validation import validate_chunk
from myoreach.signal.windows import (
    DEFAULT_WINDOW_INCREMENT,
    DEFAULT_WINDOW_LENGTH,
    n_windows,
    sliding_windows,
)

Array = npt.NDArray[np.float64]


class WindowSums:
    """Sums of per-sample terms over every window of a signal, with shared intermediates.

    Internally channel-first, (n_channels, n_samples), so running sums run along contiguous
    memory (several times faster than along axis 0 of (n_samples, n_channels)).

    Args:
        x: (n_samples, n_channels) validated signal.
        length: window length [samples], >= 3.
        increment: hop [samples].
    """

    def __init__(self, x: Array, length: int, increment: int) -> None:
        self.x = np.ascontiguousarray(x.T)  # (n_channels, n_samples)
        self.length = length
        self.increment = increment
        self.starts = increment * np.arange(n_windows(x.shape[0], length, increment))

    def window_sum(self, terms: npt.NDArray[np.float64 | np.int64], span: int) -> Array:
        """Sum of ``span`` consecutive rows of ``terms`` from each window start.

        Args:
            terms: (n_channels, n_terms); column i belongs to the term starting at sample i.
            span: terms per window (length, length - 1 or length - 2).

        Returns:
            (n_windows, n_channels) float64 (exact for integer terms).
        """
        running = np.zeros((terms.shape[0], terms.shape[1] + 1), dtype=terms.dtype)
        np.cumsum(terms, axis=1, out=running[:, 1:])
        sums = running[:, self.starts + span] - running[:, self.starts]
        return np.ascontiguousarray(sums.T, dtype=np.float64)

    @cached_property
    def diff(self) -> Array:
        """(n_channels, n_samples - 1) x_{i+1} - x_i."""
        return np.diff(self.x, axis=1)

    @cached_property
    def abs_diff(self) -> Array:
        """(n_channels, n_samples - 1) |x_{i+1} - x_i|."""
        return np.abs(self.diff)

    @cached_property
    def sum_abs(self) -> Array:
        """(n_windows, n_channels) sum |x|."""
        return self.window_sum(np.abs(self.x), self.length)

    @cached_property
    def centred(self) -> Array:
        """x minus each channel's overall mean (sums of squares lose no precision to DC)."""
        return self.x - self.x.mean(axis=1, keepdims=True)

    @cached_property
    def sum_sq(self) -> Array:
        """(n_windows, n_channels) sum of the squared centred signal."""
        return self.window_sum(self.centred**2, self.length)

    @cached_property
    def sum_x(self) -> Array:
        """(n_windows, n_channels) sum of the centred signal."""
        return self.window_sum(self.centred, self.length)

    @cached_property
    def wl(self) -> Array:
        """(n_windows, n_channels) waveform length."""
        return self.window_sum(self.abs_diff, self.length - 1)


SumsFn = Callable[[WindowSums, FeatureParams], Array]


def _mav(s: WindowSums, p: FeatureParams) -> Array:
    return s.sum_abs / s.length


def _iav(s: WindowSums, p: FeatureParams) -> Array:
    return s.sum_abs


def _rms(s: WindowSums, p: FeatureParams) -> Array:
    return np.sqrt(s.window_sum(s.x**2, s.length) / s.length)


def _var(s: WindowSums, p: FeatureParams) -> Array:
    mean = s.sum_x / s.length
    return np.maximum(s.sum_sq / s.length - mean**2, 0.0)


def _wl(s: WindowSums, p: FeatureParams) -> Array:
    return s.wl


def _mfl(s: WindowSums, p: FeatureParams) -> Array:
    with np.errstate(divide="ignore"):
        return np.log10(s.wl)


def _dasdv(s: WindowSums, p: FeatureParams) -> Array:
    return np.sqrt(s.window_sum(s.diff**2, s.length - 1) / (s.length - 1))


def _zc(s: WindowSums, p: FeatureParams) -> Array:
    crossing = (s.x[:, :-1] * s.x[:, 1:]) < 0.0
    if p.zc_threshold > 0.0:
        crossing &= s.abs_diff >= p.zc_threshold
    return s.window_sum(crossing.astype(np.int64), s.length - 1)


def _ssc(s: WindowSums, p: FeatureParams) -> Array:
    change = -(s.diff[:, :-1] * s.diff[:, 1:]) >= p.ssc_threshold**2
    return s.window_sum(change.astype(np.int64), s.length - 2)


def _wamp(s: WindowSums, p: FeatureParams) -> Array:
    return s.window_sum((s.abs_diff > p.wamp_threshold).astype(np.int64), s.length - 1)


def _msr(s: WindowSums, p: FeatureParams) -> Array:
    root = np.sqrt(np.abs(s.x))
    positive = s.x >= 0.0
    re = s.window_sum(np.where(positive, root, 0.0), s.length)
    im = s.window_sum(np.where(positive, 0.0, root), s.length)
    return np.hypot(re, im) / s.length


_SUM_FORMS: dict[str, SumsFn] = {
    "MAV": _mav,
    "IAV": _iav,
    "RMS": _rms,
    "VAR": _var,
    "WL": _wl,
    "MFL": _mfl,
    "DASDV": _dasdv,
    "ZC": _zc,
    "SSC": _ssc,
    "WAMP": _wamp,
    "MSR": _msr,
}


def extract_signal_features(
    x: npt.ArrayLike,
    features: str | Sequence[str] = "HTD",
    length: int = DEFAULT_WINDOW_LENGTH,
    increment: int = DEFAULT_WINDOW_INCREMENT,
    **params: float,
) -> Array:
    """Features of every window of :func:`~myoreach.signal.windows.sliding_windows`.

    Equals ``extract_features(sliding_windows(x, length, increment), features, **params)``.

    Args:
        x: (n_samples, n_channels) signal [V].
        features: set name, feature name or sequence of feature names.
        length: window length [samples], >= 3.
        increment: hop between windows [samples].
        **params: thresholds of :class:`~myoreach.signal.features.FeatureParams` [V].

    Returns:
        (n_windows, n_channels * n_features) float64, feature-major columns (column
        ``f * n_channels + c``), n_windows from
        :func:`~myoreach.signal.windows.window_end_indices`.

    Raises:
        SignalError: bad signal, length < 3, unknown feature or parameter.
    """
    names = resolve_features(features)
    try:
        fp = FeatureParams(**params)
    except TypeError:
        known = [f.name for f in fields(FeatureParams)]
        raise SignalError(
            f"unknown feature parameter(s) {sorted(params)}; known: {known}"
        ) from None
    if length < 3:
        raise SignalError(f"length must be >= 3 for features, got {length}")
    arr = np.asarray(x) if isinstance(x, np.ndarray) else np.asarray(x, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] < 1:
        raise SignalError(f"x must be (n_samples, n_channels), got shape {arr.shape}")
    n_ch = arr.shape[1]
    count = n_windows(arr.shape[0], length, increment)
    out = np.empty((count, n_ch * len(names)), dtype=np.float64)
    if count == 0:
        return out
    sig = validate_chunk(arr, n_ch)
    sums = WindowSums(sig, length, increment)
    for k, name in enumerate(names):
        cols = slice(k * n_ch, (k + 1) * n_ch)
        form = _SUM_FORMS.get(name)
        if form is not None:
            out[:, cols] = form(sums, fp)
        else:
            out[:, cols] = extract_features(
                sliding_windows(sig, length, increment), [name], **params
            )
    return out


def has_running_sum_form(name: str) -> bool:
    """Whether feature ``name`` is computed by running sums (else on the windows)."""
    if name not in FEATURES:
        raise SignalError(f"unknown feature {name!r}")
    return name in _SUM_FORMS
