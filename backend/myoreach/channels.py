"""The 11 sEMG channels of the paper (section 3.2), in recording order."""

from __future__ import annotations

from typing import Final

#: Muscle of each channel, in the order the sensors are recorded (channel 0 first).
CHANNEL_NAMES: Final[tuple[str, ...]] = (
    "latissimus_dorsi",
    "supraspinatus",
    "infraspinatus",
    "triceps_brachii",
    "biceps_brachii",
    "anterior_deltoid",
    "posterior_deltoid",
    "pectoralis_major",
    "brachialis",
    "brachioradialis",
    "middle_deltoid",
)

N_CHANNELS: Final[int] = len(CHANNEL_NAMES)

#: Sampling rate of the paper's Delsys Trigno system [Hz].
EMG_FS: Final[float] = 2000.0

#: Intent classes: 0 rest, 1..8 directions clockwise starting forward (see myoreach.tasks).
N_CLASSES: Final[int] = 9
