"""Amplitude augmentation scales active windows only, within the gain range."""

from __future__ import annotations

import numpy as np

from myoreach_models.augment import augment_amplitude, random_gains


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
