"""The paper's leave-one-date-group-out evaluation on small protocol recordings."""

from __future__ import annotations

import pytest

from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.synthetic import load_recordings, recordings_windows
from myoreach_models.evaluation import evaluate_synthetic, maker

from .synthetic_data import write_protocol_recordings


def test_windows_drop_cue_changes(tmp_path):
    write_protocol_recordings(tmp_path, n_groups=1)
    recs = load_recordings(tmp_path)
    data = recordings_windows(recs, window=100, increment=100)
    # each 1000-sample phase holds exactly 10 pure windows of 100 samples
    assert len(data) == 2 * 7 * 10
    mixed = recordings_windows(recs, window=100, increment=50, pure_only=False)
    pure = recordings_windows(recs, window=100, increment=50)
    assert len(mixed) > len(pure)


def test_paper_protocol_on_small_recordings(tmp_path):
    write_protocol_recordings(tmp_path, n_groups=3)
    res = evaluate_synthetic(tmp_path, maker("lda-htd"), increment=450)
    assert set(res["per_group"]) == {"1", "2", "3"}
    assert res["mean_accuracy"] > 0.8 and res["mean_validation_accuracy"] > 0.8
    assert len(res["confusion_matrix"]) == 4
    res_l = evaluate_synthetic(tmp_path, maker("lda-htd"), region="L", increment=450)
    assert res_l["region"] == "L"
    with pytest.raises(DatasetError, match="region"):
        evaluate_synthetic(tmp_path, maker("lda-htd"), region="R")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"no \.npz"):
        evaluate_synthetic(tmp_path / "empty", maker("lda-htd"))
