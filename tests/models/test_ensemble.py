"""Ensembles: mean of the members' probabilities, round trip, refit of classical members,
seed ensembles."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from myoreach_models.classifier import ClassifierError
from myoreach_models.ensemble import EnsembleClassifier
from myoreach_models.factory import (
    REPEAT_SEED_STRIDE,
    load_classifier,
    make_classifier,
    uses_network,
)
from myoreach_models.hyperparameters import Hyperparameters
from myoreach_models.neural import NeuralClassifier, TrainingOptions

from .synthetic_data import make_windows

SMALL_HP = Hyperparameters(
    learning_rate=3e-3, num_filters_1=8, num_filters_2=16, dense_units=32, batch_size=32
)
FAST = TrainingOptions(epochs=6, patience=0, threads=1, seed=0)


def test_ensemble_averages_its_members_and_round_trips(tmp_path):
    xw, xy = make_windows(n_per_class=100, seed=0)
    tw, ty = make_windows(n_per_class=30, seed=1)
    ens = make_classifier("lda-htd+cnn", SMALL_HP, FAST)
    assert isinstance(ens, EnsembleClassifier) and ens.architecture == "lda-htd+cnn"
    assert uses_network("lda-htd+cnn") and not uses_network("lda-htd+svm-td7-log")
    report = ens.fit(xw, xy, (tw, ty))
    assert report.validation_accuracy is not None and report.validation_accuracy >= 0.7
    lda, cnn = ens.members
    proba = ens.predict_proba(tw)
    np.testing.assert_allclose(proba, (lda.predict_proba(tw) + cnn.predict_proba(tw)) / 2)
    assert ens.score(tw, ty) >= 0.7
    path = tmp_path / "ens.skops"
    ens.save(path)
    again = load_classifier(path)
    assert isinstance(again, EnsembleClassifier) and again.architecture == "lda-htd+cnn"
    np.testing.assert_array_equal(again.predict_proba(tw), proba)
    # refitting the classical member on more data leaves the network untouched
    net_before = cnn.predict_proba(tw)
    ens.refit_classical(np.concatenate([xw, tw]), np.concatenate([xy, ty]))
    np.testing.assert_array_equal(cnn.predict_proba(tw), net_before)
    assert not np.array_equal(lda.predict_proba(tw), again.members[0].predict_proba(tw))


def test_ensemble_refuses_bad_members():
    with pytest.raises(ClassifierError, match="at least two"):
        EnsembleClassifier([make_classifier("lda-htd")])
    with pytest.raises(ClassifierError, match="unknown architecture"):
        make_classifier("lda-htd+transformer")
    xw, xy = make_windows(n_per_class=40, seed=0)
    a, b = make_classifier("lda-htd"), make_classifier("lda-htd")
    ens = EnsembleClassifier([a, b])
    ens.fit(xw, xy)
    b.fit(xw[xy < 3], xy[xy < 3])  # b now knows three classes only
    with pytest.raises(ClassifierError, match="disagree"):
        ens._check_members()


def test_a_repeated_member_is_trained_with_its_own_seed():
    """``cnn+cnn`` is a seed ensemble: the second ``cnn`` trains with seed + 1000, and equals a
    ``cnn`` trained alone with that seed."""
    xw, xy = make_windows(n_per_class=60, seed=0)
    tw, _ = make_windows(n_per_class=20, seed=1)
    opts = replace(FAST, epochs=2, seed=1)
    ens = make_classifier("lda-htd+cnn+cnn", SMALL_HP, opts, seed=1)
    assert isinstance(ens, EnsembleClassifier) and ens.architecture == "lda-htd+cnn+cnn"
    lda, first, second = ens.members
    assert isinstance(first, NeuralClassifier) and isinstance(second, NeuralClassifier)
    assert (first.options.seed, second.options.seed) == (1, 1 + REPEAT_SEED_STRIDE)
    assert lda.hyperparameters()["seed"] == 1  # a member named once keeps the seed
    ens.fit(xw, xy)
    assert not np.allclose(first.predict_proba(tw), second.predict_proba(tw))
    alone = make_classifier("cnn", SMALL_HP, replace(opts, seed=1 + REPEAT_SEED_STRIDE))
    alone.fit(xw, xy)
    np.testing.assert_array_equal(alone.predict_proba(tw), second.predict_proba(tw))
    same = make_classifier("cnn", SMALL_HP, opts)
    same.fit(xw, xy)
    np.testing.assert_array_equal(same.predict_proba(tw), first.predict_proba(tw))
