"""A labelled set of analysis windows with per-window grouping keys."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from myoreach.signal.config import PreprocessConfig
from myoreach.signal.preprocess import preprocess
from myoreach.signal.windows import sliding_windows, window_end_indices

Representation = Literal["filtered", "envelope"]
"""Which output of the preprocessing chain the windows are cut from."""


@dataclass
class WindowSet:
    """Windows ``(n_windows, n_channels, length)`` float32, labels ``(n_windows,)`` int64 and
    grouping keys (each ``(n_windows,)``), e.g. ``date_group``, ``region``, ``level``, ``rep``.

    Attributes:
        fs: sampling rate [Hz].
        channel_names: name of each channel.
        increment: hop between consecutive windows of one trial [samples].
        preprocessing: settings of the preprocessing chain (JSON-able), incl. ``signal``.
    """

    windows: npt.NDArray[np.float32]
    labels: npt.NDArray[np.int64]
    groups: dict[str, npt.NDArray[Any]]
    fs: float
    channel_names: tuple[str, ...]
    increment: int
    preprocessing: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.windows.shape[0])

    @property
    def window(self) -> int:
        """Window length [samples]."""
        return int(self.windows.shape[2])

    def subset(self, mask: npt.NDArray[np.bool_] | npt.NDArray[np.int64]) -> WindowSet:
        """The windows selected by a boolean mask or an index array."""
        return WindowSet(
            windows=self.windows[mask],
            labels=self.labels[mask],
            groups={k: v[mask] for k, v in self.groups.items()},
            fs=self.fs,
            channel_names=self.channel_names,
            increment=self.increment,
            preprocessing=self.preprocessing,
        )


def trials_windows(
    trials: Sequence[tuple[npt.NDArray[np.floating[Any]], int, Mapping[str, Any]]],
    cfg: PreprocessConfig,
    window: int,
    increment: int,
    representation: Representation,
    channel_names: tuple[str, ...],
) -> WindowSet:
    """Windows of trials of one class each (:func:`windows_of_trial`), in trial order.

    Args:
        trials: per trial, its ``(n_samples, n_channels)`` signal, its class and its group
            values (e.g. ``{"level": "50P", "rep": 2}``: the same keys for every trial), which
            every window of the trial gets.
        cfg: preprocessing chain settings (``cfg.fs`` is the set's rate).

    Returns:
        The windows; groups: the trials' keys, ``trial`` (index in ``trials``) and ``end``
        (the index of the window's last sample in its trial).
    """
    ws, ys, ends, trial = [], [], [], []
    values: dict[str, list[npt.NDArray[Any]]] = {k: [] for k in trials[0][2]} if trials else {}
    for i, (emg, label, groups) in enumerate(trials):
        w, end = windows_of_trial(emg, cfg, window, increment, representation)
        ws.append(w)
        ys.append(np.full(len(w), label, np.int64))
        ends.append(end.astype(np.int64))
        trial.append(np.full(len(w), i, np.int64))
        for k, v in groups.items():
            values[k].append(np.full(len(w), v))
    return WindowSet(
        windows=np.concatenate(ws),
        labels=np.concatenate(ys),
        groups={
            **{k: np.concatenate(v) for k, v in values.items()},
            "trial": np.concatenate(trial),
            "end": np.concatenate(ends),
        },
        fs=cfg.fs,
        channel_names=channel_names,
        increment=increment,
        preprocessing=preprocessing_dict(cfg, representation),
    )


def preprocessing_dict(cfg: PreprocessConfig, representation: Representation) -> dict[str, Any]:
    """JSON-able record of the preprocessing: the config fields plus the ``signal`` used."""
    d: dict[str, Any] = cfg.model_dump(mode="json")
    d["signal"] = representation
    return d


def windows_of_trial(
    emg: npt.NDArray[np.floating[Any]],
    cfg: PreprocessConfig,
    window: int,
    increment: int,
    representation: Representation = "filtered",
) -> tuple[npt.NDArray[np.float32], npt.NDArray[np.int64]]:
    """Preprocess one continuous trial (causally, from rest) and cut it into windows.

    Args:
        emg: ``(n_samples, n_channels)`` raw signal [V or recorded units].
        cfg: preprocessing chain settings (its ``fs`` must be the trial's).
        window: window length [samples].
        increment: hop [samples].
        representation: ``"filtered"`` (band-pass + notch) or ``"envelope"``.

    Returns:
        ``(n_windows, n_channels, window)`` float32 windows and the ``(n_windows,)`` index of
        each window's last sample in the trial.
    """
    out = preprocess(emg, cfg)
    sig = out.filtered if representation == "filtered" else out.envelope
    w = np.ascontiguousarray(sliding_windows(sig, window, increment), dtype=np.float32)
    return w, window_end_indices(sig.shape[0], window, increment)
