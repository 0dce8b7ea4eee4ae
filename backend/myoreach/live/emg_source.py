"""One interface for every EMG source (virtual patient, file replay, LSL), and chunk checks.

A source hands out :class:`SampleChunk` blocks of ``(n_samples, 11)`` float32 volts with the
index and source time of their first sample. Every chunk passes :func:`validate_chunk`: a
wrong channel count, a wrong rate or a non-finite sample is refused with a
:class:`ChunkError`, and nothing downstream sees it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
import numpy.typing as npt

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.signal.errors import SignalError
from myoreach.signal.validation import validate_chunk as signal_validate_chunk


class ChunkError(ValueError):
    """A chunk of EMG samples does not match what the pipeline expects."""


@dataclass(frozen=True)
class SampleChunk:
    """A block of EMG samples.

    Attributes:
        samples: ``(n_samples, n_channels)`` float32 [V].
        fs: sampling rate [Hz].
        first_index: index of the first sample since the source started.
        t_first: source time of the first sample [s] (source clock: sample index / fs for
            replay and the virtual patient, the LSL timestamp for LSL).
    """

    samples: npt.NDArray[np.float32]
    fs: float
    first_index: int
    t_first: float

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.samples.shape[0])


def validate_chunk(
    samples: npt.ArrayLike,
    fs: float,
    *,
    expected_fs: float = EMG_FS,
    n_channels: int = N_CHANNELS,
) -> npt.NDArray[np.float32]:
    """Check a chunk and return it as a C-contiguous float32 array ``(n_samples, n_channels)``.

    The samples are checked by the signal layer's one rule
    (:func:`myoreach.signal.validate_chunk`: 2-D, the channel count, at least one sample,
    real and finite numbers); this adds the source's rate and the float32 range.

    Args:
        samples: the chunk, ``(n_samples, n_channels)`` [V].
        fs: the rate the source declares [Hz].
        expected_fs: the rate the pipeline runs at [Hz].
        n_channels: the channel count the pipeline expects.

    Raises:
        ChunkError: wrong rate, not 2-D, wrong channel count, empty, NaN/inf samples, or
            samples beyond float32's range.
    """
    if not np.isclose(fs, expected_fs, rtol=1e-6, atol=0.0):
        raise ChunkError(f"EMG source runs at {fs} Hz, expected {expected_fs} Hz")
    try:
        arr = signal_validate_chunk(samples, n_channels)
    except SignalError as exc:
        raise ChunkError(f"EMG {exc}") from None
    out = np.ascontiguousarray(arr, dtype=np.float32)
    if not np.isfinite(out).all():
        raise ChunkError("EMG chunk has samples beyond float32's range (is the unit right?)")
    return out


@runtime_checkable
class EmgSource(Protocol):
    """What the sensor process reads EMG from.

    ``read`` returns the next chunk (at most ``max_samples``), ``None`` if nothing arrived
    within ``timeout`` [s]; ``exhausted`` is true once a finite source has nothing more.
    """

    name: str
    fs: float
    n_channels: int

    def read(self, max_samples: int, timeout: float) -> SampleChunk | None:
        """Next validated chunk, or ``None`` (see the class docstring)."""
        ...

    @property
    def exhausted(self) -> bool:
        """No more samples will come."""
        ...

    def close(self) -> None:
        """Release the source's resources."""
        ...
