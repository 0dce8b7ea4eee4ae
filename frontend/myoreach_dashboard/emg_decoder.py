"""The chain of "be the patient": intended direction → EMG → region classifier → intent.

:class:`EmgIntentDecoder` keeps the last second of raw EMG, preprocesses it causally with the
training's chain (:func:`myoreach_models.datasets.window_set.windows_of_trial`, the paper's
band-pass and notch), and classifies the latest 450-sample window with the model of the
cursor's region (L/M/R, from the calibration wizard; the nearest trained region otherwise).
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
from numpy.typing import NDArray

from myoreach.channels import EMG_FS, N_CHANNELS, N_CLASSES
from myoreach.signal.config import PreprocessConfig
from myoreach.signal.windows import DEFAULT_WINDOW_LENGTH
from myoreach.tasks import DEFAULT_WORKSPACE, REGIONS, Workspace
from myoreach_models.classifier import IntentClassifier
from myoreach_models.datasets.window_set import windows_of_trial

#: Raw EMG kept for each decision [samples] (1 s: the filters settle before the window).
BUFFER_SAMPLES = 2000


class EmgIntentDecoder:
    """Classifies streaming EMG with one classifier per workspace region.

    Args:
        models: fitted classifier per region name (at least one).
        workspace: maps the cursor position to a region.
    """

    def __init__(
        self, models: Mapping[str, IntentClassifier], workspace: Workspace = DEFAULT_WORKSPACE
    ) -> None:
        if not models:
            raise ValueError("need at least one trained region model")
        self.models = dict(models)
        self.workspace = workspace
        self._cfg = PreprocessConfig(fs=EMG_FS)
        self._buffer = np.zeros((0, N_CHANNELS))

    def push(self, chunk: NDArray[np.floating]) -> None:
        """Append raw EMG (n_samples, 11) [V]; only the last second is kept."""
        c = np.asarray(chunk, dtype=np.float64)
        if c.ndim != 2 or c.shape[1] != N_CHANNELS:
            raise ValueError(f"EMG chunk must have shape (n, {N_CHANNELS}), got {c.shape}")
        self._buffer = np.vstack([self._buffer, c])[-BUFFER_SAMPLES:]

    def region_for(self, xy: NDArray[np.float64]) -> str:
        """The trained region used at cursor ``xy`` (2,) [m]: its own, else the nearest."""
        own = self.workspace.region_of(xy)
        if own in self.models:
            return own
        i = REGIONS.index(own)
        return min(self.models, key=lambda r: abs(REGIONS.index(r) - i))

    def decode(self, xy: NDArray[np.float64]) -> NDArray[np.float64] | None:
        """Class probabilities (9,) of the latest window at cursor ``xy``, or None before
        one window of EMG has arrived."""
        if self._buffer.shape[0] < DEFAULT_WINDOW_LENGTH:
            return None
        clf = self.models[self.region_for(xy)]
        windows, _ = windows_of_trial(
            self._buffer, self._cfg, DEFAULT_WINDOW_LENGTH, DEFAULT_WINDOW_LENGTH
        )
        proba = clf.predict_proba(windows[-1:])[0]
        assert clf.classes_ is not None
        out = np.zeros(N_CLASSES)
        out[clf.classes_] = proba
        return out
