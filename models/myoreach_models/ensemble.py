"""An ensemble of intent classifiers: the mean of their class probabilities.

Name ``A+B[+C...]`` (e.g. ``lda-ls9-log-aug+mlcnn-robust``): each member is any
architecture :func:`myoreach_models.factory.make_classifier` knows; they are trained on the
same windows (networks with early stopping on the validation windows) and their
``predict_proba`` columns are averaged with equal weights. Members must see the same classes.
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

ARTIFACT_FORMAT: Final[str] = "myoreach-ensemble/1"
SEPARATOR: Final[str] = "+"


class EnsembleClassifier(IntentClassifier):
    """Equal-weight average of the probabilities of ``members`` (unfitted classifiers)."""

    def __init__(self, members: list[IntentClassifier]) -> None:
        super().__init__()
        if len(members) < 2:
            raise ClassifierError(f"an ensemble needs at least two members, got {len(members)}")
        self.members = members
        self.architecture = SEPARATOR.join(m.architecture for m in members)

    def fit(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Fit every member on ``windows`` ``(n_windows, n_channels, length)`` (networks stop
        early on ``validation``); the report's accuracies are the ensemble's."""
        t0 = time.perf_counter()
        w, y = self._check_fit_input(windows, labels)
        history: list[dict[str, float]] = []
        for m in self.members:
            history += m.fit(w, y, validation, progress=progress).history
        self._check_members()
        self.input_shape = (int(w.shape[1]), int(w.shape[2]))
        report = FitReport(train_accuracy=self.score(w, y), history=history)
        if validation is not None:
            report.validation_accuracy = self.score(*validation)
        report.seconds = time.perf_counter() - t0
        return report

    def refit_classical(self, windows: Windows, labels: npt.NDArray[np.integer[Any]]) -> None:
        """Refit the non-network members on ``windows`` (e.g. train + validation), keeping the
        networks (whose epochs were chosen on the validation windows)."""
        from myoreach_models.neural import NeuralClassifier

        for m in self.members:
            if not isinstance(m, NeuralClassifier):
                m.fit(windows, labels)
        self._check_members()

    def _check_members(self) -> None:
        first = self.members[0].classes_
        assert first is not None
        for m in self.members[1:]:
            if m.classes_ is None or not np.array_equal(m.classes_, first):
                raise ClassifierError(
                    f"ensemble members disagree on the classes: {first} vs {m.classes_}"
                )
        self.classes_ = first

    def predict_proba(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Mean member probabilities ``(n_windows, n_classes)``."""
        w = self._check_predict_input(windows)
        return np.mean([m.predict_proba(w) for m in self.members], axis=0)

    def hyperparameters(self) -> dict[str, Any]:
        """Each member's architecture and hyperparameters."""
        return {
            "members": [
                {"architecture": m.architecture, **m.hyperparameters()} for m in self.members
            ]
        }

    def save(self, path: Path) -> None:
        """One skops file holding each member's own artifact (bytes and file suffix)."""
        if self.classes_ is None or self.input_shape is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        blob = {
            "format": ARTIFACT_FORMAT,
            "members": [classifier_bytes(m) for m in self.members],
            "spec": self.spec.to_dict() if self.spec else None,
        }
        write_artifact(path, blob)

    @classmethod
    def load(cls, path: Path) -> EnsembleClassifier:
        """Read an ensemble written by :meth:`save`."""
        blob = read_artifact(path, ARTIFACT_FORMAT, "ensemble")
        members = [classifier_from_bytes(suffix, data) for suffix, data in blob["members"]]
        model = cls(members)
        model._check_members()
        model.input_shape = members[0].input_shape
        model.spec = StreamSpec.from_dict(blob["spec"]) if blob["spec"] else None
        return model
