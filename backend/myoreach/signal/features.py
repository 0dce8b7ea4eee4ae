"""Time-domain sEMG features, looked up by name in a registry, and named feature sets.

Definitions follow LibEMG's ``FeatureExtractor`` (same formulas, same defaults where the
units allow), over windows laid out (n_windows, n_channels, length) with samples x_1..x_N:

========  =====================================================================  ========
name      definition (per window and channel)                                    unit
========  =====================================================================  ========
MAV       mean |x_i|                                                             V
RMS       sqrt(mean x_i^2)                                                       V
WL        sum_{i<N} |x_{i+1} - x_i|                                              V
ZC        #{i : x_i x_{i+1} < 0 and |x_{i+1} - x_i| >= zc_threshold}             count
SSC       #{1<i<N : (x_i - x_{i-1})(x_i - x_{i+1}) >= ssc_threshold^2}           count
WAMP      #{i : |x_{i+1} - x_i| > wamp_threshold}                                count
VAR       mean (x_i - mean x)^2 (population variance, as ``np.var``)             V^2
IAV       sum |x_i|                                                              V
DASDV     sqrt(mean_{i<N} (x_{i+1} - x_i)^2)                                     V
MFL       log10(WL) (-inf for a constant window, as in LibEMG)                   log10 V
MSR       |mean sqrt(x_i)| with sqrt of a negative x = i sqrt(-x)                V^0.5
LS        second L-moment 2 b_1 - b_0 of the sorted window                       V
========  =====================================================================  ========

Thresholds are in signal units (volts for this project's recordings). With the defaults
(0) ZC and SSC equal LibEMG's ``getZCfeat`` / ``getSSCfeat``; LibEMG's ``SSC_threshold``
bounds the product of the two slopes, i.e. it equals our ``ssc_threshold ** 2``.
``wamp_threshold`` defaults to 10 µV (Phinyomark et al. 2012 use 10-100 mV after a x1000
amplifier); LibEMG's 2e-3 is in its datasets' own units.

Column order of :func:`extract_features` is feature-major, as LibEMG's arrays:
column ``f * n_channels + c`` holds feature ``f`` of channel ``c`` (see
:func:`feature_names`).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, fields
from functools import cached_property
from types import MappingProxyType

import numpy as np
import numpy.typing as npt

from myoreach.signal.errors import SignalError

Array = npt.NDArray[np.float64]


@dataclass(frozen=True)
class FeatureParams:
    """Thresholds of the count features, in signal units [V].

    Attributes:
        zc_threshold: minimum |x_{i+1} - x_i| for a zero crossing to count [V].
        ssc_threshold: minimum geometric-mean slope magnitude for a slope sign change to
            count: the slope product must reach ``ssc_threshold ** 2`` [V].
        wamp_threshold: |x_{i+1} - x_i| must exceed this to count in WAMP [V].
    """

    zc_threshold: float = 0.0
    ssc_threshold: float = 0.0
    wamp_threshold: float = 1e-5

    def __post_init__(self) -> None:
        for name in ("zc_threshold", "ssc_threshold", "wamp_threshold"):
            value = getattr(self, name)
            numeric = isinstance(value, int | float) and not isinstance(value, bool)
            if not numeric or not np.isfinite(value) or value < 0:
                raise SignalError(f"{name} must be a finite number >= 0, got {value!r}")


class WindowBatch:
    """A batch of windows and the intermediates several features share (computed once)."""

    def __init__(self, windows: Array) -> None:
        self.w = windows

    @cached_property
    def abs(self) -> Array:
        """|x|, (n_windows, n_channels, length)."""
        return np.abs(self.w)

    @cached_property
    def diff(self) -> Array:
        """x_{i+1} - x_i, (n_windows, n_channels, length - 1)."""
        return np.diff(self.w, axis=2)

    @cached_property
    def abs_diff(self) -> Array:
        """|x_{i+1} - x_i|, (n_windows, n_channels, length - 1)."""
        return np.abs(self.diff)

    @cached_property
    def wl(self) -> Array:
        """Waveform length, (n_windows, n_channels)."""
        return self.abs_diff.sum(axis=2)


FeatureFn = Callable[[WindowBatch, FeatureParams], Array]


@dataclass(frozen=True)
class Feature:
    """One registered feature: a function of a window batch giving one value per channel.

    Attributes:
        name: registry key (LibEMG's abbreviation).
        description: what it measures.
        unit: unit of its values for a signal in volts.
        compute: (batch, params) -> (n_windows, n_channels) float64.
    """

    name: str
    description: str
    unit: str
    compute: FeatureFn


def _mav(b: WindowBatch, p: FeatureParams) -> Array:
    return b.abs.mean(axis=2)


def _rms(b: WindowBatch, p: FeatureParams) -> Array:
    return np.sqrt(np.einsum("wcl,wcl->wc", b.w, b.w) / b.w.shape[2])


def _wl(b: WindowBatch, p: FeatureParams) -> Array:
    return b.wl


def _zc(b: WindowBatch, p: FeatureParams) -> Array:
    crossing = (b.w[:, :, :-1] * b.w[:, :, 1:]) < 0.0
    if p.zc_threshold > 0.0:
        crossing &= b.abs_diff >= p.zc_threshold
    return crossing.sum(axis=2, dtype=np.float64)


def _ssc(b: WindowBatch, p: FeatureParams) -> Array:
    # (x_i - x_{i-1}) (x_i - x_{i+1}) = -d_{i-1} d_i with d = diff(x)
    product = -(b.diff[:, :, :-1] * b.diff[:, :, 1:])
    return (product >= p.ssc_threshold**2).sum(axis=2, dtype=np.float64)


def _wamp(b: WindowBatch, p: FeatureParams) -> Array:
    return (b.abs_diff > p.wamp_threshold).sum(axis=2, dtype=np.float64)


def _var(b: WindowBatch, p: FeatureParams) -> Array:
    return np.var(b.w, axis=2)


def _iav(b: WindowBatch, p: FeatureParams) -> Array:
    return b.abs.sum(axis=2)


def _dasdv(b: WindowBatch, p: FeatureParams) -> Array:
    return np.sqrt(np.einsum("wcl,wcl->wc", b.diff, b.diff) / b.diff.shape[2])


def _mfl(b: WindowBatch, p: FeatureParams) -> Array:
    with np.errstate(divide="ignore"):
        return np.log10(b.wl)


def _msr(b: WindowBatch, p: FeatureParams) -> Array:
    root = np.sqrt(b.abs)
    positive = b.w >= 0.0
    re = np.where(positive, root, 0.0).mean(axis=2)
    im = np.where(positive, 0.0, root).mean(axis=2)
    return np.hypot(re, im)


def _ls(b: WindowBatch, p: FeatureParams) -> Array:
    n = b.w.shape[2]
    ordered = np.sort(b.w, axis=2)
    weights = np.arange(n, dtype=np.float64) / (n - 1)  # (j - 1) / (n - 1), j = 1..n
    b0 = ordered.mean(axis=2)
    b1 = ordered @ weights / n
    return 2.0 * b1 - b0


_REGISTRY: tuple[Feature, ...] = (
    Feature("MAV", "mean absolute value", "V", _mav),
    Feature("RMS", "root mean square", "V", _rms),
    Feature("WL", "waveform length", "V", _wl),
    Feature("ZC", "zero crossings", "count", _zc),
    Feature("SSC", "slope sign changes", "count", _ssc),
    Feature("WAMP", "Willison amplitude", "count", _wamp),
    Feature("VAR", "variance", "V^2", _var),
    Feature("IAV", "integral of absolute value", "V", _iav),
    Feature("DASDV", "difference absolute standard deviation value", "V", _dasdv),
    Feature("MFL", "maximum fractal length", "log10 V", _mfl),
    Feature("MSR", "mean square root", "V^0.5", _msr),
    Feature("LS", "L-scale (second L-moment)", "V", _ls),
)

FEATURES: Mapping[str, Feature] = MappingProxyType({f.name: f for f in _REGISTRY})
"""Every feature, by name."""

FEATURE_SETS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {
        # Hudgins' time-domain set (LibEMG "HTD").
        "HTD": ("MAV", "ZC", "SSC", "WL"),
        # HTD plus amplitude/variability features: MyoReach's richer default for
        # changing force levels.
        "TD7": ("MAV", "ZC", "SSC", "WL", "RMS", "WAMP", "VAR"),
        # Phinyomark's low-sampling-rate sets (LibEMG "LS4", "LS9").
        "LS4": ("LS", "MFL", "MSR", "WAMP"),
        "LS9": ("LS", "MFL", "MSR", "WAMP", "ZC", "RMS", "IAV", "DASDV", "VAR"),
    }
)
"""Named feature sets: name -> feature names, in column order."""

_BATCH_ELEMENTS = 1 << 20  # samples per batch (8 MiB of float64 per intermediate)


def resolve_features(features: str | Sequence[str]) -> tuple[str, ...]:
    """Feature names of a set name, a single feature name, or a sequence of feature names.

    Raises:
        SignalError: unknown name, empty or repeated list.
    """
    if isinstance(features, str):
        if features in FEATURE_SETS:
            return FEATURE_SETS[features]
        if features in FEATURES:
            return (features,)
        raise SignalError(
            f"unknown feature or feature set {features!r}; sets: {sorted(FEATURE_SETS)}, "
            f"features: {sorted(FEATURES)}"
        )
    names = tuple(features)
    unknown = [n for n in names if n not in FEATURES]
    if unknown:
        raise SignalError(f"unknown feature(s) {unknown}; known: {sorted(FEATURES)}")
    if not names or len(set(names)) != len(names):
        raise SignalError(f"feature list must be non-empty without repeats, got {names}")
    return names


def feature_names(features: str | Sequence[str], channel_names: Sequence[str]) -> tuple[str, ...]:
    """Column names of :func:`extract_features`: ``"{feature}_{channel}"``, feature-major."""
    return tuple(f"{f}_{c}" for f in resolve_features(features) for c in channel_names)


def extract_features(
    windows: npt.ArrayLike,
    features: str | Sequence[str] = "HTD",
    **params: float,
) -> Array:
    """Compute features of every window and channel.

    Args:
        windows: (n_windows, n_channels, length) signal windows [V], length >= 3 (e.g. from
            :func:`~myoreach.signal.windows.sliding_windows`; strided views are fine and are
            processed in batches, never materialised whole).
        features: a set name of :data:`FEATURE_SETS`, a feature name, or a sequence of
            feature names of :data:`FEATURES`.
        **params: thresholds of :class:`FeatureParams` (``zc_threshold``, ``ssc_threshold``,
            ``wamp_threshold``) [V].

    Returns:
        (n_windows, n_channels * n_features) float64, column ``f * n_channels + c`` = feature
        ``f`` of channel ``c``.

    Raises:
        SignalError: bad shape, NaN/inf, length < 3, unknown feature or parameter.
    """
    names = resolve_features(features)
    try:
        fp = FeatureParams(**params)
    except TypeError:
        known = [f.name for f in fields(FeatureParams)]
        raise SignalError(
            f"unknown feature parameter(s) {sorted(params)}; known: {known}"
        ) from None
    w = windows if isinstance(windows, np.ndarray) else np.asarray(windows)
    if w.ndim != 3 or w.dtype.kind not in "iuf":
        raise SignalError(
            f"windows must be a (n_windows, n_channels, length) array of numbers, got "
            f"{w.dtype} {w.shape}"
        )
    n_win, n_ch, length = w.shape
    if n_ch < 1 or length < 3:
        raise SignalError(f"windows need >= 1 channel and length >= 3, got shape {w.shape}")
    out = np.empty((n_win, n_ch * len(names)), dtype=np.float64)
    step = max(1, _BATCH_ELEMENTS // (n_ch * length))
    for start in range(0, n_win, step):
        chunk = np.asarray(w[start : start + step], dtype=np.float64)
        if not np.isfinite(chunk).all():
            raise SignalError(f"windows contain NaN or inf (in windows {start}..)")
        batch = WindowBatch(chunk)
        for k, name in enumerate(names):
            out[start : start + step, k * n_ch : (k + 1) * n_ch] = FEATURES[name].compute(batch, fp)
    return out
