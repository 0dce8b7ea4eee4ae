"""Loader and the ``cross-day`` protocol of the MultiDay data set (``D*.npz``).

File format and protocol: ``/work/shared/datasets/multiday/README.md``. One subject, 4
forearm channels at 2048 Hz, 11 classes (0 no motion .. 10 index point), one recording per
class and day; the electrodes were put on again every day (Kaufmann et al., EMBC 2010).

Protocol ``cross-day`` (window 410 samples = 200 ms, increment 102 = 50 ms, as LibEMG
evaluates it): train on every recording of a range of days, test on every recording of a
later range. The recordings carry no mains peak (their spectrum is flat around 50 and 60 Hz),
so the chain is the 20–450 Hz band-pass without a notch, started in its steady state so that
each recording's electrode offset leaves no start-up transient.

A day's *calibration* (the station's equivalent: the short cued holds at the start of a
session) is ``calibration_s`` seconds of each of that day's recordings, after its first
:data:`SETTLE_S` (the movement's onset; the station's protocol leaves out the same second after
each cue). It serves two steps, each optional: each channel of a day is divided by its RMS over
the day's active calibration windows (:func:`normalise_days`: the gains of re-placed electrodes
and of the skin change from day to day), and an LDA's class means are moved towards the day's
calibration means (adaptation, :meth:`~myoreach_models.classical.FeatureClassifier.adapted`).
A test day is then scored only on windows that start after its calibration.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Final

import numpy as np
import numpy.typing as npt

from myoreach.signal.config import PreprocessConfig
from myoreach_models.datasets.contraction_intensity import DatasetError
from myoreach_models.datasets.window_set import Representation, WindowSet, trials_windows

#: Start of a recording left out of a calibration: the movement's onset [s].
SETTLE_S: Final[float] = 1.0
#: Longest calibration [s]: the shortest recording (4.56 s) keeps 1.5 s of test windows.
MAX_CALIBRATION_S: Final[float] = 2.0

CLASS_NAMES: Final[tuple[str, ...]] = (
    "no_motion",
    "wrist_extension",
    "wrist_flexion",
    "wrist_adduction",
    "wrist_abduction",
    "wrist_supination",
    "wrist_pronation",
    "hand_open",
    "hand_closed",
    "key_grip",
    "index_point",
)
FS: Final[float] = 2048.0
WINDOW: Final[int] = 410
INCREMENT: Final[int] = 102
PROTOCOLS: Final[tuple[str, ...]] = ("cross-day",)
_REQUIRED: Final[tuple[str, ...]] = ("emg", "scale", "fs", "start", "length", "day", "cls")


@dataclass(frozen=True)
class Recording:
    """One recording: ``emg`` ``(n_samples, 4)`` float32 [the files' units], its day (1..)
    and class (0..10)."""

    emg: npt.NDArray[np.float32]
    day: int
    label: int
    file: str


@dataclass(frozen=True)
class MultiDay:
    """Every recording read from a directory, sorted by (day, class)."""

    fs: float
    recordings: tuple[Recording, ...]

    @property
    def days(self) -> list[int]:
        """The days present, sorted."""
        return sorted({r.day for r in self.recordings})

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.recordings[0].emg.shape[1])


def data_files(data_dir: Path) -> list[Path]:
    """The ``D*.npz`` files of ``data_dir`` (e.g. ``D1-60.npz``), sorted by name."""
    return sorted(p for p in Path(data_dir).glob("D*.npz") if p.is_file())


def _load_file(path: Path) -> tuple[float, list[Recording]]:
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in _REQUIRED if k not in z.files]
        if missing:
            raise DatasetError(f"{path}: missing field(s) {', '.join(missing)}")
        emg, scale, fs = z["emg"], float(z["scale"]), float(z["fs"])
        start, length = np.asarray(z["start"]), np.asarray(z["length"])
        day, cls = np.asarray(z["day"]), np.asarray(z["cls"])
        n = len(start)
        if emg.ndim != 2 or any(len(a) != n for a in (length, day, cls)):
            raise DatasetError(f"{path}: per-recording arrays disagree in length or emg is not 2-D")
        if not (np.isfinite(scale) and scale > 0 and np.isfinite(fs) and fs > 0):
            raise DatasetError(f"{path}: scale and fs must be positive numbers")
        if np.any(start < 0) or np.any(length <= 0) or np.any(start + length > emg.shape[0]):
            raise DatasetError(f"{path}: recording bounds outside the emg array")
        if n and (cls.min() < 0 or cls.max() >= len(CLASS_NAMES)):
            raise DatasetError(f"{path}: class numbers must be 0..{len(CLASS_NAMES) - 1}")
        if n and day.min() < 1:
            raise DatasetError(f"{path}: day numbers start at 1")
        recs = [
            Recording(
                emg=(emg[start[i] : start[i] + length[i]] * scale).astype(np.float32),
                day=int(day[i]),
                label=int(cls[i]),
                file=path.name,
            )
            for i in range(n)
        ]
    return fs, recs


def load_multiday(data_dir: Path) -> MultiDay:
    """Read every ``D*.npz`` file of ``data_dir``.

    Raises:
        DatasetError: no file, a missing field, inconsistent bounds, files of different
            rates or channel counts, or one (day, class) recorded in two files.
    """
    files = data_files(data_dir)
    if not files:
        raise DatasetError(f"no D*.npz files in {data_dir}")
    rates: set[float] = set()
    recs: list[Recording] = []
    for f in files:
        fs, part = _load_file(f)
        rates.add(fs)
        recs.extend(part)
    if len(rates) != 1:
        raise DatasetError(f"{data_dir}: files of different sampling rates {sorted(rates)}")
    if not recs:
        raise DatasetError(f"{data_dir}: the D*.npz files hold no recording")
    if len({r.emg.shape[1] for r in recs}) != 1:
        raise DatasetError(f"{data_dir}: files of different channel counts")
    seen: dict[tuple[int, int], str] = {}
    for r in recs:
        key = (r.day, r.label)
        if key in seen and seen[key] != r.file:
            raise DatasetError(f"day {r.day}, class {r.label} is in both {seen[key]} and {r.file}")
        seen[key] = r.file
    recs.sort(key=lambda r: (r.day, r.label))
    return MultiDay(fs=rates.pop(), recordings=tuple(recs))


def parse_days(text: str, what: str = "days") -> list[int]:
    """``"1-30"`` → ``[1, ..., 30]``; ``"5"`` → ``[5]``; ``"1-3,7"`` → ``[1, 2, 3, 7]``.

    Raises:
        DatasetError: not a list of day numbers (≥ 1) and ranges ``A-B`` with ``A ≤ B``.
    """
    days: set[int] = set()
    for part in text.split(","):
        m = re.fullmatch(r"\s*(\d+)\s*(?:-\s*(\d+)\s*)?", part)
        if not m:
            raise DatasetError(f"{what} {text!r}: use day numbers and ranges, e.g. 1-30 or 1-3,7")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) else lo
        if lo < 1 or hi < lo:
            raise DatasetError(f"{what} {text!r}: a range A-B needs 1 <= A <= B")
        days.update(range(lo, hi + 1))
    return sorted(days)


def default_config(fs: float = FS) -> PreprocessConfig:
    """4th-order 20–450 Hz band-pass, no notch (no mains peak in the data), steady start."""
    return PreprocessConfig(
        fs=fs, band_hz=(20.0, 450.0), band_order=4, notch_hz=None, initial_state="steady"
    )


def day_windows(
    data: MultiDay,
    days: list[int],
    cfg: PreprocessConfig | None = None,
    window: int = WINDOW,
    increment: int = INCREMENT,
    representation: Representation = "filtered",
) -> WindowSet:
    """Windows of every recording of ``days``, grouped by ``day``, ``trial`` (the index of
    the recording in ``data.recordings``) and ``end`` (the index of the window's last sample
    in its recording).

    Raises:
        DatasetError: a day of ``days`` has no recording.
    """
    absent = sorted(set(days) - set(data.days))
    if absent:
        have = data.days
        raise DatasetError(
            f"no recordings of day(s) {day_ranges(absent)}; the data has days {day_ranges(have)}"
        )
    cfg = cfg or default_config(data.fs)
    wanted = set(days)
    index = np.array([i for i, r in enumerate(data.recordings) if r.day in wanted], np.int64)
    recs = [data.recordings[i] for i in index]
    channels = tuple(f"ch{i + 1}" for i in range(data.n_channels))
    trials = [(r.emg, r.label, {"day": r.day}) for r in recs]
    out = trials_windows(trials, cfg, window, increment, representation, channels)
    out.groups["trial"] = index[out.groups["trial"]]  # the index into data.recordings
    return out


def check_cross_day(train_days: list[int], test_days: list[int]) -> None:
    """The ``cross-day`` rule: both ranges non-empty and every test day after every training
    day (the model never sees the test days, nor a day before one it is tested on).

    Raises:
        DatasetError: a range is empty or the test days do not all follow the training days.
    """
    if not train_days or not test_days:
        raise DatasetError("cross-day needs --train-days and --test-days")
    if min(test_days) <= max(train_days):
        raise DatasetError(
            f"cross-day tests on later days: the test days ({day_ranges(test_days)}) must all "
            f"come after the training days ({day_ranges(train_days)})"
        )


def day_ranges(days: list[int]) -> str:
    """``[1, 2, 3, 7]`` → ``"1-3,7"``."""
    out: list[str] = []
    for d in sorted(days):
        if out and d == int(out[-1].rpartition("-")[2]) + 1:
            out[-1] = f"{out[-1].partition('-')[0]}-{d}"
        else:
            out.append(str(d))
    return ",".join(out)


def calibration_masks(
    data: WindowSet, calibration_s: float, settle_s: float = SETTLE_S
) -> tuple[npt.NDArray[np.bool_], npt.NDArray[np.bool_]]:
    """(calibration, after) masks of ``data``'s windows: windows that lie within
    ``[settle_s, settle_s + calibration_s)`` of their recording, and windows that start at
    ``settle_s + calibration_s`` or later (windows overlapping either edge are in neither).

    Raises:
        DatasetError: ``calibration_s`` shorter than one window or longer than
            :data:`MAX_CALIBRATION_S`.
    """
    lo = data.window / data.fs
    if not lo <= calibration_s <= MAX_CALIBRATION_S:
        raise DatasetError(
            f"a calibration of {calibration_s:g} s: it must hold one window ({lo:g} s) and "
            f"leave test windows (at most {MAX_CALIBRATION_S:g} s)"
        )
    first, stop = round(settle_s * data.fs), round((settle_s + calibration_s) * data.fs)
    end = data.groups["end"]
    start = end - (data.window - 1)
    return (start >= first) & (end < stop), start >= stop


def normalise_days(
    data: WindowSet, calibration: npt.NDArray[np.bool_], rest_class: int = 0
) -> WindowSet:
    """``data`` with each day's channels divided by their RMS over that day's calibration
    windows of the active classes (not ``rest_class``: at rest a channel holds noise, not
    the muscle's gain).

    Args:
        data: windows ``(n, n_channels, window)`` with the ``day`` group.
        calibration: ``(n,)`` mask of the calibration windows (:func:`calibration_masks`).

    Raises:
        DatasetError: a day without an active calibration window, or a silent channel.
    """
    out = data.windows.copy()
    day = data.groups["day"]
    for d in np.unique(day):
        on_day = day == d
        cal = on_day & calibration & (data.labels != rest_class)
        if not cal.any():
            raise DatasetError(f"day {d}: no calibration window of an active class")
        gain = np.sqrt(np.mean(np.square(data.windows[cal], dtype=np.float64), axis=(0, 2)))
        if not np.all(gain > 0):
            raise DatasetError(f"day {d}: a channel is silent during the calibration")
        out[on_day] = (data.windows[on_day] / gain[None, :, None]).astype(np.float32)
    preprocessing = {**data.preprocessing, "day_normalised": "calibration_rms"}
    return replace(data, windows=out, preprocessing=preprocessing)
