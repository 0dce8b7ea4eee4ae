"""The paper's isometric protocol (section 3.2), synthesised: sequences, MVC trials, files.

One recording = 85 s = 17 phases of 5 s cued 0,1,0,2,...,0,8,0 at one force level (5..25 N)
with the hand at the centre of one region (L, M, R); seven date groups per subject (sensors
re-placed each day: new :class:`SessionProfile`). Per date group the MVC trials are one
recording per muscle (``mvc/`` sub-folder, label 0 throughout, force_level 0) holding the
paper's five repetitions (section 3.2: "maintaining this for 3 to 5 s ... each action was
repeated five times, with a rest interval of 1 to 2 min"): each repetition is 1 s rest, a 0.5 s
rise to a maximal contraction of that muscle held 3-5 s (its synergists co-contract), a 0.5 s
fall and 1 s rest; the 1-2 min recoveries between repetitions are not recorded (the
synthesiser's fatigue state recovers through them). Calibration takes each channel's MVC from
the recording of its muscle.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES, EMG_FS
from myoreach.patient.activation_grid import ActivationGrid
from myoreach.patient.effort import (
    EffortStyle,
    cocontraction,
    cocontraction_weights,
    cued_force,
    ou_noise,
    smoothstep,
)
from myoreach.patient.emg_synth import EmgSynthesizer, SynthesisError
from myoreach.patient.mvc import REST_ACTIVATION, mvc_pattern
from myoreach.patient.profiles import SessionProfile, SubjectProfile
from myoreach.recording import Recording, save_recording

FloatArray = npt.NDArray[np.float64]

PHASE_SEQUENCE: Final[tuple[int, ...]] = (0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0)
PHASE_DURATION: Final[float] = 5.0
FORCE_LEVELS: Final[tuple[float, ...]] = (5.0, 10.0, 15.0, 20.0, 25.0)
REGION_NAMES: Final[tuple[str, ...]] = ("L", "M", "R")
#: Hand position (robot frame) [m] at the centre of each workspace third.
REGION_HAND_XY: Final[dict[str, tuple[float, float]]] = {
    "L": (-0.2, -0.525),
    "M": (0.0, -0.525),
    "R": (0.2, -0.525),
}
DATE_GROUPS: Final[tuple[int, ...]] = (1, 2, 3, 4, 5, 6, 7)
#: Rest between two recordings of a session [s] (paper: 1 min between sets).
REST_BETWEEN_SETS: Final[float] = 60.0
CONTROL_FS: Final[float] = 200.0
#: MVC trials (paper, section 3.2): repetitions per muscle, hold [s], recovery between [s].
MVC_REPETITIONS: Final[int] = 5
MVC_HOLD_S: Final[tuple[float, float]] = (3.0, 5.0)
MVC_RECOVERY_S: Final[tuple[float, float]] = (60.0, 120.0)


def cue_labels(classes: Sequence[int], phase_duration: float, fs: float) -> npt.NDArray[np.int8]:
    """Cued class of every sample (n,) int8: each phase's class for ``phase_duration`` [s]."""
    per = round(phase_duration * fs)
    return np.repeat(np.asarray(classes, dtype=np.int8), per)


def _upsample(x: FloatArray, fs_in: float, n_out: int, fs_out: float) -> FloatArray:
    """Linear interpolation of (m, k) samples at ``fs_in`` to (n_out, k) at ``fs_out``."""
    t_in = np.arange(x.shape[0]) / fs_in
    t_out = np.arange(n_out) / fs_out
    return np.column_stack([np.interp(t_out, t_in, x[:, j]) for j in range(x.shape[1])])


