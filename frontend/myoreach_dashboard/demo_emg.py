"""Stand-in sEMG for the in-process station: band-limited noise scaled by cosine tuning.

Each of the 11 muscles gets a preferred direction; during intent k its amplitude is
``rest + gain·max(0, cos(angle_k − preferred))``. It only gives the EMG plots something
plausible to show; the virtual patient of :mod:`myoreach.patient` is the real generator.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from scipy.signal import butter, sosfilt, sosfilt_zi

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.tasks import DIRECTION_ANGLES

#: Resting amplitude (standard deviation) of each channel [V].
REST_AMPLITUDE: float = 5e-6
#: Added amplitude at full tuning [V].
ACTIVE_AMPLITUDE: float = 1.5e-4


class DemoEmg:
    """Streaming generator of (n_samples, 11) EMG chunks [V] at 2000 Hz."""

    def __init__(self, seed: int = 0) -> None:
        self._rng = np.random.default_rng(seed)
        self._preferred = np.linspace(0.0, 2 * np.pi, N_CHANNELS, endpoint=False)
        self._sos = butter(4, [20.0, 450.0], btype="bandpass", fs=EMG_FS, output="sos")
        self._zi = np.repeat(sosfilt_zi(self._sos)[:, :, None], N_CHANNELS, axis=2) * 0.0

    def amplitudes(self, intent: int) -> NDArray[np.float64]:
        """Per-channel amplitude [V] during ``intent`` (0 = rest), shape (11,)."""
        if intent == 0:
            return np.full(N_CHANNELS, REST_AMPLITUDE)
        tuning = np.maximum(0.0, np.cos(DIRECTION_ANGLES[intent - 1] - self._preferred))
        return REST_AMPLITUDE + ACTIVE_AMPLITUDE * tuning

    def chunk(self, intent: int, n_samples: int, gain: float = 1.0) -> NDArray[np.float32]:
        """The next ``n_samples`` samples during ``intent``, shape (n_samples, 11) [V].

        ``gain`` scales the active part of the amplitude (e.g. force level / 25 N).
        """
        white = self._rng.standard_normal((n_samples, N_CHANNELS))
        band, self._zi = sosfilt(self._sos, white, axis=0, zi=self._zi)
        # Band-pass filtering of unit white noise leaves std ≈ sqrt(bandwidth fraction).
        band /= np.sqrt((450.0 - 20.0) / (EMG_FS / 2))
        amp = REST_AMPLITUDE + gain * (self.amplitudes(intent) - REST_AMPLITUDE)
        return (band * amp).astype(np.float32)
