"""Amplitude augmentation scales active windows only, within the gain range; electrode gains
are log-normal per window and channel."""

from __future__ import annotations

import numpy as np

from myoreach_models.augment import augment_amplitude, channel_gains, random_gains


def test_gains_spare_rest_and_stay_in_range():
    rng = np.random.default_rng(0)
    y = np.array([0, 1, 2, 0, 3] * 200)
    g = random_gains(y, 2.5, rng)
    assert np.all(g[y == 0] == 1.0)
    active = g[y != 0]
    assert active.min() >= 1 / 2.5 and active.max() <= 2.5
    assert active.min() < 0.5 and active.max() > 2.0  # the range is used
    assert np.all(random_gains(y, 1.0, rng) == 1.0)


def test_augment_adds_scaled_copies_of_active_windows():
    rng = np.random.default_rng(1)
    w = np.ones((4, 2, 5), np.float32)
    y = np.array([0, 1, 1, 2])
    wa, ya = augment_amplitude(w, y, 2.0, 3, rng)
    assert wa.shape == (4 + 3 * 3, 2, 5) and ya.tolist()[:4] == [0, 1, 1, 2]
    assert 0 not in ya[4:].tolist()
    np.testing.assert_array_equal(wa[:4], w)
    scale = wa[4:, 0, 0]
    np.testing.assert_allclose(wa[4:], scale[:, None, None] * np.ones((1, 2, 5)))
    assert np.all((scale >= 0.5) & (scale <= 2.0)) and np.ptp(scale) > 0


def test_channel_gains_are_log_normal_per_window_and_channel():
    rng = np.random.default_rng(2)
    g = channel_gains(20_000, 11, 0.2, rng)
    assert g.shape == (20_000, 11) and g.dtype == np.float32
    logs = np.log(g.astype(np.float64))
    # mean 0 and σ 0.2 of the log gain, per channel (standard error of σ ≈ 0.001)
    np.testing.assert_allclose(logs.mean(axis=0), 0.0, atol=0.01)
    np.testing.assert_allclose(logs.std(axis=0), 0.2, atol=0.006)
    # independent across channels: correlation of the log gains near 0
    corr = np.corrcoef(logs.T)[np.triu_indices(11, 1)]
    assert np.max(np.abs(corr)) < 0.05
    assert np.all(channel_gains(5, 3, 0.0, rng) == 1.0)
