"""Classical baselines (scikit-learn) on the feature registry of :mod:`myoreach.signal`.

Models: ``lda`` (LinearDiscriminantAnalysis, LibEMG's default), ``svm`` (RBF SVC,
probabilities calibrated by cross-validation), ``knn`` (5 neighbours), ``rf`` (random
forest, 200 trees). Feature sets come from :data:`myoreach.signal.FEATURE_SETS` (``HTD``,
``TD7``, ``LS4``, ``LS9``).

``amplitude`` transforms the amplitude-like features (those with a unit of volts):

- ``"raw"``: unchanged (LibEMG's pipeline).
- ``"log"``: natural log (a change of force becomes a shift, not a scale).
- ``"pattern"``: log of each channel's share of the across-channel total of that feature,
  plus the log of the total: the muscle pattern separate from the overall effort.

``gain_augment`` > 1 adds ``augment_copies`` copies of the active-class training windows,
rescaled by random gains in ``[1/gain_augment, gain_augment]``
(:mod:`myoreach_models.augment`); name suffix ``-aug``.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any, Final, Literal

import numpy as np
import numpy.typing as npt
from sklearn.base import ClassifierMixin
from sklearn.calibration import CalibratedClassifierCV
from sklearn.discriminant_analysis import LinearDiscriminantAnalysis
from sklearn.ensemble import RandomForestClassifier
from sklearn.neighbors import KNeighborsClassifier
from sklearn.pipeline import Pipeline, make_pipeline
from sklearn.preprocessing import StandardScaler
from sklearn.svm import SVC

from myoreach.signal import FEATURES, extract_features, resolve_features
from myoreach_models.artifact_file import read_artifact, write_artifact
from myoreach_models.augment import augment_amplitude
from myoreach_models.classifier import ClassifierError, FitReport, IntentClassifier, Windows
from myoreach_models.stream_spec import StreamSpec

ARTIFACT_FORMAT: Final[str] = "myoreach-classical/1"
MODELS: Final[tuple[str, ...]] = ("lda", "svm", "knn", "rf")
AMPLITUDE_MODES: Final[tuple[str, ...]] = ("raw", "log", "pattern")
Amplitude = Literal["raw", "log", "pattern"]
_EPS = 1e-12
_LOG10_FLOOR = float(np.log10(_EPS))


def _estimator(model: str, seed: int) -> ClassifierMixin:
    if model == "lda":
        return LinearDiscriminantAnalysis()
    if model == "svm":
        svc = SVC(C=10.0, gamma="scale", random_state=seed)
        return CalibratedClassifierCV(svc, ensemble=False)
    if model == "knn":
        return KNeighborsClassifier(n_neighbors=5)
    if model == "rf":
        return RandomForestClassifier(n_estimators=200, random_state=seed, n_jobs=1)
    raise ClassifierError(f"unknown classical model {model!r}; choose from {', '.join(MODELS)}")


class FeatureClassifier(IntentClassifier):
    """Feature extraction → standardisation → a scikit-learn classifier."""

    def __init__(
        self,
        model: str = "lda",
        features: str = "HTD",
        amplitude: Amplitude = "raw",
        seed: int = 0,
        gain_augment: float = 1.0,
        augment_copies: int = 2,
        rest_class: int | None = 0,
    ) -> None:
        super().__init__()
        _estimator(model, seed)  # validates the name
        try:
            self.feature_list = resolve_features(features)
        except ValueError as exc:
            raise ClassifierError(str(exc)) from None
        if amplitude not in AMPLITUDE_MODES:
            raise ClassifierError(
                f"unknown amplitude mode {amplitude!r}; choose from {', '.join(AMPLITUDE_MODES)}"
            )
        if gain_augment < 1.0 or augment_copies < 0:
            raise ClassifierError(
                f"need gain_augment >= 1 and augment_copies >= 0, got {gain_augment}, "
                f"{augment_copies}"
            )
        self.gain_augment = float(gain_augment)
        self.augment_copies = int(augment_copies)
        self.rest_class = rest_class
        self.model = model
        self.features = features
        self.amplitude: Amplitude = amplitude
        self.seed = seed
        suffix = "" if amplitude == "raw" else f"-{amplitude}"
        suffix += "-aug" if gain_augment > 1.0 else ""
        self.architecture = f"{model}-{features.lower()}{suffix}"
        self.pipeline: Pipeline | None = None

    def transform(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Feature matrix ``(n_windows, n_features)`` of windows ``(n, n_channels, length)``.

        Always finite: a logarithmic feature of a flat channel (MFL, ``log10`` of a zero
        waveform length: ``-inf`` as in LibEMG) is floored at ``log10`` of the amplitude floor,
        so a silent or disconnected channel gives a decision, not an error.
        """
        w = np.asarray(windows)
        n_ch = w.shape[1]
        x = extract_features(w, self.feature_list)
        for k, name in enumerate(self.feature_list):
            if FEATURES[name].unit.startswith("log"):
                x[:, k * n_ch : (k + 1) * n_ch] = np.maximum(
                    x[:, k * n_ch : (k + 1) * n_ch], _LOG10_FLOOR
                )
        if self.amplitude == "raw":
            return x
        blocks = []
        for k, name in enumerate(self.feature_list):
            block = x[:, k * n_ch : (k + 1) * n_ch]
            if FEATURES[name].unit in ("V", "V^2", "V^0.5"):
                block = np.log(np.abs(block) + _EPS)
                if self.amplitude == "pattern":
                    total = np.log(np.sum(np.exp(block), axis=1, keepdims=True))
                    block = np.concatenate([block - total, total], axis=1)
            blocks.append(block)
        return np.concatenate(blocks, axis=1)

    def fit(
        self,
        windows: Windows,
        labels: npt.NDArray[np.integer[Any]],
        validation: tuple[Windows, npt.NDArray[np.integer[Any]]] | None = None,
        *,
        progress: bool = False,
    ) -> FitReport:
        """Fit on ``windows`` ``(n_windows, n_channels, length)`` and ``labels`` ``(n,)``."""
        t0 = time.perf_counter()
        w, y = self._check_fit_input(windows, labels)
        self.input_shape = (int(w.shape[1]), int(w.shape[2]))
        pipe = make_pipeline(StandardScaler(), _estimator(self.model, self.seed))
        if self.gain_augment > 1.0 and self.augment_copies > 0:
            rng = np.random.default_rng(self.seed)
            wa, ya = augment_amplitude(
                w, y, self.gain_augment, self.augment_copies, rng, self.rest_class
            )
            pipe.fit(self.transform(wa), ya)
        else:
            pipe.fit(self.transform(w), y)
        self.pipeline = pipe
        self.classes_ = np.asarray(pipe.classes_, dtype=np.int64)
        report = FitReport(train_accuracy=self.score(w, y))
        if validation is not None:
            report.validation_accuracy = self.score(*validation)
        report.seconds = time.perf_counter() - t0
        return report

    def predict_proba(self, windows: Windows) -> npt.NDArray[np.float64]:
        """Class probabilities ``(n_windows, n_classes)``."""
        w = self._check_predict_input(windows)
        assert self.pipeline is not None
        return np.asarray(self.pipeline.predict_proba(self.transform(w)), dtype=np.float64)

    def adapted(
        self, windows: Windows, labels: npt.NDArray[np.integer[Any]], weight: float = 0.5
    ) -> FeatureClassifier:
        """A copy of this LDA model whose class means moved towards those of ``windows``: a
        new day's short calibration, with the within-class covariance learnt over many days
        kept (covariate-shift adaptation of an LDA; cf. Vidovic et al., IEEE TNSRE 24(9),
        2016). Each class of ``labels`` gets ``(1 - weight) μ_train + weight
        μ_calibration`` in the standardised feature space; classes absent from ``labels``
        keep their means. The copy's posteriors follow from the new means, the original
        within-class scalings and priors (scikit-learn's SVD solver).

        Args:
            windows: calibration windows ``(n, n_channels, length)`` of the model's shape.
            labels: ``(n,)`` their classes.
            weight: in [0, 1]; 0 returns the model unchanged, 1 takes the calibration means.

        Raises:
            ClassifierError: not a fitted LDA, a weight outside [0, 1], or a label the model
                does not know.
        """
        import copy

        if self.model != "lda" or self.pipeline is None:
            raise ClassifierError("adaptation of the class means needs a fitted LDA model")
        if not 0.0 <= weight <= 1.0:
            raise ClassifierError(f"the adaptation weight must be in [0, 1], got {weight}")
        w = self._check_predict_input(windows)
        y = np.asarray(labels)
        if y.shape != (len(w),):
            raise ClassifierError(f"{len(w)} windows but labels of shape {y.shape}")
        assert self.classes_ is not None
        unknown = sorted(set(y.tolist()) - set(self.classes_.tolist()))
        if unknown:
            raise ClassifierError(f"calibration labels {unknown} are not classes of the model")
        out = copy.deepcopy(self)
        assert out.pipeline is not None
        lda: LinearDiscriminantAnalysis = out.pipeline.steps[-1][1]
        features = out.pipeline[:-1].transform(self.transform(w))
        means = np.array(lda.means_, dtype=np.float64)
        for k, cls in enumerate(lda.classes_):
            sel = y == cls
            if sel.any():
                means[k] = (1.0 - weight) * means[k] + weight * features[sel].mean(axis=0)
        # scikit-learn's _solve_svd, with the new means
        coef = (means - lda.xbar_) @ lda.scalings_
        intercept = -0.5 * np.sum(coef**2, axis=1) + np.log(lda.priors_)
        lda.coef_ = coef @ lda.scalings_.T
        lda.intercept_ = intercept - lda.xbar_ @ lda.coef_.T
        lda.means_ = means
        return out

    def hyperparameters(self) -> dict[str, Any]:
        """Model, feature set and amplitude transform."""
        return {
            "model": self.model,
            "features": self.features,
            "amplitude": self.amplitude,
            "seed": self.seed,
            "gain_augment": self.gain_augment,
            "augment_copies": self.augment_copies,
            "rest_class": self.rest_class,
        }

    def save(self, path: Path) -> None:
        """Pickle the fitted model (artifacts are trusted local files, written by us)."""
        if self.pipeline is None:
            raise ClassifierError(f"{self.architecture} model is not fitted")
        blob = {
            "format": ARTIFACT_FORMAT,
            "params": self.hyperparameters(),
            "pipeline": self.pipeline,
            "classes": self.classes_,
            "input_shape": self.input_shape,
            "spec": self.spec.to_dict() if self.spec else None,
        }
        write_artifact(path, blob)

    @classmethod
    def load(cls, path: Path) -> FeatureClassifier:
        """Read a model written by :meth:`save`."""
        blob = read_artifact(path, ARTIFACT_FORMAT, "classical")
        model = cls(**blob["params"])
        model.pipeline = blob["pipeline"]
        model.classes_ = np.asarray(blob["classes"], dtype=np.int64)
        model.input_shape = (int(blob["input_shape"][0]), int(blob["input_shape"][1]))
        model.spec = StreamSpec.from_dict(blob["spec"]) if blob["spec"] else None
        return model
