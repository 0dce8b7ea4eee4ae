"""The artifact files of the scikit-learn models, the ensembles and the sub-class models.

Each is one skops file (``.skops``: a zip of JSON and plain arrays, no pickle) holding a dict
with a ``format`` field naming what it holds (e.g. ``myoreach-classical/1``). Loading never
runs code from the file: skops rebuilds only the types it knows as plain data plus those in
:data:`TRUSTED_TYPES`; a file asking for any other type (a tampered or foreign file) is
refused with a clear error, as is a file of another format. Networks are ``.pt`` files read
with ``torch.load(weights_only=True)``. Pickled ``.pkl`` files of earlier versions are not
loaded at all (:func:`refuse_pickle`): opening a pickle runs whatever it asks.
"""

from __future__ import annotations

import os
import tempfile
import zipfile
from pathlib import Path
from typing import Any, Final

import skops.io as sio
from skops.io.exceptions import UntrustedTypesFoundException

from myoreach_models.classifier import ClassifierError, IntentClassifier

SUFFIX: Final[str] = ".skops"

#: Types skops does not trust by default that MyoReach's own models hold (a random forest's
#: trees, the SVM's probability calibration): scikit-learn's own classes, rebuilt from their
#: stored attributes. Everything else a file asks for is refused.
TRUSTED_TYPES: Final[tuple[str, ...]] = (
    "sklearn.tree._tree.Tree",
    "sklearn.calibration._CalibratedClassifier",
    "sklearn.calibration._SigmoidCalibration",
)


def write_artifact(path: Path, blob: dict[str, Any]) -> None:
    """Write ``blob`` (with its ``format`` field) to ``path`` as a skops file, atomically
    (a reader never sees half a file)."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    try:
        sio.dump(blob, tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _load(path: Path, what: str) -> Any:
    try:
        return sio.load(Path(path), trusted=list(TRUSTED_TYPES))
    except UntrustedTypesFoundException as exc:
        raise ClassifierError(
            f"{path} refused: it asks for types that are not plain model data ({exc}); "
            "a model file is never allowed to run code"
        ) from exc
    except (OSError, zipfile.BadZipFile, KeyError, ValueError, TypeError) as exc:
        raise ClassifierError(f"cannot read {what} artifact {path}: {exc}") from exc


def read_artifact(path: Path, fmt: str, what: str) -> dict[str, Any]:
    """The dict of a ``fmt`` artifact at ``path``; ``what`` names it in errors.

    Raises:
        ClassifierError: unreadable file, a type that is not allowed, or not a ``fmt``
            artifact.
    """
    blob = _load(path, what)
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ClassifierError(f"{path} is not a {fmt} artifact")
    return blob


def artifact_format(path: Path) -> str | None:
    """The ``format`` field of a skops artifact (``None`` when it has none).

    Raises:
        ClassifierError: unreadable, or a type that is not allowed.
    """
    blob = _load(path, "model")
    fmt = blob.get("format") if isinstance(blob, dict) else None
    return fmt if isinstance(fmt, str) else None


def refuse_pickle(path: Path) -> ClassifierError:
    """The error for a pickled model file of an earlier version."""
    return ClassifierError(
        f"{path} is a pickle file: pickled models are not loaded any more, because opening "
        "one runs whatever code it holds. Train the model again (the calibration wizard or "
        "`myoreach train`); it is saved as a .skops file."
    )


def classifier_bytes(clf: IntentClassifier) -> tuple[str, bytes]:
    """A fitted classifier's own artifact as ``(file suffix, bytes)``, to nest it in another
    artifact (ensemble members, the inner model of a sub-class model)."""
    from myoreach_models.factory import artifact_suffix

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"model{artifact_suffix(clf)}"
        clf.save(p)
        return p.suffix, p.read_bytes()


def classifier_from_bytes(suffix: str, data: bytes) -> IntentClassifier:
    """The classifier of a :func:`classifier_bytes` pair.

    Raises:
        ClassifierError: a suffix other than ``.pt`` or ``.skops``, or an unreadable member.
    """
    from myoreach_models.factory import load_classifier

    if suffix not in (".pt", SUFFIX):
        raise ClassifierError(f"a nested model must be .pt or {SUFFIX}, got {suffix!r}")
    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"model{suffix}"
        p.write_bytes(data)
        return load_classifier(p)
