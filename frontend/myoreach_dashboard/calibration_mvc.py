"""The wizard's MVC step: one maximal voluntary contraction per muscle, then the MVC per channel.

For each of the 11 muscles (order of :data:`myoreach.channels.CHANNEL_NAMES`) the clinician
asks for the manoeuvre of :data:`MVC_MANOEUVRES` against resistance; the screen cues
``get ready`` (1 s), ``contract`` (3.5 s) and ``relax`` (1.5 s): the timing of the MVC trials
of :meth:`myoreach.patient.protocol.ProtocolSynthesizer.mvc` (1 s rest, 0.5 s rise, 3 s hold,
0.5 s fall, 1 s rest), which is what the in-process virtual patient performs
(:class:`MvcTrialRun`). :func:`~myoreach.signal.mvc_reference.compute_mvc` takes each
channel's MVC from the trial of its own muscle with the signal chain's normalisation
(:func:`myoreach.signal.mvc_from_envelope`, 99th percentile of the envelope, as in the
synthetic protocol); a skipped muscle's channel is estimated from the other trials (its
co-contraction), and flagged so.

:class:`MvcCalibration` keeps the wizard's progress through the muscles: record, skip, redo;
nothing is stored until :mod:`myoreach.services.calibrations` saves the finished set.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Final, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import CHANNEL_NAMES, EMG_FS, N_CHANNELS
from myoreach.patient import ActivationGrid
from myoreach.patient.protocol import REGION_HAND_XY, ProtocolSynthesizer
from myoreach.recording import Recording
from myoreach.signal import PreprocessConfig, preprocess
from myoreach.signal.mvc_reference import MvcResult, check_muscle, compute_mvc
from myoreach.signal.mvc_reference import trial_envelope as _envelope
from myoreach.tasks import DIRECTIONS
from myoreach_dashboard.emg_quality import ChannelQuality, check_quality

#: What the clinician asks the patient to do for each muscle's MVC (against resistance).
MVC_MANOEUVRES: Final[dict[str, str]] = {
    "latissimus_dorsi": "pull the arm down and back toward the hip",
    "supraspinatus": "start lifting the straight arm sideways (first 30°)",
    "infraspinatus": "elbow at the side, bent 90°: rotate the forearm outward",
    "triceps_brachii": "straighten the elbow",
    "biceps_brachii": "bend the elbow, palm up",
    "anterior_deltoid": "lift the straight arm forward",
    "posterior_deltoid": "arm raised forward: pull it back and out to the side",
    "pectoralis_major": "arm raised forward: press it across the chest",
    "brachialis": "bend the elbow, palm down",
    "brachioradialis": "bend the elbow, thumb up",
    "middle_deltoid": "lift the arm sideways",
}

#: Cue phases of one MVC trial [s]: get ready, contract (hold), relax.
MVC_READY: Final[float] = 1.0
MVC_CONTRACT: Final[float] = 3.5
MVC_RELAX: Final[float] = 1.5
#: Length of one MVC trial [s] (that of ``ProtocolSynthesizer.mvc``).
MVC_TRIAL_DURATION: Final[float] = MVC_READY + MVC_CONTRACT + MVC_RELAX
#: A trial whose muscle's envelope in the middle of the contraction is less than this many
#: times its envelope at rest shows no contraction (redo it).
MIN_CONTRACTION_RATIO: Final[float] = 3.0
#: Force of the maximal push in relay mode [N] (the protocol's largest level).
MAX_PUSH_FORCE: Final[float] = 25.0
#: Length of the window the live quality check looks at [samples] (0.5 s).
QUALITY_WINDOW: Final[int] = 1000

MvcPhase = Literal["ready", "contract", "relax", "done"]


@dataclass(frozen=True)
class MvcCue:
    """What the screen shows during one muscle's MVC trial.

    Attributes:
        muscle: the muscle (a name of ``CHANNEL_NAMES``).
        phase: ``ready``, ``contract``, ``relax`` or ``done``.
        remaining: whole seconds left in the phase, for the countdown [s].
    """

    muscle: str
    phase: MvcPhase
    remaining: float

    def text(self) -> str:
        """One-line cue, e.g. ``"biceps brachii — CONTRACT: bend the elbow, palm up — 3 s"``."""
        name = self.muscle.replace("_", " ")
        if self.phase == "done":
            return f"{name} — done, relax"
        if self.phase == "contract":
            what = f"CONTRACT as hard as you can: {MVC_MANOEUVRES[self.muscle]}"
        elif self.phase == "ready":
            what = f"get ready to {MVC_MANOEUVRES[self.muscle]}"
        else:
            what = "relax"
        return f"{name} — {what} — {self.remaining:.0f} s"


def mvc_cue_at(t: float, muscle: str, scale: float = 1.0, contract: float = MVC_CONTRACT) -> MvcCue:
    """The cue ``t`` [s] after the trial start; ``scale`` shortens every phase (demos, tests:
    the phases last ``scale`` × their clinic length); ``contract`` is the length of the
    contraction cue [s] (the paper holds 3-5 s)."""
    check_muscle(muscle)
    if t < 0 or not scale > 0 or not contract > 0:
        raise ValueError(f"need t >= 0 s, scale > 0, contract > 0; got {t}, {scale}, {contract}")
    ends = np.cumsum([MVC_READY, contract, MVC_RELAX]) * scale
    phases: tuple[MvcPhase, ...] = ("ready", "contract", "relax")
    for end, phase in zip(ends, phases, strict=True):
        if t < end:
            return MvcCue(muscle, phase, float(-(-(end - t) // 1.0)))
    return MvcCue(muscle, "done", 0.0)


def mvc_push_direction(grid: ActivationGrid, muscle: str, region: str = "M") -> int:
    """The direction 1..8 whose maximal push (:data:`MAX_PUSH_FORCE`) with the hand at the
    centre of ``region`` activates ``muscle`` most (isometric static optimisation of the
    virtual patient's arm): the manoeuvre at the handle that loads the muscle best."""
    i = check_muscle(muscle)
    forces = MAX_PUSH_FORCE * np.asarray(DIRECTIONS[1:], dtype=np.float64)
    hand = np.tile(np.asarray(REGION_HAND_XY[region], dtype=np.float64), (forces.shape[0], 1))
    return int(np.argmax(grid.activations(hand, forces)[:, i])) + 1


class MvcTrial(Protocol):
    """One MVC trial being recorded (in-process :class:`MvcTrialRun` or over the relay)."""

    muscle: str
    scale: float
    """Length of the cue phases relative to the clinic's (1: 1 s, 3.5 s, 1.5 s)."""

    @property
    def done(self) -> bool:
        """The trial is over."""
        ...

    @property
    def fraction(self) -> float:
        """Progress in [0, 1]."""
        ...

    def step(self, dt: float) -> MvcCue:
        """Advance by ``dt`` [s] of wall time; the cue now."""
        ...

    def cue(self) -> MvcCue:
        """The cue now."""
        ...

    def quality(self) -> list[ChannelQuality] | None:
        """Quality of the last 0.5 s, or None before 0.5 s are recorded."""
        ...

    def recording(self) -> Recording:
        """The trial's EMG so far (label 0, force level 0, as the synthetic MVC trials)."""
        ...

    def close(self) -> None:
        """Stop driving the patient (abandoned or finished)."""
        ...


def mvc_recording(emg: NDArray[np.floating], fs: float = EMG_FS) -> Recording:
    """An MVC trial in the recording format: label 0 and force level 0 throughout."""
    x = np.asarray(emg, dtype=np.float32).reshape(-1, N_CHANNELS)
    return Recording(emg=x, label=np.zeros(x.shape[0], np.int8), fs=fs, force_level=0.0)


def tail_quality(
    emg: NDArray[np.float32], fs: float, mains_hz: float
) -> list[ChannelQuality] | None:
    """:func:`check_quality` of the last :data:`QUALITY_WINDOW` samples of ``emg``
    (n_samples, 11) [V], or None when fewer were recorded."""
    if emg.shape[0] < QUALITY_WINDOW:
        return None
    return check_quality(emg[-QUALITY_WINDOW:], fs, mains_hz)


def one_mvc_trial(synth: ProtocolSynthesizer, muscle: str) -> Recording:
    """One repetition of ``muscle``'s MVC by :meth:`ProtocolSynthesizer.mvc` (date group 1):
    the wizard records one repetition per click (the paper's five, 1-2 min apart, are five
    redos). Synthesisers with a ``repetitions`` parameter are asked for one."""
    if "repetitions" in inspect.signature(synth.mvc).parameters:
        return synth.mvc(muscle, 1, repetitions=1)  # type: ignore[call-arg, unused-ignore]
    return synth.mvc(muscle, 1)


class MvcTrialRun:
    """The in-process virtual patient's MVC trial of ``muscle``, revealed as time passes.

    The samples are those of :func:`one_mvc_trial` (the same subject and session profile as
    the patient's :class:`~myoreach_dashboard.patient_emg.PatientEmg` of that seed: subject 1,
    date group 1), synthesised at the start and handed out by :meth:`step`. The trial is 1 s
    rest, 0.5 s rise, the hold, 0.5 s fall, 1 s rest: the contraction cue lasts from 1 s to
    the start of the fall (trial length - 1.5 s).

    Args:
        muscle: the muscle.
        synth: the patient's protocol synthesiser (one per MVC step: fatigue carries over).
        speedup: trial time per wall-clock time.
    """

    def __init__(self, muscle: str, synth: ProtocolSynthesizer, speedup: float = 1.0) -> None:
        check_muscle(muscle)
        if not speedup > 0:
            raise ValueError(f"speedup must be > 0, got {speedup}")
        self.muscle = muscle
        self.speedup = speedup
        self.scale = 1.0  # clinic timing, played faster
        self.mains_hz = synth.mains_hz
        self._emg = one_mvc_trial(synth, muscle).emg
        self.fs = synth.fs
        self.contract = self._emg.shape[0] / self.fs - MVC_READY - MVC_RELAX
        self._n = 0

    @property
    def done(self) -> bool:
        """All samples of the trial are out."""
        return self._n >= self._emg.shape[0]

    @property
    def fraction(self) -> float:
        """Progress in [0, 1]."""
        return self._n / self._emg.shape[0]

    def cue(self) -> MvcCue:
        """The cue now."""
        return mvc_cue_at(self._n / self.fs, self.muscle, contract=self.contract)

    def step(self, dt: float) -> MvcCue:
        """Advance by ``dt`` [s] of wall time (× ``speedup`` of trial time)."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        self._n = min(self._emg.shape[0], self._n + round(dt * self.speedup * self.fs))
        return self.cue()

    def quality(self) -> list[ChannelQuality] | None:
        """Quality of the last 0.5 s, or None before 0.5 s are recorded."""
        return tail_quality(self._emg[: self._n], self.fs, self.mains_hz)

    def recording(self) -> Recording:
        """The trial's EMG so far."""
        return mvc_recording(self._emg[: self._n], self.fs)

    def close(self) -> None:
        """Nothing to release."""


def contraction_ratio(rec: Recording, muscle: str, mains_hz: float, scale: float = 1.0) -> float:
    """Envelope of ``muscle``'s channel in the middle of the contraction cue over its envelope
    in the last half of the ``get ready`` cue (the trial's cue timing × ``scale``)."""
    i = check_muscle(muscle)
    env = _envelope(rec, mains_hz)[:, i]
    fs = rec.fs
    rest = env[round(0.5 * MVC_READY * scale * fs) : round(MVC_READY * scale * fs)]
    lo = (MVC_READY + 0.25 * MVC_CONTRACT) * scale
    hold = env[round(lo * fs) : round((MVC_READY + MVC_CONTRACT) * scale * fs)]
    if rest.size == 0 or hold.size == 0:
        raise ValueError(f"the {muscle} trial is too short ({rec.duration:.2f} s)")
    return float(np.mean(hold) / max(float(np.mean(rest)), 1e-12))


def percent_mvc(
    emg: NDArray[np.floating], mvc: NDArray[np.float64], mains_hz: float, fs: float = EMG_FS
) -> NDArray[np.float64]:
    """Activity of each channel now, in % of its MVC: the mean envelope of the last quarter of
    ``emg`` (n_samples, 11) [V] (the chain of :func:`compute_mvc`, started at rest on the
    window: use ≥ 0.5 s so the 5 Hz envelope has settled) over ``mvc`` (11,) [V], × 100.

    Raises:
        ValueError: fewer than 256 samples, or a bad MVC vector.
    """
    x = np.asarray(emg, dtype=np.float64)
    if x.ndim != 2 or x.shape[0] < 256:
        raise ValueError(f"need (>=256, n_channels) samples, got shape {x.shape}")
    env = preprocess(x, PreprocessConfig(fs=fs, notch_hz=mains_hz), mvc=mvc).envelope
    return np.asarray(100.0 * env[-(x.shape[0] // 4) :].mean(axis=0), dtype=np.float64)


def percent_mvc_line(pct: NDArray[np.float64], top: int = 3) -> str:
    """Markdown line of the ``top`` most active muscles, e.g.
    ``"Muscles now: middle deltoid 23 %MVC, infraspinatus 18 %MVC, ..."``."""
    order = np.argsort(pct)[::-1][:top]
    parts = [f"{CHANNEL_NAMES[i].replace('_', ' ')} {pct[i]:.0f} %MVC" for i in order]
    return "Muscles now: " + ", ".join(parts)


MuscleStatus = Literal["pending", "recorded", "skipped"]


class MvcCalibration:
    """The wizard's way through the 11 muscles: each is recorded, skipped or redone.

    Args:
        mains_hz: mains frequency of the site [Hz] (the envelope's notch).
    """

    def __init__(self, mains_hz: float) -> None:
        self.mains_hz = mains_hz
        self.trials: dict[str, Recording] = {}
        self.ratios: dict[str, float] = {}
        self.status: dict[str, MuscleStatus] = dict.fromkeys(CHANNEL_NAMES, "pending")

    @property
    def current(self) -> str | None:
        """The first muscle still pending, or None when every muscle is recorded or skipped."""
        return next((m for m in CHANNEL_NAMES if self.status[m] == "pending"), None)

    @property
    def complete(self) -> bool:
        """Every muscle is recorded or skipped, and at least one is recorded."""
        return self.current is None and bool(self.trials)

    def accept(self, muscle: str, rec: Recording, scale: float = 1.0) -> float:
        """Keep ``rec`` as the MVC trial of ``muscle`` (replacing an earlier one); returns its
        :func:`contraction_ratio`."""
        check_muscle(muscle)
        ratio = contraction_ratio(rec, muscle, self.mains_hz, scale)
        self.trials[muscle] = rec
        self.ratios[muscle] = ratio
        self.status[muscle] = "recorded"
        return ratio

    def skip(self, muscle: str) -> None:
        """Skip ``muscle`` (its channel's MVC will be estimated)."""
        check_muscle(muscle)
        self.trials.pop(muscle, None)
        self.ratios.pop(muscle, None)
        self.status[muscle] = "skipped"

    def redo(self, muscle: str) -> None:
        """Forget ``muscle``'s trial: it is pending again (the next one to record)."""
        check_muscle(muscle)
        self.trials.pop(muscle, None)
        self.ratios.pop(muscle, None)
        self.status[muscle] = "pending"

    def result(self) -> MvcResult:
        """:func:`compute_mvc` of the recorded trials."""
        return compute_mvc(self.trials, self.mains_hz)

    def table_markdown(self) -> str:
        """Per muscle: status, contraction ratio and (once complete) the MVC [µV]."""
        res = self.result() if self.trials else None
        lines = ["| muscle | status | contraction / rest | MVC [µV] |", "|---|---|---|---|"]
        for i, m in enumerate(CHANNEL_NAMES):
            st = self.status[m]
            ratio = self.ratios.get(m)
            flag = " ⚠ redo" if ratio is not None and ratio < MIN_CONTRACTION_RATIO else ""
            r = "" if ratio is None else f"{ratio:.1f}{flag}"
            v = ""
            if res is not None:
                v = f"{1e6 * res.mvc[i]:.1f}" + ("" if res.measured[i] else " (estimated)")
            lines.append(f"| {m.replace('_', ' ')} | {st} | {r} | {v} |")
        return "\n".join(lines)
