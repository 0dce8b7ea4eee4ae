"""The one interface every intent classifier follows (networks and classical baselines)."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from myoreach_models.stream_spec import StreamSpec

Windows = npt.NDArray[np.floating[Any]]
"""Windows of the preprocessed signal, ``(n_windows, n_channels, window_length)``."""


class ClassifierError(ValueError):
    """Bad input to a classifier (wrong shape, unfitted model, unreadable artifact)."""


@dataclass
class FitReport:
    """What training produced.

    Attributes:
        train_accuracy: Accuracy on the training windows after the last epoch, in [0, 1].
        validation_accuracy: Accuracy on the validation windows (``None`` without validation).
        history: Per-epoch records (``epoch``, ``loss``, ``train_accuracy``,
            ``validation_accuracy``) for networks; empty for classical models.
        seconds: Training wall-clock time [s].
    """

    train_accuracy: float
    validation_accuracy: float | None = None
    history: list[dict[str, float]] = field(default_factory=list)
    seconds: float = 0.0


class IntentClassifier(ABC):
    """fit / predict_proba / save / load for windows ``(n_windows, n_channels, length)``.

    ``classes_`` holds the class label of each ``predict_proba`` column after :meth:`fit`;
    ``spec`` (optional) records the stream the model was trained on.
    """

    architecture: str = ""

    def __init__(self) -> None:
        self.classes_: npt.NDArray[np.int64] | None = None
        self.spec: StreamSpec | None = None
        self.input_shape: tuple[int, int] | None = None

    @abstractmethod
    def fit(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Train on ``windows`` with integer ``labels`` ``(n_windows,)``."""

    @abstractmethod
    def predict_proba(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Class probabilities ``(n_windows, n_classes)``, columns in ``classes_`` order."""

    @abstractmethod
    def save(self, path: Path) -> None:
        """Write the fitted model to ``path`` (one file)."""

    @abstractmethod
    def hyperparameters(self) -> dict[str, Any]:
        """The settings that define this model (JSON-able)."""

    def predict(self, windows: Windows) -> npt.NDArray[np.int64]:
        """Most probable class label of each window ``(n_windows,)``."""
        proba = self.predict_proba(windows)
        assert self.classes_ is not None
        return self.classes_[np.argmax(proba, axis=1)]

    def score(self, windows: Windows, labels: npt.NDArray[np.integer[Any]]) -> float:
        """Window accuracy in [0, 1]."""
        return float(np.mean(self.predict(windows) == np.asarray(labels)))

    # helpers for subclasses -------------------------------------------------------------
    def _check_fit_input(
        self, windows: Windows, labels: npt.NDArray[np.integer[Any]]
    ) -> tuple[Windows, npt.NDArray[np.int64]]:
        w = np.asarray(windows, dtype=np.float32)
        y = np.asarray(labels)
        if w.ndim != 3:
            raise ClassifierError(
                f"windows must be (n_windows, n_channels, length), got shape {w.shape}"
            )
        if y.shape != (w.shape[0],):
            raise ClassifierError(f"labels must have shape ({w.shape[0]},), got {y.shape}")
        if not np.issubdtype(y.dtype, np.integer):
            raise ClassifierError(f"labels must be integers, got dtype {y.dtype}")
        if not np.all(np.isfinite(w)):
            raise ClassifierError("windows contain NaN or inf")
        if len(np.unique(y)) < 2:
            raise ClassifierError("need at least two classes to train")
        return w, y.astype(np.int64)

    def _check_predict_input(self, windows: Windows) -> Windows:
        if self.classes_ is None or self.input_shape is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        w = np.asarray(windows, dtype=np.float32)
        if w.ndim != 3 or tuple(w.shape[1:]) != self.input_shape:
            raise ClassifierError(
                f"windows must be (n_windows, {self.input_shape[0]}, {self.input_shape[1]}), "
                f"got shape {w.shape}"
            )
        if not np.all(np.isfinite(w)):
            raise ClassifierError("windows contain NaN or inf")
        return w
