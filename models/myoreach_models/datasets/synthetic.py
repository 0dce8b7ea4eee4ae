"""Protocol recordings (``myoreach.recording`` files) → labelled windows for the paper's
evaluation (date groups, regions)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from myoreach.recording import Recording, RecordingError, load_recording
from myoreach.signal.config import PreprocessConfig
from myoreach.signal.windows import DEFAULT_WINDOW_LENGTH
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.mvc_normalisation import (
    MVC_KEY,
    Session,
    normalise_windows,
    recording_mvc,
)
from myoreach_models.datasets.window_set import (
    Representation,
    WindowSet,
    preprocessing_dict,
    windows_of_trial,
)

#: The paper segments recordings into 450-sample pieces; we step by a whole window.
DEFAULT_INCREMENT = DEFAULT_WINDOW_LENGTH

#: Seconds after each cue change whose windows the paper's protocol leaves out [s]. The
#: subject answers a cue after a reaction time and a force ramp (the virtual patient: 0.33 ±
#: 0.08 s, then 0.25–0.6 s), so the cue label is wrong for up to ~1 s after every change; the
#: paper's labelled 5 s phases and common practice discard that transition
#: (``docs/classifiers.md``, "Why the synthetic accuracy was ~80 %").
PAPER_SETTLE_S = 1.0


def training_settle(recordings: list[Recording], fraction: float = 0.25) -> float:
    """The cue transition to leave out when training on cued recordings [s].

    :data:`PAPER_SETTLE_S`, but at most ``fraction`` of the shortest complete cue phase, so
    shortened phases (a sped-up calibration over the relay: 5 s / speedup) keep most of
    their windows. A recording without a complete phase (one cue) gives 0.

    Raises:
        DatasetError: ``fraction`` outside (0, 1).
    """
    if not 0.0 < fraction < 1.0:
        raise DatasetError(f"fraction must be in (0, 1), got {fraction}")
    shortest = np.inf
    for rec in recordings:
        label = np.asarray(rec.label)
        changes = np.flatnonzero(label[1:] != label[:-1]) + 1
        if len(changes) >= 2:  # phases between two changes are complete
            shortest = min(shortest, float(np.diff(changes).min()) / rec.fs)
    return 0.0 if not np.isfinite(shortest) else min(PAPER_SETTLE_S, fraction * shortest)


def load_recordings(data_dir: Path) -> list[Recording]:
    """Every ``*.npz`` recording in ``data_dir`` (sorted by name).

    Raises:
        DatasetError: no directory, no recordings, unreadable file, or recordings that
            disagree on sampling rate or channels.
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise DatasetError(f"no such directory: {data_dir}")
    paths = sorted(data_dir.glob("*.npz"))
    if not paths:
        raise DatasetError(f"no .npz recordings in {data_dir}")
    recs = []
    for p in paths:
        try:
            recs.append(load_recording(p))
        except (RecordingError, OSError, ValueError) as exc:
            raise DatasetError(f"{p}: {exc}") from exc
    first = recs[0]
    for p, r in zip(paths, recs, strict=True):
        if r.fs != first.fs or r.channel_names != first.channel_names:
            raise DatasetError(f"{p}: fs/channels differ from {paths[0].name}")
    return recs


def _latest_change(label: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """Index of the latest cue change at or before each sample (0 before the first)."""
    mark = np.zeros(len(label), np.int64)
    changes = np.flatnonzero(label[1:] != label[:-1]) + 1
    mark[changes] = changes
    return np.maximum.accumulate(mark) if len(mark) else mark


def recordings_windows(
    recordings: list[Recording],
    cfg: PreprocessConfig | None = None,
    window: int = DEFAULT_WINDOW_LENGTH,
    increment: int = DEFAULT_INCREMENT,
    representation: Representation = "filtered",
    pure_only: bool = True,
    settle: float = 0.0,
    mvc: dict[Session, npt.NDArray[np.float64]] | None = None,
) -> WindowSet:
    """Preprocess each recording (causally, from rest) and cut it into labelled windows.

    A window's label is the cue at its last sample; with ``pure_only`` windows that straddle
    a cue change are dropped (their class is ambiguous). ``settle`` [s] also drops the windows
    that start less than ``settle`` after the latest cue change (the recording's start counts
    as one): the subject's reaction and force ramp, during which the cue label does not yet
    describe the signal. 0 keeps them (live calibration); the paper's protocol uses
    :data:`PAPER_SETTLE_S`. Groups: ``date_group``, ``region``, ``force_level`` [N],
    ``recording`` (index), ``since_cue`` (time from the latest cue change to the window's
    first sample [s]).

    ``mvc`` (``(subject, date group) →`` (n_channels,) [V], e.g.
    :func:`~myoreach_models.datasets.mvc_normalisation.protocol_mvc`) rescales each
    recording's windows by its session's MVC reference
    (:func:`~myoreach_models.datasets.mvc_normalisation.normalise_windows`: every channel's
    MVC becomes 0.5 mV) and marks the preprocessing record so
    (:data:`~myoreach_models.datasets.mvc_normalisation.MVC_KEY`).

    Raises:
        DatasetError: no recordings, a negative ``settle``, or a recording whose session has
            no MVC reference in ``mvc``.
    """
    if not recordings:
        raise DatasetError("no recordings")
    if not settle >= 0.0:
        raise DatasetError(f"settle must be >= 0 s, got {settle}")
    fs = recordings[0].fs
    cfg = cfg or PreprocessConfig(fs=fs)
    ws: list[npt.NDArray[np.float32]] = []
    ys: list[npt.NDArray[np.int64]] = []
    dg: list[npt.NDArray[Any]] = []
    rg: list[npt.NDArray[Any]] = []
    fl: list[npt.NDArray[Any]] = []
    ri: list[npt.NDArray[Any]] = []
    sc: list[npt.NDArray[np.float64]] = []
    for i, rec in enumerate(recordings):
        w, ends = windows_of_trial(rec.emg, cfg, window, increment, representation)
        if mvc is not None:
            w = normalise_windows(w, recording_mvc(rec, mvc))
        lab = rec.label.astype(np.int64)
        y = lab[ends]
        starts = ends - window + 1
        since = (starts - _latest_change(lab)[starts]) / rec.fs
        keep = since >= settle
        if pure_only and len(ends):
            cs = np.concatenate([[0], np.cumsum(lab[1:] != lab[:-1])])  # change counter
            keep &= cs[ends] == cs[starts]
        w, y = w[keep], y[keep]
        ws.append(w)
        ys.append(y)
        sc.append(since[keep])
        for lst, v in ((dg, rec.date_group), (rg, rec.region), (fl, rec.force_level), (ri, i)):
            lst.append(np.full(len(y), v))
    preprocessing = preprocessing_dict(cfg, representation)
    if mvc is not None:
        preprocessing[MVC_KEY] = True
    return WindowSet(
        windows=np.concatenate(ws),
        labels=np.concatenate(ys),
        groups={
            "date_group": np.concatenate(dg).astype(np.int64),
            "region": np.concatenate(rg),
            "force_level": np.concatenate(fl).astype(np.float64),
            "recording": np.concatenate(ri).astype(np.int64),
            "since_cue": np.concatenate(sc).astype(np.float64),
        },
        fs=fs,
        channel_names=recordings[0].channel_names,
        increment=increment,
        preprocessing=preprocessing,
    )
