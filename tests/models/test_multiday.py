"""The MultiDay loader reads the real recordings as packed; ``cross-day`` trains on some days and
tests on later ones; bad files and day ranges are refused with a message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import typer
from typer.testing import CliRunner

from myoreach_models.classifier import ClassifierError
from myoreach_models.cli import register
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.multiday import (
    INCREMENT,
    WINDOW,
    calibration_masks,
    check_cross_day,
    day_ranges,
    day_windows,
    load_multiday,
    normalise_days,
    parse_days,
)
from myoreach_models.datasets.window_set import WindowSet
from myoreach_models.evaluation import evaluate_multiday, maker


@pytest.fixture(scope="module")
def multiday(multiday_dir):
    return load_multiday(multiday_dir)


def test_the_loader_gives_back_the_files_values(multiday, multiday_dir):
    assert multiday.fs == 2048.0 and multiday.n_channels == 4
    assert multiday.days == list(range(1, 61))
    assert len(multiday.recordings) == 660  # 11 classes × 60 days, one recording each
    assert {(r.day, r.label) for r in multiday.recordings} == {
        (d, c) for d in range(1, 61) for c in range(11)
    }
    with np.load(multiday_dir / "D1-60.npz") as z:  # read independently of the loader
        i = int(np.flatnonzero((z["day"] == 17) & (z["cls"] == 4))[0])
        raw = z["emg"][z["start"][i] : z["start"][i] + z["length"][i]]
    rec = next(r for r in multiday.recordings if (r.day, r.label) == (17, 4))
    assert rec.emg.shape == raw.shape
    np.testing.assert_allclose(rec.emg, raw * 1e-3, rtol=1e-6)  # the files' three decimals


def test_windows_are_200_ms_every_50_ms(multiday):
    data = day_windows(multiday, [3])
    assert (WINDOW, INCREMENT) == (410, 102)
    assert data.windows.shape[1:] == (4, 410) and data.increment == 102
    expected = sum(
        (len(r.emg) - WINDOW) // INCREMENT + 1 for r in multiday.recordings if r.day == 3
    )
    assert len(data) == expected
    assert set(data.groups["day"]) == {3} and set(data.labels) == set(range(11))
    assert data.preprocessing["notch_hz"] is None and data.preprocessing["band_hz"] == [20, 450]


def test_cross_day_on_real_recordings(app, multiday_dir):
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            "multiday",
            "--data",
            str(multiday_dir),
            "--protocol",
            "cross-day",
            "--train-days",
            "1-5",
            "--test-days",
            "6-8",
            "--arch",
            "lda-htd",
            "--json",
        ],
    )
    assert res.exit_code == 0, res.output
    out = json.loads(res.stdout)
    assert (out["train_days"], out["test_days"]) == ("1-5", "6-8")
    assert sorted(out["per_day"]) == ["6", "7", "8"] and out["uncalibrated_accuracy"] is None
    # LDA + HTD on real sEMG five days on: 0.84 here (LibEMG: 0.82 from 60 days to the next 61)
    assert 0.75 < out["mean_accuracy"] < 0.95
    n_test = sum(sum(row) for row in out["confusion_matrix"])
    assert n_test == out["n_test_windows"] > 3000
    assert out["mean_accuracy"] == pytest.approx(
        sum(out["confusion_matrix"][i][i] for i in range(11)) / n_test
    )


@pytest.fixture(scope="module")
def app():
    a = typer.Typer()
    register(a)
    return a


def test_day_ranges_are_parsed_and_checked():
    assert parse_days("1-3,7") == [1, 2, 3, 7]
    assert parse_days(" 5 ") == [5]
    assert day_ranges([1, 2, 3, 7, 9, 10]) == "1-3,7,9-10"
    for bad in ("", "0-3", "5-1", "a", "1-", "1--3"):
        with pytest.raises(DatasetError):
            parse_days(bad)
    check_cross_day([1, 2], [3])
    with pytest.raises(DatasetError, match="must all come after"):
        check_cross_day([1, 5], [3, 6])
    with pytest.raises(DatasetError, match="needs"):
        check_cross_day([], [3])


def _write(path: Path, **override) -> None:
    fields = {
        "emg": np.zeros((2000, 4), np.int32),
        "scale": np.float64(1e-3),
        "fs": np.float64(2048.0),
        "start": np.array([0, 1000]),
        "length": np.array([1000, 1000]),
        "day": np.array([1, 1]),
        "cls": np.array([0, 1]),
    }
    fields.update(override)
    np.savez(path, **{k: v for k, v in fields.items() if v is not None})


def test_bad_files_are_refused_with_a_message(tmp_path):
    cases = {
        "missing field": {"cls": None},
        "outside the emg array": {"length": np.array([1000, 1001])},
        "class numbers": {"cls": np.array([0, 11])},
        "day numbers start at 1": {"day": np.array([0, 1])},
        "disagree in length": {"day": np.array([1])},
        "positive numbers": {"scale": np.float64(np.nan)},
    }
    for message, override in cases.items():
        d = tmp_path / message.replace(" ", "_")
        d.mkdir()
        _write(d / "D1.npz", **override)
        with pytest.raises(DatasetError, match=message):
            load_multiday(d)
    with pytest.raises(DatasetError, match=r"no D\*\.npz"):
        load_multiday(tmp_path)
    two = tmp_path / "two"
    two.mkdir()
    _write(two / "D1.npz")
    _write(two / "D1b.npz")  # the same day and classes again
    with pytest.raises(DatasetError, match="is in both"):
        load_multiday(two)
    (two / "D1b.npz").unlink()
    _write(two / "D2.npz", fs=np.float64(1000.0), day=np.array([2, 2]))
    with pytest.raises(DatasetError, match="different sampling rates"):
        load_multiday(two)


def test_the_cli_refuses_bad_day_arguments(app, multiday_dir, tmp_path):
    base = ["evaluate", "--dataset", "multiday", "--data", str(multiday_dir)]
    cases = [
        (["--protocol", "cross-day", "--train-days", "1-5"], "needs --train-days and --test-days"),
        (["--protocol", "within", "--train-days", "1", "--test-days", "2"], "one protocol"),
        (["--protocol", "cross-day", "--train-days", "1-5", "--test-days", "3-8"], "after"),
        (["--protocol", "cross-day", "--train-days", "1", "--test-days", "61"], "day(s) 61"),
        (["--protocol", "cross-day", "--train-days", "x", "--test-days", "2"], "--train-days"),
    ]
    for args, message in cases:
        res = CliRunner().invoke(app, [*base, *args])
        assert res.exit_code == 2, (args, res.output)
        assert message in res.output and "Traceback" not in res.output
    res = CliRunner().invoke(
        app,
        [
            "evaluate",
            "--dataset",
            "contraction-intensity",
            "--data",
            str(tmp_path),
            "--protocol",
            "within",
            "--train-days",
            "1",
        ],
    )
    assert res.exit_code == 2 and "are for --dataset multiday" in res.output


def _day_set(gains: dict[int, list[float]], n_per_day: int = 40) -> WindowSet:
    """Windows of unit-RMS noise per channel, scaled by each day's channel ``gains``."""
    rng = np.random.default_rng(1)
    ws, days, labels, ends = [], [], [], []
    for d, g in gains.items():
        w = rng.standard_normal((n_per_day, len(g), WINDOW)).astype(np.float32)
        w /= np.sqrt(np.mean(w**2, axis=2, keepdims=True))  # exactly unit RMS
        ws.append(w * np.asarray(g, np.float32)[None, :, None])
        days.append(np.full(n_per_day, d))
        labels.append(np.arange(n_per_day) % 3)  # classes 0 (rest), 1, 2
        ends.append(np.arange(n_per_day) * INCREMENT + WINDOW - 1)
    return WindowSet(
        windows=np.concatenate(ws),
        labels=np.concatenate(labels).astype(np.int64),
        groups={"day": np.concatenate(days), "end": np.concatenate(ends)},
        fs=2048.0,
        channel_names=("a", "b"),
        increment=INCREMENT,
    )


