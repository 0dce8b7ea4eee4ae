"""Each channel's MVC reference from a calibration's MVC trials (one trial per muscle).

The dashboard's calibration wizard and the classifier training on protocol recordings share
this: channel *i*'s reference is :func:`~myoreach.signal.normalisation.mvc_from_envelope` (99th
percentile of the envelope) of the trial of its own muscle; a channel whose muscle has no
trial takes the largest of its references over the other trials (its co-contraction: a lower
bound) and is flagged as estimated.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import CHANNEL_NAMES, N_CHANNELS
from myoreach.recording import Recording
from myoreach.signal.config import PreprocessConfig
from myoreach.signal.normalisation import mvc_from_envelope
from myoreach.signal.preprocess import preprocess


@dataclass(frozen=True)
class MvcResult:
    """The MVC of each channel.

    Attributes:
        mvc: (11,) MVC of each channel's envelope [V], order of ``CHANNEL_NAMES``.
        measured: (11,) the channel's own muscle was recorded (else estimated from the
            other trials: a lower bound).
    """

    mvc: NDArray[np.float64]
    measured: NDArray[np.bool_]


def check_muscle(muscle: str) -> int:
    """Channel index of ``muscle``; ValueError for an unknown name."""
    if muscle not in CHANNEL_NAMES:
        raise ValueError(f"unknown muscle {muscle!r}; one of {', '.join(CHANNEL_NAMES)}")
    return CHANNEL_NAMES.index(muscle)


def trial_envelope(rec: Recording, mains_hz: float | None) -> NDArray[np.float64]:
    """(n_samples, n_channels) envelope [V] of one trial through the signal chain with the
    site's mains notch ``mains_hz`` [Hz] (None: no notch), started at rest."""
    cfg = PreprocessConfig(fs=rec.fs, notch_hz=mains_hz)
    return preprocess(rec.emg.astype(np.float64), cfg).envelope


def compute_mvc(trials: Mapping[str, Recording], mains_hz: float | None) -> MvcResult:
    """Each channel's MVC from the trial of its muscle (``muscle name → trial``), with the
    mains notch ``mains_hz`` [Hz] (None: no notch).

    Raises:
        ValueError: no trial, an unknown muscle, or a channel with no signal at all.
    """
    if not trials:
        raise ValueError("record the MVC of at least one muscle first")
    per_trial = {m: mvc_from_envelope(trial_envelope(rec, mains_hz)) for m, rec in trials.items()}
    mvc = np.zeros(N_CHANNELS)
    measured = np.zeros(N_CHANNELS, dtype=bool)
    for m, ref in per_trial.items():
        i = check_muscle(m)
        mvc[i], measured[i] = ref[i], True
    others = np.max(np.vstack(list(per_trial.values())), axis=0)
    mvc[~measured] = others[~measured]
    return MvcResult(mvc=mvc, measured=measured)
