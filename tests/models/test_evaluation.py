"""The paper's leave-one-date-group-out evaluation on small protocol recordings."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.synthetic import (
    PAPER_SETTLE_S,
    load_recordings,
    recordings_windows,
    training_settle,
)
from myoreach_models.evaluation import evaluate_synthetic, maker
from myoreach_models.neural import NeuralClassifier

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


def test_settle_drops_the_transition_after_each_cue(tmp_path):
    write_protocol_recordings(tmp_path, n_groups=1)
    recs = load_recordings(tmp_path)
    data = recordings_windows(recs, window=100, increment=100, settle=0.3)
    # 1 s phases at 1000 Hz: windows start at 0.0, 0.1, ... 0.9 s; 0.3 s and later are kept
    assert len(data) == 2 * 7 * 7
    assert np.allclose(np.unique(data.groups["since_cue"]), np.arange(3, 10) / 10)
    everything = recordings_windows(recs, window=100, increment=100)
    assert everything.groups["since_cue"].min() == 0.0
    with pytest.raises(DatasetError, match="settle"):
        recordings_windows(recs, settle=-0.1)


def test_training_settle_is_the_paper_transition_capped_by_the_shortest_phase(tmp_path):
    for sub in ("short", "long"):
        (tmp_path / sub).mkdir()
    write_protocol_recordings(tmp_path / "short", n_groups=1)  # 1 s phases
    assert training_settle(load_recordings(tmp_path / "short")) == pytest.approx(0.25)
    write_protocol_recordings(tmp_path / "long", n_groups=1, phase_s=5.0)
    long = load_recordings(tmp_path / "long")
    assert training_settle(long) == PAPER_SETTLE_S
    assert training_settle(long, fraction=0.1) == pytest.approx(0.5)
    one_cue = [dataclasses.replace(long[0], label=np.zeros_like(long[0].label))]
    assert training_settle(one_cue) == 0.0
    with pytest.raises(DatasetError, match="fraction"):
        training_settle(long, fraction=1.0)


def test_settle_removes_the_labels_the_reaction_time_makes_wrong(tmp_path):
    # the signal follows each cue 0.8 s late: with the cue label the first windows of every
    # phase carry the previous class
    write_protocol_recordings(tmp_path, n_groups=3, phase_s=3.0, delay_s=0.8)
    raw = evaluate_synthetic(tmp_path, maker("lda-htd"), settle=0.0)
    settled = evaluate_synthetic(tmp_path, maker("lda-htd"))
    assert settled["settle_s"] == 1.0 and raw["settle_s"] == 0.0
    # 450-sample windows at 1000 Hz: the lag spoils the first two windows of each phase
    assert raw["mean_accuracy"] < 0.9
    assert settled["mean_accuracy"] > 0.97
    assert sum(map(sum, settled["confusion_matrix"])) < sum(map(sum, raw["confusion_matrix"]))
    # the windows that start in the lag are the wrong ones; from 1 s on nearly all are right
    assert raw["per_since_cue"]["0.00"] < 0.5
    assert min(v for k, v in raw["per_since_cue"].items() if float(k) >= 1.0) > 0.9
    assert min(float(k) for k in settled["per_since_cue"]) == 1.0


def test_paper_protocol_on_small_recordings(tmp_path):
    write_protocol_recordings(tmp_path, n_groups=3, phase_s=3.0)
    res = evaluate_synthetic(tmp_path, maker("lda-htd"), increment=450)
    assert set(res["per_group"]) == {"1", "2", "3"}
    assert res["mean_accuracy"] > 0.8 and res["mean_validation_accuracy"] > 0.8
    assert len(res["confusion_matrix"]) == 4
    assert set(res["per_group_epochs"].values()) == {None}  # classical: no epochs
    assert set(res["per_force_level"]) == {"10"} and set(res["per_class"]) == {"0", "1", "2", "3"}
    with pytest.raises(DatasetError, match="no windows"):
        evaluate_synthetic(tmp_path, maker("lda-htd"), settle=3.0)
    res_l = evaluate_synthetic(tmp_path, maker("lda-htd"), region="L", increment=450)
    assert res_l["region"] == "L"
    with pytest.raises(DatasetError, match="region"):
        evaluate_synthetic(tmp_path, maker("lda-htd"), region="R")
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"no \.npz"):
        evaluate_synthetic(tmp_path / "empty", maker("lda-htd"))


def test_maker_passes_epochs_and_patience_to_networks():
    clf = maker("cnn", epochs=3, patience=1, threads=1)()
    assert isinstance(clf, NeuralClassifier)
    assert (clf.options.epochs, clf.options.patience, clf.options.threads) == (3, 1, 1)
    default = maker("cnn")()
    assert isinstance(default, NeuralClassifier) and default.options.patience == 8