@dataclass
class ProtocolSynthesizer:
    """Synthesises one subject's recordings (isometric sequences and MVC trials).

    Attributes:
        subject: Subject number.
        seed: Master seed (subject, sessions and behaviour all derive from it).
        grid: Cached isometric activations (built once, shared by all recordings).
        mains_hz: Power-line frequency [Hz].
        fs: Sampling rate [Hz].
    """

    subject: int
    seed: int
    grid: ActivationGrid
    mains_hz: float = 50.0
    fs: float = EMG_FS

    def __post_init__(self) -> None:
        self.profile = SubjectProfile.from_seed(self.subject, self.seed)
        self.style = EffortStyle(reaction_time=self.profile.onset_rt)
        self._sessions: dict[int, EmgSynthesizer] = {}

    def session(self, date_group: int) -> EmgSynthesizer:
        """The (stateful: fatigue carries over) synthesiser of one date group."""
        if date_group not in self._sessions:
            prof = SessionProfile.from_seed(self.subject, date_group, self.seed)
            self._sessions[date_group] = EmgSynthesizer(
                self.profile, prof, fs=self.fs, mains_hz=self.mains_hz, seed=self.seed
            )
        return self._sessions[date_group]

    def _rng(self, *keys: int) -> np.random.Generator:
        return np.random.default_rng(np.random.SeedSequence([self.seed, self.subject, *keys]))

    def isometric(
        self,
        level: float,
        region: str,
        date_group: int,
        classes: Sequence[int] = PHASE_SEQUENCE,
        phase_duration: float = PHASE_DURATION,
    ) -> Recording:
        """One isometric sequence recording (``len(classes) * phase_duration`` seconds)."""
        if region not in REGION_HAND_XY:
            raise SynthesisError(f"region must be one of {REGION_NAMES}, got {region!r}")
        if not 0 < level <= 40:
            raise SynthesisError(f"force level must be in (0, 40] N, got {level}")
        rng = self._rng(date_group, REGION_NAMES.index(region), round(level * 10), 0xB)
        f = cued_force(classes, phase_duration, level, rng, self.style, CONTROL_FS)
        hand = np.asarray(REGION_HAND_XY[region]) + rng.normal(0.0, 0.01, 2)
        act = self.grid.activations(np.tile(hand, (f.shape[0], 1)), f)
        act += cocontraction(np.hypot(f[:, 0], f[:, 1]), cocontraction_weights(rng))
        labels = cue_labels(classes, phase_duration, self.fs)
        act_fs = _upsample(act, CONTROL_FS, labels.size, self.fs)
        emg = self.session(date_group).generate(np.clip(act_fs, 0.0, 1.0))
        self.session(date_group).rest(REST_BETWEEN_SETS)
        return Recording(
            emg=emg,
            label=labels,
            fs=self.fs,
            force_level=float(level),
            region=region,
            date_group=date_group,
            subject=self.subject,
        )

    def mvc(
        self,
        muscle: str,
        date_group: int,
        repetitions: int = 1,
        hold_s: float | None = 3.0,
    ) -> Recording:
        """MVC trial of one muscle: ``repetitions`` x (1 s rest, 0.5 s rise, hold, 0.5 s fall,
        1 s rest), the 1-2 min recoveries between repetitions cut out of the file.

        ``hold_s`` [s] is the hold of every repetition, or ``None`` for the paper's 3-5 s drawn
        per repetition. The default (one 3 s hold, 6 s) is the dashboard's single calibration
        trial; :func:`synth_protocol` writes the paper's ``MVC_REPETITIONS`` with 3-5 s holds.
        """
        if muscle not in CHANNEL_NAMES:
            raise SynthesisError(f"unknown muscle {muscle!r}")
        if not 1 <= repetitions <= 20:
            raise SynthesisError(f"MVC repetitions must be in [1, 20], got {repetitions}")
        if hold_s is not None and not 0.5 <= hold_s <= 30.0:
            raise SynthesisError(f"MVC hold must be in [0.5, 30] s, got {hold_s}")
        i = CHANNEL_NAMES.index(muscle)
        rng = self._rng(date_group, i, 0xC)
        syn = mvc_pattern(muscle, rng)
        session = self.session(date_group)
        parts: list[npt.NDArray[np.float32]] = []
        for rep in range(repetitions):
            hold = rng.uniform(*MVC_HOLD_S) if hold_s is None else hold_s
            dur = 1.0 + 0.5 + hold + 0.5 + 1.0
            n = round(dur * CONTROL_FS)
            t = np.arange(n) / CONTROL_FS
            env = smoothstep((t - 1.0) / 0.5) * (1.0 - smoothstep((t - 1.5 - hold) / 0.5))
            effort = np.clip(
                rng.uniform(0.92, 1.0) + 0.03 * ou_noise(rng, n, 1 / CONTROL_FS, 0.3), 0, 1
            )
            act = REST_ACTIVATION + (env * effort)[:, None] * syn[None, :]
            n_out = round(dur * self.fs)
            parts.append(session.generate(_upsample(act, CONTROL_FS, n_out, self.fs)))
            session.rest(rng.uniform(*MVC_RECOVERY_S) if rep < repetitions - 1 else 90.0)
        emg = np.concatenate(parts, axis=0)
        return Recording(
            emg=emg,
            label=np.zeros(emg.shape[0], dtype=np.int8),
            fs=self.fs,
            force_level=0.0,
            region="M",
            date_group=date_group,
            subject=self.subject,
        )


