"""A stateful second-order-sections filter for streaming blocks of samples.

``scipy.signal.sosfilt`` spends ~40 µs of argument handling per call (axis moves, copies,
validation) around a ~5 µs kernel, which dominates for the 25 ms chunks of a live stream.
:class:`SosStream` keeps the state in the kernel's native layout and calls scipy's
compiled kernel (``scipy.signal._sosfilt._sosfilt``) directly. That kernel is private, so
at import it is checked against the public ``sosfilt`` on a probe signal; if it is missing
or disagrees, the public function is used instead (same numbers, slower).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import numpy.typing as npt
from scipy import signal as sps

Kernel = Callable[[npt.NDArray[np.float64], npt.NDArray[np.float64], npt.NDArray[np.float64]], None]


def _load_kernel() -> Kernel | None:
    try:
        from scipy.signal._sosfilt import _sosfilt
    except ImportError:  # pragma: no cover - depends on the scipy build
        return None
    kernel: Kernel = _sosfilt
    # Probe: two channels, two sections, two blocks, against the public function.
    sos = np.asarray(sps.butter(4, [0.1, 0.4], btype="bandpass", output="sos"), dtype=np.float64)
    x = np.random.default_rng(1).normal(size=(2, 64))
    expected = sps.sosfilt(sos, x, axis=-1)
    zi = np.zeros((2, sos.shape[0], 2))
    got = np.empty_like(x)
    for part in (slice(0, 23), slice(23, 64)):
        block = np.ascontiguousarray(x[:, part])
        try:
            kernel(sos, block, zi)
        except (TypeError, ValueError):  # pragma: no cover - signature changed
            return None
        got[:, part] = block
    return kernel if np.allclose(got, expected, rtol=1e-12, atol=1e-15) else None


_KERNEL = _load_kernel()

#: True when the fast (private-kernel) path is active.
FAST_KERNEL = _KERNEL is not None


class SosStream:
    """Causal SOS filter over consecutive blocks, one state per channel, starting at rest.

    Args:
        sos: (n_sections, 6) second-order sections (``n_sections`` may be 0: identity).
        n_channels: channels per block.
    """

    def __init__(self, sos: npt.NDArray[np.float64], n_channels: int) -> None:
        self.sos = np.ascontiguousarray(sos, dtype=np.float64)
        self.n_channels = n_channels
        self.reset()

    def reset(self) -> None:
        """Return to rest (zero state)."""
        self._zi = np.zeros((self.n_channels, self.sos.shape[0], 2), dtype=np.float64)

    def set_steady(self, level: npt.NDArray[np.float64]) -> None:
        """Set the state to the steady state for a constant input of ``level`` per channel.

        Args:
            level: (n_channels,) input value of each channel.
        """
        if self.sos.shape[0] == 0:
            return
        unit = sps.sosfilt_zi(self.sos)  # (n_sections, 2) for a unit step
        self._zi = np.ascontiguousarray(unit[None, :, :] * level[:, None, None])

    def filter_inplace(self, x: npt.NDArray[np.float64]) -> None:
        """Filter one block, overwriting it with the output, and advance the state.

        Args:
            x: (n_channels, n_samples) C-contiguous float64 block (already validated).
        """
        if self.sos.shape[0] == 0:
            return
        if _KERNEL is not None:
            _KERNEL(self.sos, x, self._zi)
            return
        y, zi = sps.sosfilt(self.sos, x, axis=-1, zi=self._zi.transpose(1, 0, 2))
        x[...] = y
        self._zi = np.ascontiguousarray(np.transpose(zi, (1, 0, 2)))
