"""Registry on a real SQLite file: register, activate, load with stream checks, L/M/R pick."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.storage import Patient, make_engine, make_session_factory, upgrade_database
from myoreach_models.datasets.window_set import WindowSet
from myoreach_models.evaluation import spec_of
from myoreach_models.factory import make_classifier
from myoreach_models.registry import ModelRegistry, RegionModels, RegistryError, hash_files
from myoreach_models.stream_spec import StreamMismatchError

from .synthetic_data import make_windows

NAMES = ("m0", "m1", "m2", "m3")
PRE = {"fs": 1000.0, "notch_hz": 50.0, "signal": "filtered"}


@pytest.fixture
def registry(tmp_path):
    url = f"sqlite:///{tmp_path / 'db.sqlite'}"
    upgrade_database(url)
    engine = make_engine(url)
    with make_session_factory(engine).begin() as s:
        s.add(Patient(code="P1"))
    yield ModelRegistry(engine, tmp_path / "artifacts")
    engine.dispose()


def fitted(arch="lda-htd", seed=0):
    w, y = make_windows(n_per_class=40, seed=seed)
    clf = make_classifier(arch)
    clf.fit(w, y)
    data = WindowSet(w, y, {}, 1000.0, NAMES, 16, PRE)
    clf.spec = spec_of(data, clf.classes_)
    return clf, w


def test_register_and_load_gives_identical_outputs(registry):
    clf, w = fitted()
    mid = registry.register(clf, patient_id=1, region="M", accuracies={"validation": 0.9})
    got = registry.load(
        mid, channel_names=NAMES, fs=1000.0, window=64, increment=16, preprocessing=PRE
    )
    np.testing.assert_array_equal(got.classifier.predict_proba(w), clf.predict_proba(w))
    row = registry.rows(patient_id=1)[0]
    assert row.architecture == "lda-htd" and row.active and row.region == "M"
    assert row.channel_names == list(NAMES) and row.classes == [0, 1, 2, 3]
    assert row.accuracies == {"validation": 0.9} and row.created_at is not None


def test_mismatched_stream_is_refused(registry):
    clf, _ = fitted()
    mid = registry.register(clf, patient_id=1)
    with pytest.raises(StreamMismatchError, match="channels"):
        registry.load(mid, channel_names=NAMES[:3])
    with pytest.raises(StreamMismatchError, match="sampling rate"):
        registry.load(mid, fs=2000.0)
    with pytest.raises(StreamMismatchError, match="preprocessing"):
        registry.load(mid, preprocessing={**PRE, "notch_hz": 60.0})
    with pytest.raises(RegistryError, match="no classifier model"):
        registry.load(999)


def test_activation_and_region_pick(registry):
    clf_all, _ = fitted(seed=0)
    clf_l, _ = fitted(seed=5)
    first = registry.register(clf_all, patient_id=1)
    second = registry.register(clf_all, patient_id=1)
    left = registry.register(clf_l, patient_id=1, region="L")
    active = [r.id for r in registry.rows(1) if r.active]
    assert sorted(active) == [second, left] and first not in active
    models = RegionModels(registry, 1, fs=1000.0)
    assert models.for_cursor((-0.25, -0.525)).id == left
    assert models.for_cursor((0.0, -0.525)).id == second
    assert models.for_cursor((0.25, -0.5)).id == second
    with pytest.raises(RegistryError, match="no active model"):
        registry.load_active(None, "M")


def test_missing_artifact_is_a_clear_error(registry):
    clf, _ = fitted()
    mid = registry.register(clf)
    for p in registry.artifact_dir.iterdir():
        p.unlink()
    with pytest.raises(RegistryError, match="no such model artifact"):
        registry.load(mid)


def test_hash_files_changes_with_content(tmp_path):
    a, b = tmp_path / "a.npz", tmp_path / "b.npz"
    a.write_bytes(b"1")
    b.write_bytes(b"2")
    h = hash_files([b, a])
    assert h == hash_files([a, b]) and len(h) == 64
    b.write_bytes(b"3")
    assert hash_files([a, b]) != h
