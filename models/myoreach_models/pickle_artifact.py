"""The pickled artifact files of the scikit-learn models and the ensembles.

Each is one pickled dict with a ``format`` field naming what it holds (e.g.
``myoreach-classical-v1``); a file of another format is refused with a clear error.
"""

from __future__ import annotations

import pickle
import tempfile
from pathlib import Path
from typing import Any

from myoreach_models.classifier import ClassifierError, IntentClassifier


def write_artifact(path: Path, blob: dict[str, Any]) -> None:
    """Write ``blob`` (with its ``format`` field) to ``path``."""
    Path(path).write_bytes(pickle.dumps(blob, protocol=pickle.HIGHEST_PROTOCOL))


def read_artifact(path: Path, fmt: str, what: str) -> dict[str, Any]:
    """The dict of a ``fmt`` artifact at ``path``; ``what`` names it in errors.

    Raises:
        ClassifierError: unreadable file, or not a ``fmt`` artifact.
    """
    try:
        blob = pickle.loads(Path(path).read_bytes())
    except (OSError, pickle.UnpicklingError, EOFError) as exc:
        raise ClassifierError(f"cannot read {what} artifact {path}: {exc}") from exc
    if not isinstance(blob, dict) or blob.get("format") != fmt:
        raise ClassifierError(f"{path} is not a {fmt} artifact")
    return blob


def classifier_bytes(clf: IntentClassifier) -> tuple[str, bytes]:
    """A fitted classifier's own artifact as ``(file suffix, bytes)``, to nest it in another
    artifact (ensemble members, the inner model of a sub-class model)."""
    from myoreach_models.factory import artifact_suffix

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"model{artifact_suffix(clf)}"
        clf.save(p)
        return p.suffix, p.read_bytes()


def classifier_from_bytes(suffix: str, data: bytes) -> IntentClassifier:
    """The classifier of a :func:`classifier_bytes` pair."""
    from myoreach_models.factory import load_classifier

    with tempfile.TemporaryDirectory() as tmp:
        p = Path(tmp) / f"model{suffix}"
        p.write_bytes(data)
        return load_classifier(p)
