"""Sub-class training: one model for all arm postures, trained on (region, direction) labels.

A direction's muscle pattern changes with the arm's posture (the workspace regions L, M, R),
so in one model for all regions each direction is three clusters, and a direction in one
region can look like a neighbouring direction in another. :class:`SubclassClassifier` trains
its inner model on sub-classes, one per (group, class) pair (the rest class stays a single
class: the noise floor does not depend on posture), and at inference sums the sub-class
probabilities of each class. The group (e.g. the recording's region) is needed for training
only; the fitted model takes windows alone, like every other classifier.

Name: ``<arch>@region`` (e.g. ``mlcnn-xsession@region``); the group key is the
:class:`~myoreach_models.datasets.WindowSet` group of that name.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from myoreach_models.artifact_file import (
    classifier_bytes,
    classifier_from_bytes,
    read_artifact,
    write_artifact,
)
from myoreach_models.classifier import ClassifierError, FitReport, IntentClassifier, Windows
from myoreach_models.stream_spec import StreamSpec

ARTIFACT_FORMAT: Final[str] = "myoreach-subclass/1"
MARKER: Final[str] = "@"
#: Group keys a sub-class model may be trained on.
GROUP_KEYS: Final[tuple[str, ...]] = ("region",)


class SubclassClassifier(IntentClassifier):
    """``inner`` trained on (group, class) sub-classes; probabilities summed per class.

    Args:
        inner: an unfitted classifier (any architecture, also an ensemble).
        group_key: the training-data group that splits the classes (:data:`GROUP_KEYS`).
        rest_class: the label kept as one class in every group (None: split every class).
    """

    def __init__(
        self, inner: IntentClassifier, group_key: str = "region", rest_class: int | None = 0
    ) -> None:
        super().__init__()
        if group_key not in GROUP_KEYS:
            raise ClassifierError(
                f"unknown sub-class group {group_key!r}; choose from {', '.join(GROUP_KEYS)}"
            )
        self.inner = inner
        self.group_key = group_key
        self.rest_class = rest_class
        self.architecture = f"{inner.architecture}{MARKER}{group_key}"
        #: class label of each sub-class label (sub-class codes are 0..n_sub-1).
        self.class_of: npt.NDArray[np.int64] | None = None
        self._code: dict[tuple[str, int], int] = {}

    # labels ----------------------------------------------------------------------------
    def encode(
        self, labels: npt.NDArray[np.integer[Any]], groups: npt.NDArray[Any], *, grow: bool
    ) -> npt.NDArray[np.int64]:
        """Sub-class codes ``(n_windows,)`` of ``labels`` in ``groups`` (both ``(n_windows,)``).

        ``grow`` adds unseen (group, class) pairs (training); otherwise they are refused.

        Raises:
            ClassifierError: lengths differ, or an unseen pair when not growing.
        """
        y = np.asarray(labels, dtype=np.int64)
        g = np.asarray(groups).astype(str)
        if y.shape != g.shape:
            raise ClassifierError(
                f"{len(y)} labels but {len(g)} {self.group_key} values: one per window needed"
            )
        out = np.empty(len(y), np.int64)
        for i, (grp, lab) in enumerate(zip(g, y, strict=True)):
            key = ("*" if lab == self.rest_class else str(grp), int(lab))
            code = self._code.get(key)
            if code is None:
                if not grow:
                    raise ClassifierError(f"class {lab} in {self.group_key} {grp} was not trained")
                code = self._code[key] = len(self._code)
            out[i] = code
        return out

    # training --------------------------------------------------------------------------
    def fit(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Refused: a sub-class model needs the group of each window (:meth:`fit_groups`)."""
        raise ClassifierError(
            f"{self.architecture} needs the {self.group_key} of every training window; "
            f"train it on data that records the {self.group_key} (the synthetic protocol)"
        )

    def fit_groups(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        groups: npt.NDArray[Any],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]], npt.NDArray[Any]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Fit ``inner`` on the sub-classes of ``(labels, groups)``.

        Args:
            windows: ``(n_windows, n_channels, length)`` preprocessed windows.
            labels: ``(n_windows,)`` class labels.
            groups: ``(n_windows,)`` group (e.g. region) of each window.
            validation: optional ``(windows, labels, groups)`` (networks stop early on its
                sub-class accuracy).

        Returns:
            The inner report with train and validation accuracies of the *classes*.
        """
        t0 = time.perf_counter()
        w, y = self._check_fit_input(windows, labels)
        self._code = {}
        sub = self.encode(y, groups, grow=True)
        val = None
        if validation is not None:
            val = (validation[0], self.encode(validation[1], validation[2], grow=True))
        self._set_codes(self._code)
        report = self.inner.fit(w, sub, val, progress=progress)
        self._check_inner()
        self.input_shape = (int(w.shape[1]), int(w.shape[2]))
        report.train_accuracy = self.score(w, y)
        if validation is not None:
            report.validation_accuracy = self.score(validation[0], validation[1])
        report.seconds = time.perf_counter() - t0
        return report

    def _set_codes(self, codes: dict[tuple[str, int], int]) -> None:
        """Adopt the (group, class) → sub-class table; derive ``class_of`` and ``classes_``."""
        self._code = codes
        self.class_of = np.empty(len(codes), np.int64)
        for (_, lab), code in codes.items():
            self.class_of[code] = lab
        self.classes_ = np.unique(self.class_of)

    def refit_classical(
        self, windows: Windows, labels: npt.NDArray[np.integer[Any]], groups: npt.NDArray[Any]
    ) -> None:
        """Refit a classical inner model, or the classical members of an inner ensemble, on
        ``windows`` (e.g. train + validation) with their sub-classes; networks are kept."""
        from myoreach_models.ensemble import EnsembleClassifier
        from myoreach_models.neural import NeuralClassifier

        sub = self.encode(labels, groups, grow=False)
        if isinstance(self.inner, EnsembleClassifier):
            self.inner.refit_classical(windows, sub)
        elif not isinstance(self.inner, NeuralClassifier):
            self.inner.fit(windows, sub)
        self._check_inner()

    def _check_inner(self) -> None:
        """The inner model must have seen every sub-class (a pair missing from the fit
        windows but present in the validation windows would leave a column out)."""
        assert self.class_of is not None
        inner_classes = self.inner.classes_
        if inner_classes is None or not np.array_equal(
            inner_classes, np.arange(len(self.class_of))
        ):
            raise ClassifierError(
                f"every (class, {self.group_key}) pair needs training windows; the model "
                f"saw {0 if inner_classes is None else len(inner_classes)} of "
                f"{len(self.class_of)}"
            )

    # inference -------------------------------------------------------------------------
    def predict_proba(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Class probabilities ``(n_windows, n_classes)``: sums of the sub-class columns."""
        if self.class_of is None or self.classes_ is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        w = self._check_predict_input(windows)
        sub = self.inner.predict_proba(w)
        col = np.searchsorted(self.classes_, self.class_of)
        out = np.zeros((len(w), len(self.classes_)))
        np.add.at(out.T, col, sub.T)
        return out

    def hyperparameters(self) -> dict[str, Any]:
        """The inner model's hyperparameters and the group key."""
        return {"subclass_group": self.group_key, "inner": self.inner.hyperparameters()}

    # persistence -----------------------------------------------------------------------
    def save(self, path: Path) -> None:
        """One skops file holding the inner model's own artifact and the sub-class table."""
        if self.class_of is None or self.input_shape is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        write_artifact(
            path,
            {
                "format": ARTIFACT_FORMAT,
                "inner": classifier_bytes(self.inner),
                "group_key": self.group_key,
                "rest_class": self.rest_class,
                "codes": [[grp, lab, code] for (grp, lab), code in self._code.items()],
                "spec": self.spec.to_dict() if self.spec else None,
            },
        )

    @classmethod
    def load(cls, path: Path) -> SubclassClassifier:
        """Read a model written by :meth:`save`."""
        blob = read_artifact(path, ARTIFACT_FORMAT, "sub-class")
        inner = classifier_from_bytes(*blob["inner"])
        model = cls(inner, blob["group_key"], blob["rest_class"])
        model._set_codes({(str(g), int(lab)): int(c) for g, lab, c in blob["codes"]})
        model.input_shape = inner.input_shape
        model.spec = StreamSpec.from_dict(blob["spec"]) if blob["spec"] else None
        return model
