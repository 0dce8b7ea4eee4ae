"""Amplitude augmentation: random gains on the windows of the active classes.

A change of effort mostly scales every channel of an active class together; the rest class is
the noise floor and does not scale with effort, so its windows keep gain 1 (scaling rest up
would teach the model that weak contractions are rest).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt


def random_gains(
    labels: npt.NDArray[np.integer[Any]],
    gain: float,
    rng: np.random.Generator,
    rest_class: int | None = 0,
) -> npt.NDArray[np.float32]:
    """One gain per window, log-uniform in ``[1/gain, gain]``; 1 for ``rest_class`` windows.

    Args:
        labels: ``(n_windows,)`` class labels.
        gain: upper gain (>= 1; 1 gives all ones).
        rest_class: label that is never scaled (None: scale every class).

    Returns:
        ``(n_windows,)`` float32 gains.
    """
    g = np.exp(rng.uniform(-1.0, 1.0, len(labels)) * np.log(gain)).astype(np.float32)
    if rest_class is not None:
        g[np.asarray(labels) == rest_class] = 1.0
    return g


def channel_gains(
    n_windows: int, n_channels: int, sigma: float, rng: np.random.Generator
) -> npt.NDArray[np.float32]:
    """Independent log-normal gains per window and channel, ``exp(N(0, sigma))``.

    Models re-placed electrodes (placement and skin impedance change each channel's gain
    between recording days), applied to every class: the gain scales all that an electrode
    picks up.

    Args:
        n_windows: number of windows.
        n_channels: channels per window.
        sigma: standard deviation of the log gain (0 gives all ones).

    Returns:
        ``(n_windows, n_channels)`` float32 gains.
    """
    if sigma <= 0.0:
        return np.ones((n_windows, n_channels), np.float32)
    return np.exp(rng.normal(0.0, sigma, (n_windows, n_channels))).astype(np.float32)


def augment_amplitude(
    windows: npt.NDArray[np.floating[Any]],
    labels: npt.NDArray[np.integer[Any]],
    gain: float,
    copies: int,
    rng: np.random.Generator,
    rest_class: int | None = 0,
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """The original windows plus ``copies`` rescaled copies of the active-class windows.

    Args:
        windows: ``(n_windows, n_channels, length)``.
        labels: ``(n_windows,)``.

    Returns:
        ``(n_out, n_channels, length)`` float32 windows and ``(n_out,)`` labels.
    """
    y = np.asarray(labels, dtype=np.int64)
    w = np.asarray(windows, dtype=np.float32)
    active = np.ones(len(y), bool) if rest_class is None else y != rest_class
    ws, ys = [w], [y]
    for _ in range(copies):
        g = random_gains(y[active], gain, rng, None)
        ws.append(w[active] * g[:, None, None])
        ys.append(y[active])
    return np.concatenate(ws), np.concatenate(ys)
