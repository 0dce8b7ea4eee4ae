"""Evaluation protocols: the paper's leave-one-date-group-out runs on protocol recordings,
the ContractionIntensity ``within`` / ``level50`` protocols on real subjects and the MultiDay
``cross-day`` protocol (train on some days, test on later ones) on real recordings."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
from sklearn.metrics import confusion_matrix

from myoreach.signal.config import PreprocessConfig
from myoreach_models.classical import FeatureClassifier
from myoreach_models.classifier import FitReport, IntentClassifier
from myoreach_models.datasets import contraction_intensity as ci
from myoreach_models.datasets import multiday as md
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.mvc_normalisation import perturb_references, recordings_mvc
from myoreach_models.datasets.synthetic import (
    PAPER_SETTLE_S,
    load_recordings,
    recordings_windows,
)
from myoreach_models.datasets.window_set import Representation, WindowSet
from myoreach_models.ensemble import EnsembleClassifier
from myoreach_models.factory import make_classifier
from myoreach_models.hyperparameters import Hyperparameters
from myoreach_models.neural import NeuralClassifier, TrainingOptions
from myoreach_models.stream_spec import StreamSpec
from myoreach_models.subclasses import SubclassClassifier

ClassifierMaker = Callable[[], IntentClassifier]

#: How far an adapted LDA's class means move to a new day's calibration means (0..1).
ADAPT_WEIGHT = 0.5
#: Bin width of the accuracy by time since the latest cue change (``per_since_cue``) [s].
SINCE_CUE_BIN_S = 0.25


@dataclass
class RunResult:
    """One train/test run: accuracies in [0, 1], test labels and predictions ``(n_test,)``,
    training time [s] and the epochs a network trained (early stopping included; None for
    classical models)."""

    validation_accuracy: float | None
    accuracy: float
    y_true: npt.NDArray[np.int64]
    y_pred: npt.NDArray[np.int64]
    seconds: float
    epochs: int | None = None


def spec_of(data: WindowSet, classes: npt.NDArray[np.int64]) -> StreamSpec:
    """The :class:`StreamSpec` of a window set (with the classes the model outputs)."""
    return StreamSpec(
        channel_names=data.channel_names,
        fs=data.fs,
        window=data.window,
        increment=data.increment,
        classes=tuple(int(c) for c in classes),
        preprocessing=data.preprocessing,
    )


def split_validation(
    data: WindowSet, fraction: float = 0.2, seed: int = 0, by: str | None = None
) -> tuple[WindowSet, WindowSet]:
    """Random (train, validation) split; ``by`` names a group key split as whole units
    (e.g. ``"trial"``, so overlapping windows of one trial never straddle the split)."""
    rng = np.random.default_rng(seed)
    if by is None:
        idx = rng.permutation(len(data))
        n_val = max(1, round(fraction * len(data)))
        val = np.zeros(len(data), bool)
        val[idx[:n_val]] = True
    else:
        units = np.unique(data.groups[by])
        chosen = rng.permutation(units)[: max(1, round(fraction * len(units)))]
        val = np.isin(data.groups[by], chosen)
    return data.subset(~val), data.subset(val)


def fit_validated(
    clf: IntentClassifier, fit_set: WindowSet, val_set: WindowSet, *, progress: bool = False
) -> FitReport:
    """``clf.fit`` on ``fit_set`` with ``val_set`` as validation; a sub-class model
    (:class:`~myoreach_models.subclasses.SubclassClassifier`) gets each window's group too.

    Raises:
        DatasetError: a sub-class model on data without its group (e.g. no ``region``).
    """
    if not isinstance(clf, SubclassClassifier):
        return clf.fit(
            fit_set.windows, fit_set.labels, (val_set.windows, val_set.labels), progress=progress
        )
    key = clf.group_key
    if key not in fit_set.groups or key not in val_set.groups:
        raise DatasetError(f"{clf.architecture} needs the {key} of each window")
    return clf.fit_groups(
        fit_set.windows,
        fit_set.labels,
        fit_set.groups[key],
        (val_set.windows, val_set.labels, val_set.groups[key]),
        progress=progress,
    )


def train_and_test(
    make: ClassifierMaker,
    train: WindowSet,
    test: WindowSet,
    *,
    validation_fraction: float = 0.2,
    validation_by: str | None = None,
    seed: int = 0,
    progress: bool = False,
) -> tuple[IntentClassifier, RunResult]:
    """Split ``train`` 80/20 into train/validation, fit, and score on ``test``.

    Networks keep the weights of their best validation epoch; classical models are refit
    on all of ``train`` after the validation score is taken.
    """
    fit_set, val_set = split_validation(train, validation_fraction, seed, validation_by)
    clf = make()
    report = fit_validated(clf, fit_set, val_set, progress=progress)
    if isinstance(clf, SubclassClassifier):
        clf.refit_classical(train.windows, train.labels, train.groups[clf.group_key])
    elif isinstance(clf, EnsembleClassifier):
        clf.refit_classical(train.windows, train.labels)
    elif not isinstance(clf, NeuralClassifier):
        # cheap models: validation accuracy from the split, then refit on all training data
        clf.fit(train.windows, train.labels)
    assert clf.classes_ is not None
    clf.spec = spec_of(train, clf.classes_)
    y_pred = clf.predict(test.windows)
    return clf, RunResult(
        validation_accuracy=report.validation_accuracy,
        accuracy=float(np.mean(y_pred == test.labels)),
        y_true=test.labels,
        y_pred=y_pred,
        seconds=report.seconds,
        epochs=len(report.history) if report.history else None,
    )


def maker(
    arch: str,
    hp: Hyperparameters | None = None,
    epochs: int | None = None,
    seed: int = 0,
    threads: int = 2,
    patience: int | None = None,
) -> ClassifierMaker:
    """A factory of fresh classifiers of ``arch`` (networks get ``epochs``, early-stopping
    ``patience`` and ``threads``; None keeps the :class:`TrainingOptions` default)."""
    opts = TrainingOptions(seed=seed, threads=threads)
    if epochs:
        opts = replace(opts, epochs=epochs)
    if patience is not None:
        opts = replace(opts, patience=patience)
    return lambda: make_classifier(arch, hp, opts, seed)


def _mean(values: list[float]) -> float:
    return float(np.mean(values)) if values else float("nan")


def evaluate_contraction_intensity(
    data_dir: Path,
    protocol: str,
    make: ClassifierMaker,
    subjects: list[int] | None = None,
    progress: bool = False,
    on_result: Callable[[int, RunResult], None] | None = None,
) -> dict[str, Any]:
    """Run ``protocol`` (``within`` / ``level50``) for each subject.

    Returns:
        ``{"dataset", "protocol", "per_subject": {"S1": acc, ...}, "mean_accuracy",
        "per_subject_validation", "per_subject_epochs", "confusion_matrix"}`` (accuracies in
        [0, 1]; epochs trained by a network, None for classical models).
    """
    if protocol not in ci.PROTOCOLS:
        raise DatasetError(f"unknown protocol {protocol!r}; choose from {', '.join(ci.PROTOCOLS)}")
    subjects = subjects or ci.available_subjects(data_dir)
    if not subjects:
        raise DatasetError(f"no S{{n}}.npz files in {data_dir}")
    per, per_val, y_true, y_pred = {}, {}, [], []
    epochs: dict[str, int | None] = {}
    for s in subjects:
        data = ci.subject_windows(ci.load_subject(ci.subject_path(data_dir, s)))
        train, test = ci.protocol_split(data, protocol)
        _, res = train_and_test(make, train, test, validation_by="trial", progress=progress)
        per[f"S{s}"] = res.accuracy
        per_val[f"S{s}"] = res.validation_accuracy
        epochs[f"S{s}"] = res.epochs
        y_true.append(res.y_true)
        y_pred.append(res.y_pred)
        if on_result:
            on_result(s, res)
    yt, yp = np.concatenate(y_true), np.concatenate(y_pred)
    return {
        "dataset": "contraction-intensity",
        "protocol": protocol,
        "per_subject": per,
        "mean_accuracy": _mean(list(per.values())),
        "per_subject_validation": per_val,
        "per_subject_epochs": epochs,
        "classes": list(ci.CLASS_NAMES),
        "confusion_matrix": confusion_matrix(yt, yp, labels=range(len(ci.CLASS_NAMES))).tolist(),
    }


def evaluate_multiday(
    data_dir: Path,
    make: ClassifierMaker,
    train_days: list[int],
    test_days: list[int],
    progress: bool = False,
    on_result: Callable[[int, RunResult], None] | None = None,
    calibration_s: float = 0.0,
    adapt: bool = False,
) -> dict[str, Any]:
    """The ``cross-day`` protocol: a model trained on every recording of ``train_days``
    (validation: whole held-out training days), tested on every recording of ``test_days``.

    Args:
        calibration_s: > 0: ``calibration_s`` seconds of each recording, after its first
            second (the onset), are its day's calibration
            (:mod:`~myoreach_models.datasets.multiday`): every day is normalised by it and a
            test day is scored only on the windows after it.
        adapt: with a calibration and an LDA, each test day is scored by the model with its
            class means moved halfway (:data:`ADAPT_WEIGHT`) to that day's calibration means
            (:meth:`~myoreach_models.classical.FeatureClassifier.adapted`; ``on_result`` is
            called per test day).

    Returns:
        ``{"dataset": "multiday", "protocol": "cross-day", "train_days", "test_days" (e.g.
        ``"1-30"``), "calibration_s", "adapted", "mean_accuracy" (every test window pooled),
        "uncalibrated_accuracy" (with a calibration: the family trained and tested without
        it, on the same test windows; else None),
        "per_day": {"31": acc, ...}, "validation_accuracy" (mean over the models),
        "epochs" (of the first model), "n_train_windows", "n_test_windows", "classes",
        "confusion_matrix", "per_class": {"0": acc, ...}}`` (accuracies in [0, 1]).

    Raises:
        DatasetError: unreadable files, a day without recordings, test days that do not
            all follow the training days, a calibration out of range, or ``adapt`` without
            a calibration or of a model that is not an LDA.
    """
    md.check_cross_day(train_days, test_days)
    if adapt and calibration_s <= 0:
        raise DatasetError("adaptation uses each test day's calibration: give calibration_s")
    probe = make()
    if adapt and not (isinstance(probe, FeatureClassifier) and probe.model == "lda"):
        raise DatasetError(
            f"adaptation moves an LDA's class means; {probe.architecture} is not one"
        )
    data = md.load_multiday(data_dir)
    train = md.day_windows(data, train_days)
    test = md.day_windows(data, test_days)
    by = "day" if len(train_days) >= 2 else "trial"
    uncalibrated: float | None = None
    if calibration_s > 0:
        calibration, after = md.calibration_masks(test, calibration_s)
        # the same family without the calibration, scored on the same windows: what it adds
        _, raw = train_and_test(make, train, test.subset(after), validation_by=by)
        uncalibrated = raw.accuracy
        train = md.normalise_days(train, md.calibration_masks(train, calibration_s)[0])
        test = md.normalise_days(test, calibration)
    else:
        calibration, after = np.zeros(len(test), bool), np.ones(len(test), bool)
    day = test.groups["day"]
    runs: list[tuple[npt.NDArray[np.int64], RunResult]] = []
    clf, res = train_and_test(make, train, test.subset(after), validation_by=by, progress=progress)
    if adapt:
        assert isinstance(clf, FeatureClassifier)
        for d in test_days:
            cal, scored = test.subset(calibration & (day == d)), test.subset(after & (day == d))
            y_pred = clf.adapted(cal.windows, cal.labels, ADAPT_WEIGHT).predict(scored.windows)
            day_res = replace(
                res,
                accuracy=float(np.mean(y_pred == scored.labels)),
                y_true=scored.labels,
                y_pred=y_pred,
            )
            runs.append((np.full(len(scored), d, np.int64), day_res))
            if on_result:
                on_result(d, day_res)
    else:
        runs.append((day[after], res))
        if on_result:
            on_result(max(test_days), res)
    days = np.concatenate([d for d, _ in runs])
    y_true = np.concatenate([r.y_true for _, r in runs])
    y_pred = np.concatenate([r.y_pred for _, r in runs])
    ok = y_true == y_pred
    vals = [r.validation_accuracy for _, r in runs if r.validation_accuracy is not None]
    classes = range(len(md.CLASS_NAMES))
    return {
        "dataset": "multiday",
        "protocol": "cross-day",
        "train_days": md.day_ranges(train_days),
        "test_days": md.day_ranges(test_days),
        "calibration_s": calibration_s,
        "adapted": adapt,
        "adapt_weight": ADAPT_WEIGHT if adapt else None,
        "mean_accuracy": float(np.mean(ok)),
        "uncalibrated_accuracy": uncalibrated,
        "per_day": {str(int(d)): float(np.mean(ok[days == d])) for d in np.unique(days)},
        "validation_accuracy": _mean(vals) if vals else None,
        "epochs": runs[0][1].epochs,
        "n_train_windows": len(train),
        "n_test_windows": len(y_true),
        "classes": list(md.CLASS_NAMES),
        "confusion_matrix": confusion_matrix(y_true, y_pred, labels=classes).tolist(),
        "per_class": {str(c): float(np.mean(ok[y_true == c])) for c in np.unique(y_true).tolist()},
    }


def evaluate_synthetic(
    data_dir: Path,
    make: ClassifierMaker,
    region: str | None = None,
    increment: int | None = None,
    representation: Representation = "filtered",
    progress: bool = False,
    on_result: Callable[[int, RunResult], None] | None = None,
    settle: float = PAPER_SETTLE_S,
    mvc: bool = False,
    mvc_error: float = 0.0,
) -> dict[str, Any]:
    """The paper's protocol: for each date group g, train on the others (80 % train, 20 %
    validation, random windows) and test on g (external).

    Args:
        region: ``"L"``, ``"M"``, ``"R"``, or None for one model over all regions.
        settle: windows starting less than this after a cue change are left out of training
            and test [s] (:func:`~myoreach_models.datasets.synthetic.recordings_windows`).
        mvc: rescale each recording's windows by the MVC of its date group, from the MVC
            trials in ``data_dir/mvc`` (:mod:`~myoreach_models.datasets.mvc_normalisation`).
        mvc_error: with ``mvc``, multiply each reference by ``exp(N(0, mvc_error))`` per
            channel and date group (seed 0;
            :func:`~myoreach_models.datasets.mvc_normalisation.perturb_references`): how the
            model fares when the MVC trials are unreliable.

    Returns:
        ``{"per_group": {g: external acc}, "per_group_validation", "per_group_epochs",
        "mean_accuracy" (external),
        "mean_validation_accuracy", "confusion_matrix", "classes", "settle_s", "mvc_normalised",
        "mvc_error",
        "per_force_level": {"5": acc, ...}, "per_class": {"0": acc, ...},
        "per_since_cue": {"0.00": acc, "0.25": ...}}`` (external accuracies pooled over the
        held-out groups; ``per_since_cue`` bins the time from the latest cue change to each
        window's first sample by :data:`SINCE_CUE_BIN_S`).
    """
    recs = load_recordings(data_dir)
    if region is not None:
        recs = [r for r in recs if r.region == region]
        if not recs:
            raise DatasetError(f"no recordings of region {region} in {data_dir}")
    kwargs: dict[str, Any] = {"increment": increment} if increment else {}
    if mvc:
        refs = recordings_mvc(data_dir, recs, PreprocessConfig(fs=recs[0].fs).notch_hz)
        kwargs["mvc"] = perturb_references(refs, mvc_error) if mvc_error else refs
    elif mvc_error:
        raise DatasetError("an MVC error needs MVC normalisation (--mvc)")
    data = recordings_windows(recs, representation=representation, settle=settle, **kwargs)
    if len(data) == 0:
        raise DatasetError(f"no windows left in {data_dir} (settle {settle} s too long?)")
    groups = np.unique(data.groups["date_group"])
    if len(groups) < 2:
        raise DatasetError(f"need at least two date groups, found {groups.tolist()}")
    classes = np.unique(data.labels)
    per, per_val, y_true, y_pred, force, since = {}, {}, [], [], [], []
    epochs: dict[str, int | None] = {}
    for g in groups:
        is_g = data.groups["date_group"] == g
        _, res = train_and_test(make, data.subset(~is_g), data.subset(is_g), progress=progress)
        per[str(int(g))] = res.accuracy
        per_val[str(int(g))] = res.validation_accuracy
        epochs[str(int(g))] = res.epochs
        y_true.append(res.y_true)
        y_pred.append(res.y_pred)
        force.append(data.groups["force_level"][is_g])
        since.append(data.groups["since_cue"][is_g])
        if on_result:
            on_result(int(g), res)
    yt, yp, fl = np.concatenate(y_true), np.concatenate(y_pred), np.concatenate(force)
    sc = np.floor(np.concatenate(since) / SINCE_CUE_BIN_S) * SINCE_CUE_BIN_S
    vals = [v for v in per_val.values() if v is not None]
    ok = yt == yp
    return {
        "dataset": "synthetic",
        "protocol": "paper",
        "region": region or "all",
        "per_group": per,
        "per_group_validation": per_val,
        "per_group_epochs": epochs,
        "mean_accuracy": _mean(list(per.values())),
        "mean_validation_accuracy": _mean(vals),
        "classes": [int(c) for c in classes],
        "confusion_matrix": confusion_matrix(yt, yp, labels=classes).tolist(),
        "settle_s": settle,
        "mvc_normalised": mvc,
        "mvc_error": mvc_error,
        "per_force_level": {f"{f:g}": float(np.mean(ok[fl == f])) for f in np.unique(fl)},
        "per_class": {str(int(c)): float(np.mean(ok[yt == c])) for c in classes},
        "per_since_cue": {f"{b:.2f}": float(np.mean(ok[sc == b])) for b in np.unique(sc)},
    }
