"""The loader reads the real ContractionIntensity data; LDA + HTD lands near LibEMG's figure."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach_models.classical import FeatureClassifier
from myoreach_models.datasets.contraction_intensity import (
    DatasetError,
    available_subjects,
    load_subject,
    protocol_split,
    subject_path,
    subject_windows,
)


def test_loader_reads_s1(contraction_intensity_dir):
    s = load_subject(subject_path(contraction_intensity_dir, 1))
    assert s.subject == 1 and s.fs == 1000.0 and s.n_channels == 8
    assert len(s.trials) == 322
    assert {t.label for t in s.trials} == set(range(7))
    assert {t.level for t in s.trials} >= {"20P", "50P", "80P", "Ramp", "MVC", "Hard"}
    first = s.trials[0]
    assert first.file == "S1_20P_C1_R1.csv" and first.label == 0 and first.rep == 1
    assert first.emg.shape == (3008, 8) and first.emg.dtype == np.float32
    assert available_subjects(contraction_intensity_dir)[:3] == [1, 2, 3]


@pytest.fixture(scope="module")
def s1_windows(contraction_intensity_dir):
    return subject_windows(load_subject(subject_path(contraction_intensity_dir, 1)))


def test_protocol_splits(s1_windows):
    d = s1_windows
    assert d.windows.shape[1:] == (8, 200)
    train, test = protocol_split(d, "within")
    assert set(train.groups["rep"]) == {1, 2} and set(test.groups["rep"]) == {3, 4}
    assert "MVC" not in set(train.groups["level"]) | set(test.groups["level"])
    train, test = protocol_split(d, "level50")
    assert set(train.groups["level"]) == {"50P"}
    assert not {"50P", "MVC"} & set(test.groups["level"])
    with pytest.raises(DatasetError, match="unknown protocol"):
        protocol_split(d, "cross")


def test_lda_htd_within_s1_near_libemg(s1_windows):
    train, test = protocol_split(s1_windows, "within")
    clf = FeatureClassifier("lda", "HTD")
    clf.fit(train.windows, train.labels)
    # LibEMG 2.0.3 reference (README): 0.933
    assert clf.score(test.windows, test.labels) == pytest.approx(0.933, abs=0.02)


def test_missing_file_is_a_clear_error(tmp_path):
    with pytest.raises(DatasetError, match="no such data file"):
        load_subject(tmp_path / "S9.npz")
    bad = tmp_path / "S4.npz"
    np.savez(bad, emg=np.zeros((10, 8), np.float32))
    with pytest.raises(DatasetError, match="missing field"):
        load_subject(bad)
