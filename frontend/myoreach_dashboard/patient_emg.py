"""The dashboard's EMG: the virtual patient of :mod:`myoreach.patient`, steered by a direction.

:class:`PatientEmg` holds a :class:`~myoreach.patient.VirtualPatient` whose
:class:`~myoreach.patient.ManualInput` is always enabled: whoever drives it (the calibration
protocol's cue, the person steering with the on-screen arrows, the applied intent of a
session) sets a direction 0..8 and an effort, and it returns the musculoskeletal sEMG
synthesis of pushing that way with the hand at the robot's position (isometric static
optimisation on the cached :class:`~myoreach.patient.ActivationGrid`, crosstalk, noise,
mains, ECG, fatigue).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from myoreach.channels import EMG_FS
from myoreach.patient import GRID_CACHE, ActivationGrid, ManualInput, VirtualPatient


def load_grid(data_dir: Path) -> ActivationGrid:
    """The default activation grid, cached at ``data_dir / GRID_CACHE`` (the station's own
    cache file; built once, ~2 s; a cache whose fingerprint no longer matches is rebuilt)."""
    return ActivationGrid.load_or_build(Path(data_dir) / GRID_CACHE)


class PatientEmg:
    """Streaming sEMG of a virtual patient pushing in a commanded direction.

    Args:
        grid: the isometric activation grid (see :func:`load_grid`).
        seed: master seed of the patient (subject and session profiles, noise).
        subject: subject number of the profile.
        mains_hz: power-line frequency of the site [Hz].
        fs: sampling rate [Hz].
    """

    def __init__(
        self,
        grid: ActivationGrid,
        seed: int = 0,
        subject: int = 1,
        mains_hz: float = 50.0,
        fs: float = EMG_FS,
    ) -> None:
        self.fs = float(fs)
        self.manual = ManualInput(enabled=True)
        self.patient = VirtualPatient(
            seed=seed, subject=subject, grid=grid, manual=self.manual, fs=fs, mains_hz=mains_hz
        )
        self._carry = 0.0

    @property
    def max_force(self) -> float:
        """Hand force at effort 1 [N]."""
        return float(self.patient.style.max_force)

    def set_hand(self, xy: ArrayLike, v: ArrayLike = (0.0, 0.0), t: float = 0.0) -> None:
        """Hand (robot handle) position ``xy`` (2,) [m] and velocity ``v`` (2,) [m/s]."""
        self.patient.set_robot_state(xy, v, t)

    def chunk(self, direction: int, effort: float, n_samples: int) -> NDArray[np.float32]:
        """The next ``n_samples`` of EMG (n_samples, 11) [V] pushing toward ``direction``
        (0 rest, 1..8) with ``effort`` in [0, 1] (fraction of :attr:`max_force`).

        Raises:
            myoreach.patient.PatientInputError: bad direction or effort (nothing changes).
        """
        self.manual.set(direction, effort)
        return self.patient.generate(n_samples)

    def chunk_for(self, direction: int, effort: float, dt: float) -> NDArray[np.float32]:
        """EMG of the next ``dt`` [s]; the fractions of a sample carry over, so 1/60 s steps
        stay in step with the sampling clock."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        total = self._carry + dt * self.fs
        n = int(np.floor(total + 1e-9))
        self._carry = total - n
        return self.chunk(direction, effort, n)
