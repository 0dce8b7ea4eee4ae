"""The activation pattern of a maximal voluntary contraction (MVC) of one recorded muscle.

A clinician asks for an MVC of one muscle with a manoeuvre against resistance; the target
muscle reaches full activation and its anatomical neighbours (:func:`neighbour_matrix`) join
partly, 0.1-0.35 of theirs, drawn per subject and session. Both the offline protocol
(:meth:`myoreach.patient.protocol.ProtocolSynthesizer.mvc`) and the streaming virtual patient
(an MVC request from the calibration wizard) use this one pattern.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES, N_CHANNELS
from myoreach.patient.profiles import neighbour_matrix

#: Activation of every muscle at rest (tone), also under an MVC pattern.
REST_ACTIVATION: float = 0.004

#: Share of their own maximum the neighbours of the target muscle reach, [low, high).
SYNERGY_RANGE: tuple[float, float] = (0.1, 0.35)


def mvc_pattern(muscle: str, rng: np.random.Generator) -> npt.NDArray[np.float64]:
    """Activation (11,) in [0, 1] of an MVC of ``muscle``: 1 for it, a random share of
    :data:`SYNERGY_RANGE` times the neighbour weight for the others.

    Raises:
        ValueError: ``muscle`` is not one of :data:`myoreach.channels.CHANNEL_NAMES`.
    """
    if muscle not in CHANNEL_NAMES:
        raise ValueError(f"unknown muscle {muscle!r}; expected one of {', '.join(CHANNEL_NAMES)}")
    i = CHANNEL_NAMES.index(muscle)
    pattern = neighbour_matrix()[i] * rng.uniform(*SYNERGY_RANGE, N_CHANNELS)
    pattern[i] = 1.0
    return np.asarray(pattern, dtype=np.float64)
