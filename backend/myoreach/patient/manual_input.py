"""A person as the patient: the intended direction and effort, set from outside (e.g. keys)."""

from __future__ import annotations

import threading
from dataclasses import dataclass

from myoreach.channels import CHANNEL_NAMES, N_CLASSES


class PatientInputError(ValueError):
    """A bad direction or effort was given to the patient."""


@dataclass(frozen=True)
class ManualCommand:
    """What the person asks for.

    Attributes:
        direction: Intended class, 0 rest or 1..8 (1 forward, clockwise).
        effort: Effort in [0, 1] (fraction of the patient's maximum hand force).
        mvc_muscle: When not empty, a maximal voluntary contraction of this recorded muscle
            (a name of :data:`myoreach.channels.CHANNEL_NAMES`), as the calibration wizard
            asks for; ``effort`` then scales it (1 = maximal).
    """

    direction: int = 0
    effort: float = 0.0
    mvc_muscle: str = ""


class ManualInput:
    """Thread-safe holder of the latest :class:`ManualCommand` (dashboard keys write it, the
    virtual patient reads it). While ``enabled``, it overrides the behaviour model."""

    def __init__(self, enabled: bool = True) -> None:
        self._lock = threading.Lock()
        self._cmd = ManualCommand()
        self.enabled = enabled

    def set(self, direction: int, effort: float, mvc_muscle: str = "") -> ManualCommand:
        """Set the intended ``direction`` (0..8) and ``effort`` (0..1), or (``mvc_muscle``)
        an MVC of one muscle; returns the command.

        Raises:
            PatientInputError: direction not an integer 0..8, effort outside [0, 1] or an
                unknown muscle.
        """
        if mvc_muscle and mvc_muscle not in CHANNEL_NAMES:
            raise PatientInputError(
                f"unknown muscle {mvc_muscle!r}; expected one of {', '.join(CHANNEL_NAMES)}"
            )
        if isinstance(direction, bool) or not isinstance(direction, int):
            raise PatientInputError(f"direction must be an integer 0..8, got {direction!r}")
        if not 0 <= direction < N_CLASSES:
            raise PatientInputError(f"direction must be 0..8, got {direction}")
        eff = float(effort)
        if not 0.0 <= eff <= 1.0:
            raise PatientInputError(f"effort must be in [0, 1], got {effort}")
        cmd = ManualCommand(direction=direction, effort=eff, mvc_muscle=mvc_muscle)
        with self._lock:
            self._cmd = cmd
        return cmd

    def release(self) -> None:
        """Back to rest (keys released)."""
        with self._lock:
            self._cmd = ManualCommand()

    @property
    def command(self) -> ManualCommand:
        """The latest command."""
        with self._lock:
            return self._cmd
