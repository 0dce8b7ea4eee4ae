"""The pickled artifact files of the scikit-learn models and the ensembles.

Each is one pickled dict with a ``format`` field naming what it holds (e.g.
``myoreach-classical-v1``); a file of another format is refused with a clear error.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Any

from myoreach_models.classifier import ClassifierError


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
