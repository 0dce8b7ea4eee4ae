"""Every architecture trains on a small synthetic set, beats chance, and round-trips."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from myoreach_models.classifier import ClassifierError
from myoreach_models.factory import load_classifier, make_classifier
from myoreach_models.hyperparameters import HyperparameterError, Hyperparameters
from myoreach_models.networks import MLCNN, AlternatingCNN
from myoreach_models.neural import NeuralClassifier, TrainingOptions

from .synthetic_data import make_windows

SMALL_HP = Hyperparameters(
    learning_rate=3e-3, num_filters_1=8, num_filters_2=16, dense_units=32, batch_size=32
)
FAST = TrainingOptions(epochs=10, patience=0, threads=1, seed=0)
ARCHS = [
    "mlcnn",
    "cnn",
    "mlcnn-robust",
    "cnn-robust",
    "mlcnn-xsession",
    "lda-htd",
    "svm-td7-log",
    "knn-htd",
    "rf-htd",
    "lda-ls9-pattern",
    "lda-htd-log-aug",
]


@pytest.fixture(scope="module")
def data():
    train = make_windows(n_per_class=150, seed=0)
    test = make_windows(n_per_class=30, seed=1)
    return train, test


@pytest.mark.parametrize("arch", ARCHS)
def test_architecture_beats_chance_and_round_trips(arch, data, tmp_path):
    (xw, xy), (tw, ty) = data
    clf = make_classifier(arch, SMALL_HP, FAST)
    report = clf.fit(xw, xy, (tw, ty))
    acc = clf.score(tw, ty)
    assert acc >= 0.7, f"{arch}: accuracy {acc:.2f} (chance 0.25)"
    assert report.validation_accuracy is not None
    proba = clf.predict_proba(tw)
    assert proba.shape == (len(tw), 4)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-6)
    path = tmp_path / f"model{'.pt' if 'cnn' in arch else '.skops'}"
    clf.save(path)
    again = load_classifier(path)
    assert again.architecture == clf.architecture
    np.testing.assert_array_equal(again.predict_proba(tw), proba)


def test_networks_take_shapes_from_data():
    hp = Hyperparameters(num_filters_1=4, num_filters_2=8, dense_units=16)
    for cls in (MLCNN, AlternatingCNN):
        for n_ch, length, n_cls in ((11, 450, 9), (8, 200, 7), (3, 32, 2)):
            net = cls(n_ch, length, n_cls, hp).eval()
            assert net(torch.zeros(2, n_ch, length)).shape == (2, n_cls)


def test_table1_defaults():
    hp = Hyperparameters()
    assert (
        hp.learning_rate,
        hp.num_filters_1,
        hp.num_filters_2,
        hp.dropout_rate,
        hp.dense_units,
        hp.batch_size,
        hp.l2_reg,
    ) == (1e-3, 32, 64, 0.5, 128, 64, None)
    with pytest.raises(HyperparameterError):
        Hyperparameters(dropout_rate=1.0)
    with pytest.raises(HyperparameterError, match="unknown"):
        Hyperparameters.from_dict({"lr": 1})


def test_training_is_reproducible(data):
    (xw, xy), (tw, _) = data
    opts = TrainingOptions(epochs=2, patience=0, threads=1, seed=0)
    a = NeuralClassifier("cnn", SMALL_HP, opts)
    b = NeuralClassifier("cnn", SMALL_HP, opts)
    a.fit(xw, xy)
    b.fit(xw, xy)
    np.testing.assert_array_equal(a.predict_proba(tw), b.predict_proba(tw))


def test_bad_input_is_refused(data, tmp_path):
    (xw, xy), _ = data
    with pytest.raises(ClassifierError, match="unknown architecture"):
        make_classifier("transformer")
    clf = make_classifier("lda-htd")
    with pytest.raises(ClassifierError, match="not fitted"):
        clf.predict_proba(xw)
    with pytest.raises(ClassifierError, match="labels must have shape"):
        clf.fit(xw, xy[:-1])
    bad = xw.copy()
    bad[0, 0, 0] = np.nan
    with pytest.raises(ClassifierError, match="NaN"):
        clf.fit(bad, xy)
    clf.fit(xw, xy)
    with pytest.raises(ClassifierError, match="windows must be"):
        clf.predict_proba(xw[:, :3])
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a model")
    with pytest.raises(ClassifierError, match="cannot read"):
        load_classifier(junk)
    with pytest.raises(ClassifierError, match="no such"):
        load_classifier(tmp_path / "missing.pt")


def test_xsession_networks_add_electrode_gain_augmentation_to_the_robust_ones():
    xs, robust = make_classifier("mlcnn-xsession", SMALL_HP, FAST), make_classifier("cnn-robust")
    assert isinstance(xs, NeuralClassifier) and isinstance(robust, NeuralClassifier)
    opts = xs.options
    assert opts.window_norm and opts.gain_augment == 3.0 and opts.channel_gain_sigma == 0.2
    assert robust.options.channel_gain_sigma == 0.0
    with pytest.raises(ClassifierError, match="channel_gain_sigma"):
        TrainingOptions(channel_gain_sigma=-0.1)


def test_electrode_gain_augmentation_changes_training(data, tmp_path):
    """Same seed, same data: only the per-channel gains differ, so the weights must differ;
    the option survives save/load."""
    (xw, xy), (tw, _) = data
    short = TrainingOptions(epochs=2, patience=0, threads=1, seed=0)
    plain = NeuralClassifier("mlcnn", SMALL_HP, short)
    plain.fit(xw, xy)
    again = NeuralClassifier("mlcnn", SMALL_HP, short)
    again.fit(xw, xy)
    np.testing.assert_array_equal(plain.predict_proba(tw), again.predict_proba(tw))
    aug = NeuralClassifier("mlcnn", SMALL_HP, replace(short, channel_gain_sigma=0.3))
    aug.fit(xw, xy)
    assert np.max(np.abs(aug.predict_proba(tw) - plain.predict_proba(tw))) > 1e-3
    aug.save(tmp_path / "aug.pt")
    assert NeuralClassifier.load(tmp_path / "aug.pt").options.channel_gain_sigma == 0.3
