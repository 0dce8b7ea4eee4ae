"""The preprocessing chain, offline (whole arrays) and streaming (chunks, stateful).

band-pass -> notch -> (``filtered``) -> full-wave rectification -> envelope low-pass
-> division by MVC (``envelope``).

Every filter is causal (``scipy.signal.sosfilt``) and starts from rest (zero state; or,
with ``initial_state="steady"``, the band-pass starts in the steady state of the first
sample), so the
streaming form, fed the same samples in chunks of any size, gives the offline output to
rounding (about 1e-12 relative); no zero-phase ``filtfilt`` anywhere. The offline form
calls ``scipy.signal.sosfilt`` on the whole array; the streaming form keeps each filter's
state in a :class:`~myoreach.signal.sos_stream.SosStream`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

from myoreach.channels import N_CHANNELS
from myoreach.signal.config import PreprocessConfig
from myoreach.signal.errors import SignalError
from myoreach.signal.filters import design_cleaning, design_envelope
from myoreach.signal.normalisation import check_mvc
from myoreach.signal.sos_stream import SosStream
from myoreach.signal.validation import validate_chunk


@dataclass(frozen=True)
class Preprocessed:
    """Output of the chain for one block of samples.

    Attributes:
        filtered: (n_samples, n_channels) band-passed and notched signal [V].
        envelope: (n_samples, n_channels) rectified, low-passed signal [V], or as a fraction
            of MVC [1] when an MVC reference was given.
    """

    filtered: npt.NDArray[np.float64]
    envelope: npt.NDArray[np.float64]

    @property
    def rectified(self) -> npt.NDArray[np.float64]:
        """(n_samples, n_channels) full-wave rectified ``filtered`` [V]."""
        return np.abs(self.filtered)

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.filtered.shape[0])


def preprocess(
    x: npt.ArrayLike, cfg: PreprocessConfig | None = None, mvc: npt.ArrayLike | None = None
) -> Preprocessed:
    """Run the chain over a whole recording (causal; from rest, or from the steady state of
    the first sample when ``cfg.initial_state == "steady"``).

    Args:
        x: (n_samples, n_channels) raw sEMG [V].
        cfg: filter parameters (default: the paper's, at 2000 Hz).
        mvc: optional (n_channels,) MVC reference [V] dividing the envelope.

    Returns:
        The filtered signal and the envelope, both (n_samples, n_channels).

    Raises:
        SignalError: bad shape, empty, NaN/inf, or a bad MVC vector.
    """
    arr = np.asarray(x) if not isinstance(x, np.ndarray) else x
    if arr.ndim != 2:
        raise SignalError(f"x must be (n_samples, n_channels), got shape {arr.shape}")
    cfg = cfg if cfg is not None else PreprocessConfig()
    xs = validate_chunk(arr, arr.shape[1])
    ref = None if mvc is None else check_mvc(mvc, arr.shape[1])
    sos_clean = design_cleaning(cfg)
    if cfg.initial_state == "steady":
        zi = sps.sosfilt_zi(sos_clean)[:, :, None] * xs[0][None, None, :]
        filtered, _ = sps.sosfilt(sos_clean, xs, axis=0, zi=zi)
    else:
        filtered = sps.sosfilt(sos_clean, xs, axis=0)
    envelope = sps.sosfilt(design_envelope(cfg), np.abs(filtered), axis=0)
    if ref is not None:
        envelope /= ref
    return Preprocessed(filtered=filtered, envelope=envelope)


class StreamingPreprocessor:
    """The chain over a stream of chunks, keeping every filter's state between calls.

    ``process`` over consecutive chunks returns, concatenated, what :func:`preprocess`
    returns for the concatenated samples (to ~1e-12).

    Args:
        cfg: filter parameters (default: the paper's, at 2000 Hz).
        n_channels: number of channels of every chunk.
        mvc: optional (n_channels,) MVC reference [V] dividing the envelope.

    Raises:
        SignalError: n_channels < 1 or a bad MVC vector.
    """

    def __init__(
        self,
        cfg: PreprocessConfig | None = None,
        n_channels: int = N_CHANNELS,
        mvc: npt.ArrayLike | None = None,
    ) -> None:
        if n_channels < 1:
            raise SignalError(f"n_channels must be >= 1, got {n_channels}")
        self.cfg = cfg if cfg is not None else PreprocessConfig()
        self.n_channels = n_channels
        self._mvc = None if mvc is None else check_mvc(mvc, n_channels)
        self._clean = SosStream(design_cleaning(self.cfg), n_channels)
        self._env = SosStream(design_envelope(self.cfg), n_channels)
        self._n_seen = 0

    @property
    def mvc(self) -> npt.NDArray[np.float64] | None:
        """(n_channels,) MVC reference [V], or None."""
        return None if self._mvc is None else self._mvc.copy()

    def set_mvc(self, mvc: npt.ArrayLike | None) -> None:
        """Use a new MVC reference (e.g. after a calibration) from the next chunk on; None
        stops normalising. Filter states are kept.

        Raises:
            SignalError: bad MVC vector (the previous reference stays).
        """
        self._mvc = None if mvc is None else check_mvc(mvc, self.n_channels)

    @property
    def n_seen(self) -> int:
        """Samples processed since construction or the last :meth:`reset`."""
        return self._n_seen

    def reset(self) -> None:
        """Return every filter to its initial state (as at construction)."""
        self._clean.reset()
        self._env.reset()
        self._n_seen = 0

    def process(self, chunk: npt.ArrayLike) -> Preprocessed:
        """Filter the next chunk of the stream.

        Args:
            chunk: (n_samples, n_channels) raw sEMG [V], n_samples >= 1.

        Returns:
            (n_samples, n_channels) filtered signal and envelope of these samples.

        Raises:
            SignalError: bad shape, wrong channel count, empty, NaN/inf (state unchanged).
        """
        x = validate_chunk(chunk, self.n_channels)
        block = np.array(x.T, dtype=np.float64, order="C")  # (n_channels, n_samples)
        if self._n_seen == 0 and self.cfg.initial_state == "steady":
            self._clean.set_steady(block[:, 0])
        self._clean.filter_inplace(block)
        envelope = np.abs(block)  # full-wave rectification, then the low-pass in place
        self._env.filter_inplace(envelope)
        if self._mvc is not None:
            envelope /= self._mvc[:, None]
        self._n_seen += x.shape[0]
        return Preprocessed(
            filtered=np.ascontiguousarray(block.T), envelope=np.ascontiguousarray(envelope.T)
        )