def recording_name(subject: int, date_group: int, region: str, level: float) -> str:
    """File name of an isometric recording, e.g. ``S01_D3_M_15N.npz``."""
    return f"S{subject:02d}_D{date_group}_{region}_{round(level):02d}N.npz"


def mvc_name(subject: int, date_group: int, muscle: str) -> str:
    """File name of an MVC recording, e.g. ``S01_D3_mvc_biceps_brachii.npz``."""
    return f"S{subject:02d}_D{date_group}_mvc_{muscle}.npz"


def synth_protocol(
    out_dir: Path,
    subject: int,
    dates: Sequence[int] = DATE_GROUPS,
    levels: Sequence[float] = FORCE_LEVELS,
    regions: Sequence[str] = REGION_NAMES,
    seed: int = 0,
    mains_hz: float = 50.0,
    grid: ActivationGrid | None = None,
    mvc: bool = True,
    on_file: Callable[[Path], None] | None = None,
) -> list[Path]:
    """Write the protocol's recordings of one subject to ``out_dir`` (MVC in ``out_dir/mvc``).

    Per date group: the sequences region by region, levels in increasing order (1 min rest
    between sets), then the 11 MVC trials (one file per muscle, ``MVC_REPETITIONS`` repetitions
    held 3-5 s). Returns the written paths in order.

    Raises:
        SynthesisError: a bad region, level or date group (checked before anything is written).
    """
    for r in regions:
        if r not in REGION_HAND_XY:
            raise SynthesisError(f"region must be one of {REGION_NAMES}, got {r!r}")
    for lv in levels:
        if not 0 < lv <= 40:
            raise SynthesisError(f"force level must be in (0, 40] N, got {lv}")
    for d in dates:
        if d < 1:
            raise SynthesisError(f"date groups are numbered from 1, got {d}")
    if subject < 0:
        raise SynthesisError(f"subject must be >= 0, got {subject}")
    synth = ProtocolSynthesizer(subject, seed, grid or ActivationGrid.build(), mains_hz)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []

    def _save(path: Path, rec: Recording) -> None:
        save_recording(path, rec)
        written.append(path)
        if on_file is not None:
            on_file(path)

    for d in dates:
        for r in regions:
            for lv in sorted(levels):
                _save(out_dir / recording_name(subject, d, r, lv), synth.isometric(lv, r, d))
        if mvc:
            (out_dir / "mvc").mkdir(exist_ok=True)
            for m in CHANNEL_NAMES:
                rec = synth.mvc(m, d, repetitions=MVC_REPETITIONS, hold_s=None)
                _save(out_dir / "mvc" / mvc_name(subject, d, m), rec)
    return written
