"""Architecture names → classifiers, and loading any saved classifier from its file.

Names:

- ``mlcnn``, ``cnn``: the paper's networks (Fig. 19) on per-channel standardised windows.
- ``mlcnn-robust``, ``cnn-robust``: the same networks with per-window RMS scaling, a log-RMS
  channel and ×[1/3, 3] amplitude augmentation (for changing force levels).
- ``mlcnn-xsession``, ``cnn-xsession``: the robust networks plus electrode-gain augmentation
  (an independent log-normal gain per channel, σ = 0.2: sensors re-placed on another day).
- ``{model}-{features}[-{amplitude}][-aug]``: classical baselines, e.g. ``lda-htd``
  (LibEMG's pipeline), ``svm-td7-log``, ``lda-ls9-log-aug`` (amplitude augmentation); see
  :mod:`myoreach_models.classical`.
- ``A+B[+...]``: an ensemble averaging the probabilities of its members, e.g.
  ``lda-ls9-log-aug+mlcnn-robust`` (:mod:`myoreach_models.ensemble`). A member named twice
  (``lda-ls9-log-aug+mlcnn-xsession+mlcnn-xsession``) is trained twice with different seeds
  (:data:`REPEAT_SEED_STRIDE`): a seed ensemble.
- ``<any of the above>@region``: trained on (region, direction) sub-classes, one model for all
  regions (:mod:`myoreach_models.subclasses`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Final, cast

from myoreach.signal import FEATURE_SETS
from myoreach_models.artifact_file import SUFFIX, artifact_format, refuse_pickle
from myoreach_models.classical import AMPLITUDE_MODES, MODELS, Amplitude, FeatureClassifier
from myoreach_models.classifier import ClassifierError, IntentClassifier
from myoreach_models.ensemble import ARTIFACT_FORMAT as ENSEMBLE_FORMAT
from myoreach_models.ensemble import SEPARATOR, EnsembleClassifier
from myoreach_models.hyperparameters import Hyperparameters
from myoreach_models.neural import ARTIFACT_FORMAT, NeuralClassifier, TrainingOptions
from myoreach_models.subclasses import ARTIFACT_FORMAT as SUBCLASS_FORMAT
from myoreach_models.subclasses import MARKER, SubclassClassifier

NETWORK_ARCHS: Final[tuple[str, ...]] = (
    "mlcnn",
    "cnn",
    "mlcnn-robust",
    "cnn-robust",
    "mlcnn-xsession",
    "cnn-xsession",
)
#: Architectures shown in help texts and the results table.
ARCHITECTURES: Final[tuple[str, ...]] = (
    *NETWORK_ARCHS,
    "lda-htd",
    "lda-htd-log",
    "lda-ls9-log-aug",
    "svm-td7-log",
    "knn-htd",
    "rf-td7-log",
)
ROBUST_GAIN: Final[float] = 3.0
#: σ of the per-channel log gain of the ``-xsession`` networks: re-placed electrodes change
#: each channel's gain by about ±20 % from day to day (placement and skin impedance).
ELECTRODE_SIGMA: Final[float] = 0.2
#: Seed offset of each repeat of a member in an ensemble (``lda-htd+mlcnn+mlcnn``: the second
#: ``mlcnn`` trains with seed + 1000), so repeated members are independent trainings.
REPEAT_SEED_STRIDE: Final[int] = 1000
#: Gain range of the ``-aug`` classical models (×[1/2.5, 2.5], two copies).
CLASSICAL_GAIN: Final[float] = 2.5


def make_classifier(
    arch: str,
    hp: Hyperparameters | None = None,
    options: TrainingOptions | None = None,
    seed: int = 0,
) -> IntentClassifier:
    """A fresh, unfitted classifier of architecture ``arch`` (see the module docstring).

    Raises:
        ClassifierError: unknown architecture name.
    """
    name = arch.lower()
    if MARKER in name:
        base, _, group = name.rpartition(MARKER)
        if not base or MARKER in base:
            raise ClassifierError(f"bad architecture {arch!r}: use <arch>{MARKER}region")
        return SubclassClassifier(make_classifier(base, hp, options, seed), group)
    if SEPARATOR in name:
        members: list[IntentClassifier] = []
        parts = name.split(SEPARATOR)
        for i, part in enumerate(parts):
            # the k-th repeat of a member trains with its own seed: a seed ensemble
            offset = REPEAT_SEED_STRIDE * parts[:i].count(part)
            opts_k = replace(options, seed=options.seed + offset) if options else None
            members.append(make_classifier(part, hp, opts_k, seed + offset))
        return EnsembleClassifier(members)
    if name in NETWORK_ARCHS:
        base, _, variant = name.partition("-")
        opts = options or TrainingOptions(seed=seed)
        if variant in ("robust", "xsession"):
            opts = replace(opts, window_norm=True, gain_augment=max(opts.gain_augment, ROBUST_GAIN))
        if variant == "xsession":
            opts = replace(opts, channel_gain_sigma=max(opts.channel_gain_sigma, ELECTRODE_SIGMA))
        clf: IntentClassifier = NeuralClassifier(base, hp, opts)
        clf.architecture = name
        return clf
    parts = name.split("-")
    aug = parts[-1] == "aug"
    if aug:
        parts = parts[:-1]
    if 2 <= len(parts) <= 3 and parts[0] in MODELS:
        sets = {s.lower(): s for s in FEATURE_SETS}
        amplitude = parts[2] if len(parts) == 3 else "raw"
        if parts[1] in sets and amplitude in AMPLITUDE_MODES:
            return FeatureClassifier(
                parts[0],
                sets[parts[1]],
                cast(Amplitude, amplitude),
                seed,
                gain_augment=CLASSICAL_GAIN if aug else 1.0,
            )
    raise ClassifierError(
        f"unknown architecture {arch!r}; networks: {', '.join(NETWORK_ARCHS)}; classical: "
        f"{{{','.join(MODELS)}}}-{{{','.join(s.lower() for s in FEATURE_SETS)}}}"
        f"[-{{{','.join(AMPLITUDE_MODES[1:])}}}][-aug]"
    )


def is_network(arch: str) -> bool:
    """Whether ``arch`` names a torch network."""
    return arch.lower() in NETWORK_ARCHS


def is_lda(arch: str) -> bool:
    """Whether ``arch`` names one LDA on features (not an ensemble, not ``@region``): what
    :meth:`~myoreach_models.classical.FeatureClassifier.adapted` can adapt."""
    name = arch.lower()
    return name.startswith("lda-") and SEPARATOR not in name and MARKER not in name


def is_tunable(arch: str) -> bool:
    """Whether ``tune`` can tune ``arch``: a network, alone or as ``<network>@region``."""
    base, marker, group = arch.lower().partition(MARKER)
    return is_network(base) and (not marker or bool(group))


def uses_network(arch: str) -> bool:
    """Whether ``arch`` is a network or an ensemble with a network member (also as
    ``...@region``)."""
    base = arch.lower().partition(MARKER)[0]
    return any(is_network(part) for part in base.split(SEPARATOR))


def artifact_suffix(clf: IntentClassifier) -> str:
    """File suffix of the classifier's artifact: ``.pt`` (torch) or ``.skops``
    (scikit-learn, ensembles, sub-class models)."""
    return ".pt" if isinstance(clf, NeuralClassifier) else SUFFIX


def load_classifier(path: Path) -> IntentClassifier:
    """Load any artifact written by a classifier's ``save`` (dispatch on the suffix and, for
    ``.skops``, on its ``format``). Nothing in the file is ever run (see
    :mod:`myoreach_models.artifact_file`).

    Raises:
        ClassifierError: missing or unreadable file, a pickle, a type that is not allowed,
            or not a MyoReach artifact.
    """
    path = Path(path)
    if not path.is_file():
        raise ClassifierError(f"no such model artifact: {path}")
    if path.suffix == ".pt":
        clf: IntentClassifier = NeuralClassifier.load(path)
        return clf
    if path.suffix == SUFFIX:
        fmt = artifact_format(path)
        if fmt == ENSEMBLE_FORMAT:
            return EnsembleClassifier.load(path)
        if fmt == SUBCLASS_FORMAT:
            return SubclassClassifier.load(path)
        return FeatureClassifier.load(path)
    if path.suffix == ".pkl":
        raise refuse_pickle(path)
    raise ClassifierError(
        f"{path}: unknown artifact suffix (expected .pt for {ARTIFACT_FORMAT} or {SUFFIX})"
    )