def test_calibration_windows_and_test_windows_do_not_overlap():
    data = _day_set({1: [1.0, 1.0]})
    cal, after = calibration_masks(data, 0.5)  # [1 s, 1.5 s) = samples [2048, 3072)
    start = data.groups["end"] - (WINDOW - 1)
    assert np.array_equal(cal, (start >= 2048) & (data.groups["end"] <= 3071))
    assert np.array_equal(after, start >= 3072)
    assert cal.sum() == 6 and after.sum() == 9 and not (cal & after).any()
    for bad in (0.1, 2.5):
        with pytest.raises(DatasetError, match="calibration of"):
            calibration_masks(data, bad)


def test_each_day_is_divided_by_its_calibration_rms():
    data = _day_set({1: [2.0, 0.5], 2: [10.0, 3.0]})
    data.windows[data.labels == 0] *= 100.0  # rest windows must not count
    cal, _ = calibration_masks(data, 0.5)
    out = normalise_days(data, cal)
    for d in (1, 2):
        m = (data.groups["day"] == d) & cal & (data.labels != 0)
        rms = np.sqrt(np.mean(out.windows[m] ** 2, axis=(0, 2)))
        np.testing.assert_allclose(rms, [1.0, 1.0], rtol=1e-5)
    gain = np.array([10.0, 3.0])[None, :, None]  # the same division for every day-2 window
    m2 = data.groups["day"] == 2
    np.testing.assert_allclose(out.windows[m2], data.windows[m2] / gain, rtol=1e-5)
    data.windows[(data.groups["day"] == 2)] *= 0.0
    with pytest.raises(DatasetError, match="day 2: a channel is silent"):
        normalise_days(data, cal)


