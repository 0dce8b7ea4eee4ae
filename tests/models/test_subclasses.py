"""Sub-class training (``<arch>@region``): one model for all regions from (region, class)
sub-classes, probabilities summed per class; refusals; round trip; the paper protocol."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach_models.classifier import ClassifierError
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.window_set import WindowSet
from myoreach_models.evaluation import evaluate_synthetic, maker, train_and_test
from myoreach_models.factory import load_classifier, make_classifier, uses_network
from myoreach_models.hyperparameters import Hyperparameters
from myoreach_models.neural import TrainingOptions
from myoreach_models.subclasses import SubclassClassifier

from .synthetic_data import write_protocol_recordings

#: channel amplitudes [V] of (region, class): class 1 is (high, low) in L but (low, high) in
#: R, class 2 is (high, high) in L but (low, low) in R. Each class has the same mean pattern
#: over the two regions, so a linear model of one class per label cannot tell 1 from 2.
PATTERNS = {
    ("L", 0): (1e-6, 1e-6),
    ("R", 0): (1e-6, 1e-6),
    ("L", 1): (4e-4, 1e-4),
    ("R", 1): (1e-4, 4e-4),
    ("L", 2): (4e-4, 4e-4),
    ("R", 2): (1e-4, 1e-4),
}


def xor_windows(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``n`` windows (n, 2, 64) per (region, class) of white noise scaled by PATTERNS."""
    rng = np.random.default_rng(seed)
    ws, ys, gs = [], [], []
    for (region, label), amp in PATTERNS.items():
        ws.append(rng.standard_normal((n, 2, 64)) * np.asarray(amp)[None, :, None])
        ys += [label] * n
        gs += [region] * n
    return np.concatenate(ws).astype(np.float32), np.asarray(ys), np.asarray(gs)


def test_subclasses_separate_what_one_class_per_label_cannot(tmp_path):
    w, y, g = xor_windows(80, seed=0)
    tw, ty, tg = xor_windows(40, seed=1)
    plain = make_classifier("lda-htd")
    plain.fit(w, y)
    sub = make_classifier("lda-htd@region")
    assert isinstance(sub, SubclassClassifier) and sub.architecture == "lda-htd@region"
    report = sub.fit_groups(w, y, g, (tw, ty, tg))
    assert plain.score(tw, ty) < 0.75  # rest is easy, 1 vs 2 is chance
    assert sub.score(tw, ty) > 0.95  # the test windows carry no region
    assert report.train_accuracy is not None and report.train_accuracy > 0.95
    # rest is one sub-class, each active class one per region: 1 + 2 × 2
    assert sub.class_of is not None and sorted(sub.class_of.tolist()) == [0, 1, 1, 2, 2]
    proba = sub.predict_proba(tw)
    assert proba.shape == (len(tw), 3) and sub.classes_ is not None
    assert sub.classes_.tolist() == [0, 1, 2]
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-9)
    path = tmp_path / "sub.skops"
    sub.save(path)
    again = load_classifier(path)
    assert isinstance(again, SubclassClassifier) and again.architecture == "lda-htd@region"
    np.testing.assert_array_equal(again.predict_proba(tw), proba)


def test_subclass_probabilities_are_sums_of_the_inner_columns():
    w, y, g = xor_windows(60, seed=2)
    sub = make_classifier("lda-htd@region")
    assert isinstance(sub, SubclassClassifier)
    sub.fit_groups(w, y, g)
    inner = sub.inner.predict_proba(w[:50])
    assert sub.class_of is not None
    expected = np.stack([inner[:, sub.class_of == c].sum(axis=1) for c in (0, 1, 2)], axis=1)
    np.testing.assert_allclose(sub.predict_proba(w[:50]), expected, rtol=0, atol=1e-12)


def test_a_network_inside_trains_and_round_trips(tmp_path):
    w, y, g = xor_windows(80, seed=3)
    tw, ty, _ = xor_windows(30, seed=4)
    hp = Hyperparameters(num_filters_1=8, num_filters_2=16, dense_units=32, batch_size=32)
    opts = TrainingOptions(epochs=8, patience=0, threads=1, seed=0)
    sub = make_classifier("mlcnn@region", hp, opts)
    assert isinstance(sub, SubclassClassifier) and uses_network("mlcnn-xsession@region")
    sub.fit_groups(w, y, g)
    assert sub.score(tw, ty) > 0.8
    sub.save(tmp_path / "net.skops")
    np.testing.assert_array_equal(
        load_classifier(tmp_path / "net.skops").predict_proba(tw), sub.predict_proba(tw)
    )


def test_refusals_are_clear():
    w, y, g = xor_windows(10, seed=5)
    sub = make_classifier("lda-htd@region")
    assert isinstance(sub, SubclassClassifier)
    with pytest.raises(ClassifierError, match="needs the region"):
        sub.fit(w, y)
    with pytest.raises(ClassifierError, match="one per window"):
        sub.fit_groups(w, y, g[:-1])
    with pytest.raises(ClassifierError, match="not fitted"):
        sub.predict_proba(w)
    with pytest.raises(ClassifierError, match="unknown sub-class group"):
        make_classifier("lda-htd@date")
    with pytest.raises(ClassifierError, match="bad architecture"):
        make_classifier("@region")
    sub.fit_groups(w, y, g)
    with pytest.raises(ClassifierError, match="was not trained"):
        sub.encode(np.array([1]), np.array(["M"]), grow=False)
    # data without a region (e.g. ContractionIntensity) is refused before training
    data = WindowSet(w, y, {"trial": np.arange(len(y))}, 1000.0, ("a", "b"), 64)
    with pytest.raises(DatasetError, match="needs the region"):
        train_and_test(maker("lda-htd@region"), data, data)


def test_paper_protocol_runs_sub_class_models(tmp_path):
    write_protocol_recordings(tmp_path, n_groups=3, phase_s=3.0)
    res = evaluate_synthetic(tmp_path, maker("lda-htd@region"), increment=450)
    assert set(res["per_group"]) == {"1", "2", "3"}
    assert res["mean_accuracy"] > 0.8 and res["mean_validation_accuracy"] > 0.8
    assert len(res["confusion_matrix"]) == 4  # the original classes, not the sub-classes
