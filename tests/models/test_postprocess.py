"""Post-processing and online metrics on hand-made sequences (values computed by hand)."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach_models.online_metrics import online_metrics
from myoreach_models.postprocess import (
    REJECTED,
    PostProcessError,
    PostProcessor,
    majority_vote,
    reject_low_confidence,
    rejected_to_rest,
)


def test_rejection_marks_low_confidence():
    proba = np.array([[0.1, 0.8, 0.1], [0.4, 0.35, 0.25], [0.2, 0.2, 0.6]])
    d = reject_low_confidence(proba, [0, 3, 5], threshold=0.5)
    assert d.tolist() == [3, REJECTED, 5]
    assert rejected_to_rest(d, rest=0).tolist() == [3, 0, 5]
    assert reject_low_confidence(proba, [0, 3, 5], 0.0).tolist() == [3, 0, 5]


def test_majority_vote_by_hand():
    d = np.array([1, 1, 2, 1, 2, 2, 3, 2])
    # k=3 windows: [1] [1,1] [1,1,2] [1,2,1] [2,1,2] [1,2,2] [2,2,3] [2,3,2]
    assert majority_vote(d, 3).tolist() == [1, 1, 1, 1, 2, 2, 2, 2]
    # ties go to the most recent tied label: [1,2] -> 2, [2,1] -> 1
    assert majority_vote(np.array([1, 2, 1]), 2).tolist() == [1, 2, 1]
    assert majority_vote(d, 1).tolist() == d.tolist()
    with pytest.raises(PostProcessError):
        majority_vote(d, 0)


def test_streaming_equals_batch():
    rng = np.random.default_rng(3)
    proba = rng.dirichlet(np.ones(4), size=200)
    classes = [0, 1, 2, 3]
    batch = majority_vote(rejected_to_rest(reject_low_confidence(proba, classes, 0.45)), 5)
    pp = PostProcessor(classes, threshold=0.45, k=5)
    stream = [pp.update(p) for p in proba]
    assert stream == batch.tolist()
    with pytest.raises(PostProcessError):
        PostProcessor(classes, threshold=1.5)


def test_online_metrics_by_hand():
    y_true = np.array([0, 0, 1, 1, 1, 2, 2, 2, 0, 0])
    dec = np.array([0, 1, 1, REJECTED, 1, 2, 1, 2, 0, REJECTED])
    m = online_metrics(y_true, dec, rest=0)
    # accepted: t=[0,0,1,1,2,2,2,0], d=[0,1,1,1,2,1,2,0] -> 6/8 correct
    assert m.classification_accuracy == pytest.approx(6 / 8)
    # active decisions (d != 0): d=[1,1,1,2,1,2] t=[0,1,1,2,2,2] -> 2 wrong of 6
    assert m.active_error == pytest.approx(2 / 6)
    # decision changes on accepted: 0-1,2-1? d: 0,1,1,1,2,1,2,0 -> 5 changes; truth
    # t: 0,0,1,1,2,2,2,0 -> 3 changes; (5 - 3) / 8
    assert m.instability == pytest.approx(2 / 8)
    assert m.rejection_rate == pytest.approx(2 / 10)
    perfect = online_metrics(y_true, y_true)
    assert perfect.to_dict() == {
        "classification_accuracy": 1.0,
        "active_error": 0.0,
        "instability": 0.0,
        "rejection_rate": 0.0,
    }
    with pytest.raises(PostProcessError):
        online_metrics(y_true, dec[:-1])
