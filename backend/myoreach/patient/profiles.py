"""Random but reproducible people and sessions: what differs between subjects and recording days.

A :class:`SubjectProfile` (one seed per subject) fixes each muscle's EMG amplitude at MVC,
its amplitude-activation non-linearity, its spectrum, the crosstalk between neighbouring
muscles, strength and fatigability. A :class:`SessionProfile` (seed per subject and date
group) fixes what changes when the sensors are re-placed: electrode gains, crosstalk, noise
floor, power-line pick-up and the motion-artefact rate.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Final

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES, N_CHANNELS

FloatArray = npt.NDArray[np.float64]

#: Muscles whose surface electrodes pick up each other's signal (anatomical neighbours).
NEIGHBOURS: Final[tuple[tuple[str, str], ...]] = (
    ("anterior_deltoid", "middle_deltoid"),
    ("middle_deltoid", "posterior_deltoid"),
    ("anterior_deltoid", "pectoralis_major"),
    ("supraspinatus", "middle_deltoid"),
    ("supraspinatus", "infraspinatus"),
    ("infraspinatus", "posterior_deltoid"),
    ("latissimus_dorsi", "infraspinatus"),
    ("latissimus_dorsi", "posterior_deltoid"),
    ("biceps_brachii", "brachialis"),
    ("brachialis", "brachioradialis"),
    ("biceps_brachii", "brachioradialis"),
    ("triceps_brachii", "brachialis"),
)


def neighbour_matrix() -> FloatArray:
    """Symmetric (11, 11) 0/1 matrix of the ``NEIGHBOURS`` pairs."""
    m = np.zeros((N_CHANNELS, N_CHANNELS))
    for a, b in NEIGHBOURS:
        i, j = CHANNEL_NAMES.index(a), CHANNEL_NAMES.index(b)
        m[i, j] = m[j, i] = 1.0
    return m


#: Typical peak ECG pick-up by channel [V] (trunk muscles near the heart pick up the most).
_ECG_TYPICAL: Final[dict[str, float]] = {
    "pectoralis_major": 20e-6,
    "latissimus_dorsi": 10e-6,
    "anterior_deltoid": 3e-6,
    "infraspinatus": 3e-6,
    "supraspinatus": 2e-6,
}


def _ecg_pickup(rng: np.random.Generator) -> FloatArray:
    """Peak ECG amplitude of each channel (11,) [V] for one sensor placement."""
    typical = np.array([_ECG_TYPICAL.get(n, 0.5e-6) for n in CHANNEL_NAMES])
    return np.asarray(typical * np.exp(rng.normal(0.0, 0.4, N_CHANNELS)), dtype=np.float64)


@dataclass(frozen=True)
class SubjectProfile:
    """What is fixed for a person.

    Attributes:
        subject: Subject number.
        mvc_rms: EMG RMS of each muscle at full activation (11,) [V].
        shape: Amplitude non-linearity A (11,), in (-3, 0): EMG u relates to activation a by
            a = (exp(A u) - 1) / (exp(A) - 1) (Manal & Buchanan 2003), so u rises more slowly
            than a at low force and faster near MVC (curvilinear EMG-force relation).
        spectral_centre: Where each muscle's spectrum sits (11,) in [0, 1]: the share of the
            high spectral basis band against the low one (see ``emg_synth``).
        crosstalk: Crosstalk fraction between neighbours (11, 11), zero elsewhere.
        strength: Relative strength (11,) (activation needed = static-opt activation / it).
        fatigue_tau: Time constant of fatigue build-up and recovery [s].
        fatigue_gain: Amplitude rise per unit fatigue state (11,).
        onset_rt: Mean reaction time to a cue [s].
        heart_rate: Resting heart rate [beats/min] (ECG crosstalk).
    """

    subject: int
    mvc_rms: FloatArray
    shape: FloatArray
    spectral_centre: FloatArray
    crosstalk: FloatArray
    strength: FloatArray
    fatigue_tau: float
    fatigue_gain: FloatArray
    onset_rt: float
    heart_rate: float

    @classmethod
    def from_seed(cls, subject: int, seed: int = 0) -> SubjectProfile:
        """Draw a subject from ``(seed, subject)`` (same inputs, same person)."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, subject, 0xA11]))
        n = N_CHANNELS
        return cls(
            subject=subject,
            mvc_rms=np.exp(rng.normal(np.log(0.4e-3), 0.35, n)),
            shape=rng.uniform(-1.0, -0.2, n),
            spectral_centre=rng.uniform(0.2, 0.8, n),
            crosstalk=neighbour_matrix() * rng.uniform(0.04, 0.18, (n, n)),
            strength=np.exp(rng.normal(0.0, 0.15, n)),
            fatigue_tau=float(rng.uniform(40.0, 90.0)),
            fatigue_gain=rng.uniform(1.0, 3.0, n),
            onset_rt=float(rng.uniform(0.25, 0.42)),
            heart_rate=float(rng.uniform(60.0, 85.0)),
        )


@dataclass(frozen=True)
class SessionProfile:
    """What changes when the sensors are put on again (one per date group).

    Attributes:
        date_group: Recording day index.
        gain: Electrode gain of each channel (11,) (placement, skin impedance), mean 1.
        crosstalk_scale: Multiplier of the subject's crosstalk on each channel pair (11, 11).
        noise_rms: Noise floor of each channel (11,) [V].
        mains_amp: Power-line pick-up amplitude of each channel (11,) [V].
        mains_phase: Its phase (11,) [rad].
        artefact_rate: Motion artefacts per second (whole array).
        artefact_amp: Typical motion-artefact amplitude [V].
        ecg_amp: Peak ECG (QRS) pick-up of each channel (11,) [V]: largest on pectoralis
            major and latissimus dorsi (nearest the heart), small elsewhere.
    """

    date_group: int
    gain: FloatArray
    crosstalk_scale: FloatArray
    noise_rms: FloatArray
    mains_amp: FloatArray
    mains_phase: FloatArray
    artefact_rate: float
    artefact_amp: float
    ecg_amp: FloatArray

    @classmethod
    def from_seed(cls, subject: int, date_group: int, seed: int = 0) -> SessionProfile:
        """Draw a session from ``(seed, subject, date_group)``."""
        rng = np.random.default_rng(np.random.SeedSequence([seed, subject, date_group, 0x5E5]))
        n = N_CHANNELS
        return cls(
            date_group=date_group,
            gain=np.exp(rng.normal(0.0, 0.2, n)),
            crosstalk_scale=np.exp(rng.normal(0.0, 0.3, (n, n))),
            noise_rms=rng.uniform(1.5e-6, 4.0e-6, n),
            mains_amp=np.exp(rng.normal(np.log(3e-6), 0.6, n)),
            mains_phase=rng.uniform(0.0, 2 * np.pi, n),
            artefact_rate=float(rng.uniform(0.02, 0.1)),
            artefact_amp=float(rng.uniform(30e-6, 120e-6)),
            ecg_amp=_ecg_pickup(rng),
        )
