"""The virtual patient as a live :class:`~myoreach.live.emg_source.EmgSource`.

The behaviour (following the path on screen, reaction times, wrong starts, effort, fatigue)
and the sEMG synthesis are :class:`myoreach.patient.virtual_patient.VirtualPatient`'s; this
adapter hands its samples out as validated chunks and passes the robot state in, so the
patient reacts to where the robot actually is.
"""

from __future__ import annotations

from pathlib import Path

import numpy.typing as npt

from myoreach.channels import N_CHANNELS
from myoreach.live.emg_source import SampleChunk, validate_chunk
from myoreach.patient.activation_grid import ActivationGrid, GridSpec
from myoreach.patient.virtual_patient import VirtualPatient


def load_or_build_grid(cache: Path | None) -> ActivationGrid:
    """The default activation grid, from ``cache`` if it was built for the current model.

    :meth:`ActivationGrid.load_or_build` checks the cache's fingerprint (arm model, IK, static
    optimisation, grid, placement) and rebuilds a stale or foreign file (seconds), so a model
    change never leaves an old table in use.
    """
    return ActivationGrid.load_or_build(cache, spec=GridSpec())


class VirtualPatientSource:
    """:class:`~myoreach.live.emg_source.EmgSource` over a
    :class:`myoreach.patient.virtual_patient.VirtualPatient`.

    Args:
        patient: the virtual patient (behaviour + sEMG synthesis).
        duration: samples to produce before the source is exhausted [s] (``None`` = endless).
    """

    name = "virtual"

    def __init__(self, patient: VirtualPatient, duration: float | None = None) -> None:
        self.patient = patient
        self.fs = patient.fs
        self.n_channels = N_CHANNELS
        self._limit = None if duration is None else round(duration * self.fs)
        self._n = 0

    @property
    def samples_generated(self) -> int:
        """Samples handed out so far (the index of the next one)."""
        return self._n

    @property
    def exhausted(self) -> bool:
        """The requested duration has been produced."""
        return self._limit is not None and self._n >= self._limit

    def set_robot_state(
        self, xy: npt.ArrayLike, v: npt.ArrayLike = (0.0, 0.0), t: float = 0.0
    ) -> None:
        """The handle is at ``xy`` ((2,) [m]) moving at ``v`` ((2,) [m/s]) at robot time ``t``."""
        self.patient.set_robot_state(xy, v, t)

    def read(self, max_samples: int, timeout: float = 0.0) -> SampleChunk | None:
        """The next ``max_samples`` samples (fewer at the end of ``duration``)."""
        n = max_samples if self._limit is None else min(max_samples, self._limit - self._n)
        if n <= 0:
            return None
        emg = self.patient.generate(n)
        first = self._n
        self._n += n
        return SampleChunk(validate_chunk(emg, self.fs), self.fs, first, first / self.fs)

    def close(self) -> None:
        """Nothing to release."""
