"""Calibration and training for one patient: the isometric protocol, recorded, then L/M/R models.

:class:`ProtocolRun` plays the paper's 85 s protocol for one region and force level, gives the
cue of each moment, records the EMG of the virtual patient (:class:`PatientEmg`: the
musculoskeletal model of :mod:`myoreach.patient`, hand at the region's centre, pushing in the
cued direction with the cued force through its :class:`~myoreach.patient.ManualInput`) and
checks its quality live. :func:`train_region_models` then fits one classifier per region with
the models package (:mod:`myoreach_models`), with the live host's preprocessing and stream
spec (so the models can be registered and served by the host), and reports the accuracy on
the last 20 % of every cue hold (a held-out part of known size, with its 95 % confidence
interval) and the confusion matrix. Given the MVC calibration in effect at each recording, a
region's windows are first divided by it (the paper's MVC normalisation,
:mod:`myoreach_models.datasets.mvc_normalisation`): the model then takes fractions of MVC, and
live, on another day, the host divides by that day's calibration.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray
from scipy.stats import binomtest
from sklearn.metrics import confusion_matrix

from myoreach.channels import EMG_FS, N_CHANNELS, N_CLASSES
from myoreach.live.host_pipeline import IntentModel
from myoreach.live.patient_models import MvcScaledModel
from myoreach.patient import ActivationGrid
from myoreach.patient.protocol import REGION_HAND_XY
from myoreach.recording import Recording
from myoreach.services.calibrations import StoredCalibration
from myoreach.signal import DEFAULT_WINDOW_INCREMENT, PreprocessConfig
from myoreach.signal.errors import SignalError
from myoreach_dashboard.emg_quality import ChannelQuality, check_quality
from myoreach_dashboard.patient_emg import PatientEmg
from myoreach_dashboard.protocol_cues import PROTOCOL_DURATION, Cue, check_protocol, cue_at
from myoreach_models.classifier import IntentClassifier
from myoreach_models.datasets.synthetic import recordings_windows, training_settle
from myoreach_models.datasets.window_set import WindowSet
from myoreach_models.evaluation import spec_of, train_and_test
from myoreach_models.factory import make_classifier
from myoreach_models.model_choice import STATION_ARCH

#: Fraction of every cue hold (its last part) the wizard holds out to report the accuracy.
HELD_OUT_FRACTION = 0.2
#: Length of the window the live quality check looks at [samples] (0.5 s).
QUALITY_WINDOW = 1000
#: Largest force level of the protocol [N] (the virtual patient's effort 1).
MAX_FORCE = 25.0


class ProtocolRun:
    """One protocol recording in progress.

    Args:
        region: ``"L"``, ``"M"`` or ``"R"``.
        force_level: 5, 10, 15, 20 or 25 [N].
        mains_hz: mains frequency of the site (quality check and synthesis) [Hz].
        grid: the virtual patient's activation grid (:func:`~myoreach_dashboard.patient_emg.
            load_grid`).
        seed: seed of the virtual patient.
    """

    def __init__(
        self,
        region: str,
        force_level: float,
        mains_hz: float,
        grid: ActivationGrid,
        seed: int = 0,
    ) -> None:
        check_protocol(force_level, region)
        self.region = region
        self.force_level = force_level
        self.mains_hz = mains_hz
        self.t = 0.0
        self._emg = PatientEmg(grid, seed=seed, mains_hz=mains_hz)
        self._emg.set_hand(REGION_HAND_XY[region])
        self._effort = min(1.0, force_level / self._emg.max_force)
        self._chunks: list[NDArray[np.float32]] = []
        self._labels: list[NDArray[np.int8]] = []
        self._n = 0

    @property
    def done(self) -> bool:
        """The 85 s are over."""
        return self.t >= PROTOCOL_DURATION

    @property
    def fraction(self) -> float:
        """Progress in [0, 1]."""
        return min(1.0, self.t / PROTOCOL_DURATION)

    def cue(self) -> Cue:
        """The cue now."""
        return cue_at(self.t, self.force_level)

    def step(self, dt: float) -> Cue:
        """Advance by ``dt`` [s] of protocol time: the patient pushes toward the cued class."""
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt}")
        if self.done:
            return self.cue()
        n_end = round(min(self.t + dt, PROTOCOL_DURATION) * EMG_FS)
        # Sample by sample cue labels, so a step may straddle a phase change.
        idx = np.arange(self._n, n_end)
        labels = np.array([cue_at(i / EMG_FS, self.force_level).cls for i in idx], dtype=np.int8)
        # one chunk per run of constant cue, in time order (the patient's state carries on)
        cuts = np.flatnonzero(np.diff(labels)) + 1
        for seg in np.split(labels, cuts):
            if seg.size:
                cls = int(seg[0])
                effort = self._effort if cls else 0.0
                self._chunks.append(self._emg.chunk(cls, effort, int(seg.size)))
                self._labels.append(seg)
        self._n = n_end
        self.t = n_end / EMG_FS
        return self.cue()

    def tail(self, n_samples: int = QUALITY_WINDOW) -> NDArray[np.float32]:
        """The last (up to) ``n_samples`` recorded, (n, 11) [V]."""
        if not self._chunks:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        return np.concatenate(self._chunks[-50:])[-n_samples:]

    def quality(self) -> list[ChannelQuality] | None:
        """Quality of the last 0.5 s, or None before 0.5 s are recorded."""
        if self._n < QUALITY_WINDOW:
            return None
        return check_quality(self.tail(QUALITY_WINDOW), EMG_FS, self.mains_hz)

    def recording(self) -> Recording:
        """What was recorded so far, as a :class:`Recording` (label = cue of each sample)."""
        emg = np.concatenate(self._chunks) if self._chunks else np.zeros((0, N_CHANNELS))
        label = np.concatenate(self._labels) if self._labels else np.zeros(0, np.int8)
        return Recording(
            emg=emg.astype(np.float32),
            label=label,
            fs=EMG_FS,
            force_level=self.force_level,
            region=self.region,
        )


@dataclass(frozen=True)
class RegionModel:
    """Result of training one region's classifier.

    Attributes:
        region: ``"L"``, ``"M"`` or ``"R"``.
        n_windows: labelled windows of the region's recordings.
        accuracy: accuracy on the held-out windows (the last 20 % of each cue hold), in [0, 1].
        confusion: (9, 9) held-out confusion, rows true class, columns predicted.
        classifier: the fitted classifier (on MVC-normalised windows when ``mvc`` is set).
        mvc: (11,) MVC reference of the region's latest recording [V], or None: the model
            takes raw windows.
    """

    region: str
    n_windows: int
    accuracy: float
    confusion: NDArray[np.int64]
    classifier: IntentClassifier | None = field(default=None, compare=False, repr=False)
    mvc: NDArray[np.float64] | None = field(default=None, compare=False, repr=False)
    arch: str = STATION_ARCH

    @property
    def n_held_out(self) -> int:
        """Held-out windows the accuracy was measured on."""
        return int(self.confusion.sum())

    @property
    def interval(self) -> tuple[float, float]:
        """95 % Wilson confidence interval of :attr:`accuracy` over the held-out windows."""
        n = self.n_held_out
        ci = binomtest(int(np.trace(self.confusion)), n).proportion_ci(0.95, method="wilson")
        return float(ci.low), float(ci.high)

    def live_model(self) -> IntentModel | None:
        """The classifier for raw live windows: an MVC-normalised one wrapped in
        :class:`~myoreach.live.patient_models.MvcScaledModel` with :attr:`mvc` (what the
        in-process chain runs; the host does the same with the patient's current
        calibration)."""
        if self.classifier is None or self.mvc is None:
            return self.classifier
        return MvcScaledModel(self.classifier, self.mvc)


def hold_ids(data: WindowSet) -> NDArray[np.int64]:
    """``(n_windows,)`` index of each window's cue hold: windows in time order per recording,
    a new hold wherever the time since the latest cue change falls (a new cue) or the
    recording changes."""
    rec, since = data.groups["recording"], data.groups["since_cue"]
    new = np.ones(len(data), bool)
    new[1:] = (rec[1:] != rec[:-1]) | (since[1:] < since[:-1])
    return np.cumsum(new) - 1


def held_out_split(
    data: WindowSet, fraction: float = HELD_OUT_FRACTION
) -> tuple[WindowSet, WindowSet]:
    """(train, held out): the last ``fraction`` of each cue hold's windows held out (at least
    one of a hold with two or more). Every class keeps training windows from every hold, and
    no held-out window lies between two training windows of its hold, as a random window split
    would put it (its neighbours, almost the same signal, in the training set)."""
    hold = hold_ids(data)
    test = np.zeros(len(data), bool)
    for h in np.unique(hold):
        idx = np.flatnonzero(hold == h)
        if len(idx) >= 2:
            test[idx[len(idx) - max(1, round(fraction * len(idx))) :]] = True
    return data.subset(~test), data.subset(test)


def report_epochs(clf: IntentClassifier, report: Callable[[float, str], None]) -> int:
    """Make the networks in ``clf`` (itself, or an ensemble's members) call ``report(fraction,
    text)`` after every epoch, ``fraction`` of all their epochs in [0, 1]; returns how many
    networks report (0 for a classical model, which trains in seconds)."""
    from myoreach_models.neural import NeuralClassifier

    members = getattr(clf, "members", None)
    nets = [m for m in (members if members is not None else [clf])
            if isinstance(m, NeuralClassifier)]  # fmt: skip
    total = sum(n.options.epochs for n in nets)
    offset = 0
    for k, net in enumerate(nets):

        def on_epoch(epoch: int, acc: float, first: int = offset, k: int = k,
                     net: NeuralClassifier = net) -> None:  # fmt: skip
            name = net.architecture if len(nets) == 1 else f"{net.architecture} {k + 1}/{len(nets)}"
            report(min(1.0, (first + epoch) / total),
                   f"{name} epoch {epoch}/{net.options.epochs}, validation {100 * acc:.0f} %")

        net.on_epoch = on_epoch
        offset += net.options.epochs
    return len(nets)


def train_region_models(
    recordings: dict[str, list[Recording]],
    progress: Callable[[float, str], None] | None = None,
    seed: int = 0,
    mains_hz: float = 50.0,
    mvc: Mapping[str, Sequence[NDArray[np.float64]]] | None = None,
    arch: str = STATION_ARCH,
) -> list[RegionModel]:
    """Fit ``arch`` (default :data:`~myoreach_models.model_choice.STATION_ARCH`) per region;
    accuracy and (9, 9) confusion on the last 20 % of every cue hold
    (:func:`held_out_split`).

    The windows are preprocessed like the live host's stream (``PreprocessConfig(notch_hz=
    mains_hz)``, filtered representation, 450-sample windows), without the transition after
    each cue change (:func:`~myoreach_models.datasets.synthetic.training_settle`), and each
    classifier's stream spec is set with the live increment (50 samples), so it can be
    registered in the :class:`~myoreach_models.registry.ModelRegistry` and loaded by the host.

    ``mvc`` gives, for a region, the (11,) MVC reference [V] in effect for each of its
    recordings (same order): that region's windows are divided by it, recording by recording
    (:func:`~myoreach_models.datasets.mvc_normalisation.normalise_windows`), and its model's
    preprocessing record says so. A region not in ``mvc`` is trained on raw windows.

    Raises:
        ValueError: no recordings, a region without any labelled window, or an ``mvc`` list
            whose length is not the region's number of recordings, or a bad MVC vector, or
            an unknown ``arch``.
    """
    from myoreach_models.classifier import ClassifierError

    try:
        make_classifier(arch)
    except ClassifierError as e:
        raise ValueError(str(e)) from e
    regions = [r for r in ("L", "M", "R") if recordings.get(r)]
    if not regions:
        raise ValueError("record the protocol in at least one region first")
    mvc = mvc or {}
    out = []
    for i, region in enumerate(regions):
        if progress:
            progress(i / len(regions), f"training region {region} ({arch})")
        recs = recordings[region]
        refs = _session_refs(region, recs, mvc.get(region))
        if refs is not None:
            # one session key per recording: each is divided by its own calibration
            recs = [replace(r, subject=0, date_group=k) for k, r in enumerate(recs)]
        # the windows right after each cue change carry the cue's label before the patient
        # has answered it (reaction time, force ramp): left out of training
        try:
            windows = recordings_windows(
                recs, PreprocessConfig(notch_hz=mains_hz), settle=training_settle(recs), mvc=refs
            )
        except SignalError as e:  # e.g. a bad MVC vector
            raise ValueError(f"region {region}: {e}") from e
        if len(windows) < 10:
            raise ValueError(f"region {region}: too few windows ({len(windows)}) to train")
        train, test = held_out_split(windows)
        if len(test) == 0:
            raise ValueError(f"region {region}: cue holds too short to hold any window out")
        def make(region: str = region, i: int = i) -> IntentClassifier:
            clf = make_classifier(arch, seed=seed)
            if progress is not None:
                report = progress

                def epoch(f: float, what: str) -> None:
                    report((i + f) / len(regions), f"training region {region} ({arch}): {what}")

                report_epochs(clf, epoch)
            return clf

        clf, result = train_and_test(make, train, test)
        assert clf.classes_ is not None
        clf.spec = replace(spec_of(windows, clf.classes_), increment=DEFAULT_WINDOW_INCREMENT)
        cm = confusion_matrix(result.y_true, result.y_pred, labels=list(range(N_CLASSES)))
        latest = None if refs is None else refs[(0, len(recs) - 1)]
        out.append(
            RegionModel(
                region, len(windows), result.accuracy, cm.astype(np.int64), clf, latest, arch
            )
        )
    if progress:
        progress(1.0, "done")
    return out


def _session_refs(
    region: str, recs: list[Recording], refs: Sequence[NDArray[np.float64]] | None
) -> dict[tuple[int, int], NDArray[np.float64]] | None:
    """``refs`` keyed as :func:`recordings_windows` wants them: (0, index of the recording)."""
    if refs is None:
        return None
    if len(refs) != len(recs):
        raise ValueError(f"region {region}: {len(refs)} MVC references for {len(recs)} recordings")
    return {(0, k): np.asarray(ref, dtype=np.float64) for k, ref in enumerate(refs)}


def mvc_plan(
    recordings: Mapping[str, Sequence[Recording]],
    calibrations: Mapping[str, Sequence[StoredCalibration | None]],
    enabled: bool = True,
) -> tuple[dict[str, list[NDArray[np.float64]]], list[str]]:
    """Which regions :func:`train_region_models` divides by the MVC step, and why.

    Args:
        recordings: region → its protocol recordings.
        calibrations: region → the MVC calibration in effect when each recording started
            (same order; None: no MVC step stored yet).
        enabled: the clinician's choice; False trains every region on raw windows.

    Returns:
        (region → the recordings' (11,) MVC references [V], for ``mvc=``; one line per
        region saying how its model is trained). A region is normalised only when every one
        of its recordings has a calibration.
    """
    refs: dict[str, list[NDArray[np.float64]]] = {}
    lines: list[str] = []
    for region in ("L", "M", "R"):
        n = len(recordings.get(region, ()))
        if not n:
            continue
        cals = list(calibrations.get(region, ()))
        cals += [None] * (n - len(cals))
        ids = sorted({c.id for c in cals if c is not None})
        missing = sum(c is None for c in cals)
        if not enabled:
            lines.append(f"Region {region}: raw windows (MVC normalisation off).")
        elif missing:
            lines.append(
                f"Region {region}: raw windows ({missing} of {n} recordings made before any "
                "MVC step; record the MVC step, then the protocol, to normalise)."
            )
        else:
            refs[region] = [c.mvc for c in cals if c is not None]
            which = ", ".join(str(i) for i in ids)
            guessed = sorted({m.replace("_", " ") for c in cals if c is not None
                              for m in c.estimated})  # fmt: skip
            caveat = (
                f"; estimated, not measured: {', '.join(guessed)} (their %MVC reads high)"
                if guessed
                else ""
            )
            lines.append(
                f"Region {region}: divided by the MVC step (calibration {which}{caveat}); live, "
                "the host divides by the patient's latest calibration."
            )
    return refs, lines
