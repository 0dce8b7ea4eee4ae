"""Model files never run code on load: a pickle is refused before it is opened, a skops file
asking for a type outside the allow-list is refused before that type is built, a damaged
file is a clear error. Tried with files that would leave a mark if anything in them ran."""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np
import pytest
import skops.io as sio

from myoreach_models.artifact_file import classifier_from_bytes, read_artifact, write_artifact
from myoreach_models.classical import ARTIFACT_FORMAT
from myoreach_models.classifier import ClassifierError
from myoreach_models.factory import load_classifier


class LeavesAMark:
    """An object whose rebuilding runs code (as a malicious model file's would)."""

    def __init__(self, mark: str) -> None:
        self.mark = mark

    def __reduce__(self):  # type: ignore[no-untyped-def]
        return (os.system, (f"touch {self.mark}",))

    def __setstate__(self, state: dict) -> None:  # type: ignore[type-arg]
        Path(state["mark"]).touch()


def test_a_pickled_model_is_refused_unopened(tmp_path: Path) -> None:
    mark = tmp_path / "pwned"
    path = tmp_path / "model.pkl"
    path.write_bytes(pickle.dumps({"format": ARTIFACT_FORMAT, "x": LeavesAMark(str(mark))}))
    with pytest.raises(ClassifierError, match=r"pickle file.*Train the model again"):
        load_classifier(path)
    assert not mark.exists()
    with pytest.raises(ClassifierError, match=r"must be \.pt or \.skops"):
        classifier_from_bytes(".pkl", path.read_bytes())  # nor as an ensemble's member
    assert not mark.exists()


def test_a_skops_file_with_a_foreign_type_is_refused_before_it_is_built(tmp_path: Path) -> None:
    mark = tmp_path / "pwned"
    path = tmp_path / "model.skops"
    sio.dump({"format": ARTIFACT_FORMAT, "x": LeavesAMark(str(mark))}, path)
    with pytest.raises(ClassifierError, match=r"refused.*LeavesAMark.*never allowed to run"):
        load_classifier(path)
    assert not mark.exists()


def test_damaged_and_foreign_files_are_clear_errors(tmp_path: Path) -> None:
    garbage = tmp_path / "model.skops"
    garbage.write_bytes(b"not a zip file at all")
    with pytest.raises(ClassifierError, match="cannot read"):
        load_classifier(garbage)
    other = tmp_path / "other.skops"
    write_artifact(other, {"format": "someone-else/3", "w": np.ones(3)})
    with pytest.raises(ClassifierError, match="not a myoreach-classical/1 artifact"):
        read_artifact(other, ARTIFACT_FORMAT, "classical")
    with pytest.raises(ClassifierError, match="unknown artifact suffix"):
        (tmp_path / "model.joblib").write_bytes(b"x")
        load_classifier(tmp_path / "model.joblib")
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "model.joblib",
        "model.skops",
        "other.skops",
    ]  # no temp file left
