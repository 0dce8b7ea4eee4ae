"""On-screen cues of the paper's isometric protocol (section 3.2, Figs. 15–16).

85 s = 17 phases of 5 s cued 0,1,0,2,…,0,8,0 at one force level (5..25 N) with the hand at
the centre of one region (L, M, R). :func:`cue_at` answers what the screen shows at a time.
"""

from __future__ import annotations

from dataclasses import dataclass

from myoreach.patient.protocol import FORCE_LEVELS, PHASE_DURATION, PHASE_SEQUENCE, REGION_NAMES
from myoreach.tasks import DIRECTION_NAMES

#: Length of one protocol recording [s].
PROTOCOL_DURATION: float = PHASE_DURATION * len(PHASE_SEQUENCE)


@dataclass(frozen=True)
class Cue:
    """What the patient is asked to do at one instant.

    Attributes:
        phase: phase index 0..16.
        cls: cued class 0..8 (0 rest).
        remaining: seconds left in this phase, for the countdown [s].
        force_level: force to hold against the handle [N] (0 during rest).
        done: the protocol is over (``phase`` is then the last one).
    """

    phase: int
    cls: int
    remaining: float
    force_level: float
    done: bool

    def text(self) -> str:
        """One-line cue, e.g. ``"3 right — push 10 N — 4 s"``."""
        if self.done:
            return "Done — relax"
        if self.cls == 0:
            return f"0 rest — relax — {self.remaining:.0f} s"
        name = DIRECTION_NAMES[self.cls]
        return f"{self.cls} {name} — push {self.force_level:g} N — {self.remaining:.0f} s"


def patient_instruction(cue: Cue) -> tuple[str, int | None]:
    """What the patient screen says for ``cue`` in plain words, and the target to highlight
    (the direction to push towards; ``None`` while resting)."""
    if cue.done:
        return "Well done. Relax your arm.", None
    if cue.cls == 0:
        return f"Relax your arm - {cue.remaining:.0f} s", None
    return (
        f"Push towards the green dot ({cue.force_level:g} N) - {cue.remaining:.0f} s",
        cue.cls,
    )


def check_protocol(force_level: float, region: str) -> None:
    """Raise ValueError unless ``force_level`` is one of 5..25 N and ``region`` L/M/R."""
    if force_level not in FORCE_LEVELS:
        raise ValueError(f"force level must be one of {FORCE_LEVELS} N, got {force_level}")
    if region not in REGION_NAMES:
        raise ValueError(f"region must be one of {REGION_NAMES}, got {region!r}")


def cue_at(t: float, force_level: float, phase_duration: float = PHASE_DURATION) -> Cue:
    """The cue ``t`` [s] after the protocol start (``t`` ≥ 0); ``phase_duration`` [s] is the
    length of one phase (the paper's 5 s; shorter for demonstrations on the live station)."""
    if t < 0:
        raise ValueError(f"time must be >= 0 s, got {t}")
    if not phase_duration > 0:
        raise ValueError(f"phase duration must be > 0 s, got {phase_duration}")
    phase = int(t // phase_duration)
    if phase >= len(PHASE_SEQUENCE):
        return Cue(len(PHASE_SEQUENCE) - 1, 0, 0.0, 0.0, done=True)
    cls = PHASE_SEQUENCE[phase]
    # Countdown shows whole seconds left, rounded up: 5, 4, 3, 2, 1.
    remaining = float(-(-(phase_duration * (phase + 1) - t) // 1.0))
    return Cue(phase, cls, remaining, force_level if cls else 0.0, done=False)
