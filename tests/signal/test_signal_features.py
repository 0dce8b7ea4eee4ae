"""Features against hand-computed values and LibEMG's formulas; registry and errors."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.signal import (
    FEATURE_SETS,
    FEATURES,
    FeatureParams,
    SignalError,
    extract_features,
    extract_signal_features,
    feature_names,
    has_running_sum_form,
    resolve_features,
    sliding_windows,
)
from myoreach.signal import features as features_module

# One window, two channels, 6 samples; values hand-picked.
#   ch0: 1, -2, 3, 3, -1, 0.5
#   ch1: 0, 0, 1, 2, 3, 4   (a ramp after a flat start)
TINY = np.array([[[1.0, -2.0, 3.0, 3.0, -1.0, 0.5], [0.0, 0.0, 1.0, 2.0, 3.0, 4.0]]])


def _one(name: str, **params: float) -> np.ndarray:
    return extract_features(TINY, [name], **params)[0]


def test_mav_rms_iav_var_by_hand() -> None:
    # ch0 |x| = 1, 2, 3, 3, 1, 0.5 -> sum 10.5, mean 1.75; ch1 sum 10, mean 10/6
    np.testing.assert_allclose(_one("MAV"), [1.75, 10 / 6])
    np.testing.assert_allclose(_one("IAV"), [10.5, 10.0])
    # ch0 x^2 = 1, 4, 9, 9, 1, 0.25 -> 24.25 / 6
    np.testing.assert_allclose(_one("RMS"), [np.sqrt(24.25 / 6), np.sqrt(30 / 6)])
    # ch0 mean = 4.5/6 = 0.75, E[x^2] - mean^2 = 24.25/6 - 0.5625
    np.testing.assert_allclose(_one("VAR"), [24.25 / 6 - 0.5625, 30 / 6 - (10 / 6) ** 2])


def test_wl_dasdv_mfl_by_hand() -> None:
    # ch0 diffs: -3, 5, 0, -4, 1.5 -> |.| sum 13.5 ; ch1 diffs 0, 1, 1, 1, 1 -> 4
    np.testing.assert_allclose(_one("WL"), [13.5, 4.0])
    np.testing.assert_allclose(_one("MFL"), [np.log10(13.5), np.log10(4.0)])
    np.testing.assert_allclose(_one("DASDV"), [np.sqrt((9 + 25 + 0 + 16 + 2.25) / 5), np.sqrt(0.8)])


def test_zc_by_hand() -> None:
    # ch0 pairs: (1,-2) yes, (-2,3) yes, (3,3) no, (3,-1) yes, (-1,0.5) yes -> 4
    # ch1: zero is not a crossing (product 0) -> 0
    np.testing.assert_array_equal(_one("ZC"), [4, 0])
    # threshold 4: |diffs| of the crossings are 3, 5, 4, 1.5 -> 5 and 4 count
    np.testing.assert_array_equal(_one("ZC", zc_threshold=4.0), [2, 0])


def test_ssc_by_hand() -> None:
    # ch0 interior points i=1..4: (x_i - x_{i-1})(x_i - x_{i+1}):
    #   i=1: (-3)(-5)=15, i=2: (5)(0)=0, i=3: (0)(4)=0, i=4: (-4)(-1.5)=6 -> all >= 0: 4
    # ch1: i=1: (0)(-1)=0 -> counts (>= 0), i=2..4: (1)(-1) = -1 -> no: 1
    np.testing.assert_array_equal(_one("SSC"), [4, 1])
    # threshold 3 V -> product >= 9: only 15 counts
    np.testing.assert_array_equal(_one("SSC", ssc_threshold=3.0), [1, 0])


def test_wamp_by_hand() -> None:
    # ch0 |diffs| 3, 5, 0, 4, 1.5 ; ch1 0, 1, 1, 1, 1
    np.testing.assert_array_equal(_one("WAMP", wamp_threshold=1.0), [4, 0])
    np.testing.assert_array_equal(_one("WAMP", wamp_threshold=0.5), [4, 4])
    np.testing.assert_array_equal(_one("WAMP"), [4, 4])  # default 10 µV


def test_msr_and_ls_by_hand() -> None:
    # ch1: x = 0, 0, 1, 2, 3, 4 >= 0: MSR = mean sqrt(x)
    msr = _one("MSR")
    assert msr[1] == pytest.approx(np.mean(np.sqrt([0, 0, 1, 2, 3, 4])))
    # ch0 with complex square roots, as LibEMG computes it
    assert msr[0] == pytest.approx(abs(np.mean(np.sqrt(TINY[0, 0].astype(complex)))))
    # L-scale of ch1, sorted 0,0,1,2,3,4: b0 = 10/6, b1 = sum (j-1)/(n-1) x_(j) / n
    b1 = (0 * 0 + 1 * 0 + 2 * 1 + 3 * 2 + 4 * 3 + 5 * 4) / 5 / 6
    ls = _one("LS")
    assert ls[1] == pytest.approx(2 * b1 - 10 / 6)
    # L-scale equals half the mean absolute difference of all pairs (Gini mean difference)
    x = TINY[0, 0]
    gmd = np.abs(x[:, None] - x[None, :]).sum() / (len(x) * (len(x) - 1))
    assert ls[0] == pytest.approx(gmd / 2)


def _libemg_reference(w: np.ndarray) -> dict[str, np.ndarray]:
    """LibEMG 0.x/2.x formulas, restated (getMAVfeat, getZCfeat, getSSCfeat, getWLfeat)."""
    sgn = np.diff(np.sign(w), axis=2)
    return {
        "MAV": np.mean(np.abs(w), 2),
        "ZC": np.sum(sgn == -2, 2) + np.sum(sgn == 2, 2),
        "SSC": np.sum(((w[:, :, 1:-1] - w[:, :, :-2]) * (w[:, :, 1:-1] - w[:, :, 2:])) >= 0.0, 2),
        "WL": np.sum(np.abs(np.diff(w, axis=2)), 2),
    }


def test_htd_matches_libemg_formulas_and_column_order() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((3000, 5))
    w = sliding_windows(x, 200, 50)
    got = extract_features(w, "HTD")
    ref = _libemg_reference(np.asarray(w))
    assert got.shape == (w.shape[0], 5 * 4)
    for k, name in enumerate(("MAV", "ZC", "SSC", "WL")):
        np.testing.assert_allclose(got[:, k * 5 : (k + 1) * 5], ref[name], rtol=1e-12)


def test_batches_give_the_same_result(monkeypatch: pytest.MonkeyPatch) -> None:
    rng = np.random.default_rng(4)
    w = sliding_windows(rng.standard_normal((2000, 3)), 50, 7)
    whole = extract_features(w, "LS9", wamp_threshold=0.5)
    monkeypatch.setattr(features_module, "_BATCH_ELEMENTS", 3 * 50 * 4 + 1)  # 4 windows
    batched = extract_features(w, "LS9", wamp_threshold=0.5)
    np.testing.assert_array_equal(batched, whole)


def test_registry_and_sets() -> None:
    for name in ("MAV", "RMS", "WL", "ZC", "SSC", "WAMP", "VAR"):
        assert FEATURES[name].name == name
    assert FEATURE_SETS["HTD"] == ("MAV", "ZC", "SSC", "WL")
    assert FEATURE_SETS["TD7"] == ("MAV", "ZC", "SSC", "WL", "RMS", "WAMP", "VAR")
    for names in FEATURE_SETS.values():
        assert all(n in FEATURES for n in names)
    assert resolve_features("RMS") == ("RMS",)
    assert resolve_features(["WL", "MAV"]) == ("WL", "MAV")
    with pytest.raises(TypeError):
        FEATURES["NEW"] = FEATURES["MAV"]  # type: ignore[index]


def test_feature_names_are_feature_major() -> None:
    assert feature_names("HTD", ["a", "b"]) == (
        "MAV_a", "MAV_b", "ZC_a", "ZC_b", "SSC_a", "SSC_b", "WL_a", "WL_b",
    )  # fmt: skip


def test_every_set_is_finite_on_noise() -> None:
    w = sliding_windows(np.random.default_rng(5).standard_normal((1000, 2)), 450, 50)
    for name in FEATURE_SETS:
        out = extract_features(w, name)
        assert out.shape == (w.shape[0], 2 * len(FEATURE_SETS[name]))
        assert np.isfinite(out).all()


@pytest.mark.parametrize(
    ("windows", "features", "params", "message"),
    [
        (TINY, "NOPE", {}, "unknown feature or feature set"),
        (TINY, ["MAV", "NOPE"], {}, "unknown feature"),
        (TINY, [], {}, "non-empty"),
        (TINY, ["MAV", "MAV"], {}, "without repeats"),
        (TINY, "HTD", {"zc_thresh": 0.1}, "unknown feature parameter"),
        (TINY, "HTD", {"wamp_threshold": -1.0}, "wamp_threshold must be"),
        (TINY, "HTD", {"ssc_threshold": float("nan")}, "ssc_threshold must be"),
        (TINY, "HTD", {"zc_threshold": True}, "zc_threshold must be"),
        (TINY[0], "HTD", {}, r"\(n_windows, n_channels, length\)"),
        (TINY[:, :, :2], "HTD", {}, "length >= 3"),
        (np.full((2, 2, 5), np.nan), "HTD", {}, "NaN or inf"),
        (np.array([[["x"] * 5]]), "HTD", {}, "array of numbers"),
    ],
)
def test_bad_feature_input(
    windows: np.ndarray, features: object, params: dict[str, float], message: str
) -> None:
    with pytest.raises(SignalError, match=message):
        extract_features(windows, features, **params)  # type: ignore[arg-type]


def test_feature_params_defaults() -> None:
    p = FeatureParams()
    assert (p.zc_threshold, p.ssc_threshold, p.wamp_threshold) == (0.0, 0.0, 1e-5)


# --- running-sum form over a whole signal ------------------------------------------------


@pytest.mark.parametrize(("length", "increment"), [(450, 50), (3, 1), (20, 33), (64, 64)])
def test_signal_features_equal_window_features(length: int, increment: int) -> None:
    rng = np.random.default_rng(length)
    # a DC offset much larger than the signal: VAR must not lose precision to it
    x = 1e-4 * rng.standard_normal((3000, 4)) + 5e-3
    x[:, 1] -= 5e-3  # one channel centred, so ZC/SSC have crossings
    every = tuple(FEATURES)
    params = {"zc_threshold": 5e-5, "ssc_threshold": 2e-5, "wamp_threshold": 1e-4}
    ref = extract_features(sliding_windows(x, length, increment), every, **params)
    got = extract_signal_features(x, every, length, increment, **params)
    assert got.shape == ref.shape
    np.testing.assert_allclose(got, ref, rtol=1e-9, atol=0)
    counts = [every.index(n) for n in ("ZC", "SSC", "WAMP")]
    for k in counts:  # counts are exact
        np.testing.assert_array_equal(got[:, k * 4 : (k + 1) * 4], ref[:, k * 4 : (k + 1) * 4])


def test_signal_features_edge_cases() -> None:
    assert extract_signal_features(np.zeros((10, 3)), "HTD", 450, 50).shape == (0, 12)
    assert has_running_sum_form("MAV") and not has_running_sum_form("LS")
    with pytest.raises(SignalError, match="unknown feature"):
        has_running_sum_form("NOPE")
    with pytest.raises(SignalError, match="length must be >= 3"):
        extract_signal_features(np.zeros((10, 3)), "HTD", 2, 1)
    with pytest.raises(SignalError, match="unknown feature parameter"):
        extract_signal_features(np.zeros((10, 3)), "HTD", 5, 1, thr=1.0)
    bad = np.zeros((500, 2))
    bad[3, 0] = np.nan
    with pytest.raises(SignalError, match="NaN or inf"):
        extract_signal_features(bad)
    with pytest.raises(SignalError):
        extract_signal_features(np.zeros(500))