def test_cross_day_with_a_calibration_and_adaptation_on_real_recordings(multiday_dir):
    kwargs = {"train_days": [1, 2, 3, 4, 5], "test_days": [6, 7], "calibration_s": 1.0}
    plain = evaluate_multiday(multiday_dir, maker("lda-htd"), **kwargs)
    out = evaluate_multiday(multiday_dir, maker("lda-htd"), adapt=True, **kwargs)
    assert out["adapted"] and out["calibration_s"] == 1.0 and out["adapt_weight"] == 0.5
    data = load_multiday(multiday_dir)
    first = -(-2 * 2048 // INCREMENT)  # the first window that starts 2 s (4096 samples) in
    n_after = sum(
        (len(r.emg) - WINDOW) // INCREMENT + 1 - first for r in data.recordings if r.day in (6, 7)
    )
    assert out["n_test_windows"] == plain["n_test_windows"] == n_after
    assert sorted(out["per_day"]) == ["6", "7"] and 0.75 < out["mean_accuracy"] <= 1.0
    assert out["confusion_matrix"] != plain["confusion_matrix"]  # the adaptation did something
    # without the calibration, on the same windows: one model trained on the raw days
    assert out["uncalibrated_accuracy"] == plain["uncalibrated_accuracy"]
    assert 0.7 < plain["uncalibrated_accuracy"] < 1.0
    assert plain["uncalibrated_accuracy"] != plain["mean_accuracy"]
    with pytest.raises(DatasetError, match="give calibration_s"):
        evaluate_multiday(multiday_dir, maker("lda-htd"), [1], [2], adapt=True)
    with pytest.raises(DatasetError, match="not one"):
        evaluate_multiday(multiday_dir, maker("knn-htd"), adapt=True, **kwargs)


def _gain_windows(rng, gains: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """``n`` noise windows per class, each channel scaled by its class's gain ``(k, ch)``."""
    y = np.repeat(np.arange(len(gains)), n)
    w = rng.standard_normal((len(y), gains.shape[1], 200)) * gains[y][:, :, None]
    return w.astype(np.float32), y


def test_an_adapted_lda_is_the_textbook_lda_with_the_new_means():
    from sklearn.discriminant_analysis import LinearDiscriminantAnalysis

    from myoreach_models.classical import FeatureClassifier

    rng = np.random.default_rng(3)
    gains = rng.uniform(0.5, 2.0, (4, 3))
    w, y = _gain_windows(rng, gains, 300)
    clf = FeatureClassifier("lda", "HTD", "log")
    clf.fit(w, y)
    shifted = gains * np.array([1.8, 1.0, 0.6])  # another day: two electrodes' gains changed
    cal_w, cal_y = _gain_windows(rng, shifted, 40)
    test_w, test_y = _gain_windows(rng, shifted, 200)
    original = clf.predict(test_w)
    adapted = clf.adapted(cal_w, cal_y, weight=1.0)
    # the reference: δ_k(x) = x Σ⁻¹ μ_k − ½ μ_k Σ⁻¹ μ_k + log π_k, Σ the pooled within-class
    # covariance of the training features, μ_k the calibration's class means
    standardise = clf.pipeline[:-1]
    f_train = standardise.transform(clf.transform(w))
    sigma = LinearDiscriminantAnalysis(store_covariance=True).fit(f_train, y).covariance_
    f_cal, f_test = (standardise.transform(clf.transform(x)) for x in (cal_w, test_w))
    mu = np.stack([f_cal[cal_y == k].mean(axis=0) for k in range(4)])
    a = np.linalg.solve(sigma, mu.T)
    delta = f_test @ a - 0.5 * np.sum(mu.T * a, axis=0) + np.log(np.full(4, 0.25))
    ours = adapted.predict(test_w)
    assert np.mean(ours == np.argmax(delta, axis=1)) > 0.99
    before = np.mean(original == test_y)
    assert np.mean(ours == test_y) > before + 0.1  # it recovers what the shift cost
    np.testing.assert_array_equal(
        clf.adapted(cal_w, cal_y, 0.0).predict(test_w), clf.predict(test_w)
    )
    np.testing.assert_array_equal(clf.predict(test_w), original)  # the original is untouched
    for bad in ({"weight": 1.5}, {"labels": np.full(len(cal_y), 9)}):
        args = {"windows": cal_w, "labels": cal_y, "weight": 0.5, **bad}
        with pytest.raises(ClassifierError):
            clf.adapted(**args)
    knn = FeatureClassifier("knn", "HTD")
    knn.fit(w, y)
    with pytest.raises(ClassifierError, match="needs a fitted LDA"):
        knn.adapted(cal_w, cal_y)
