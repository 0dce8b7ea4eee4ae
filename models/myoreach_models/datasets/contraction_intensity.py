"""Loader and evaluation protocols of the ContractionIntensity data set (``S{n}.npz``).

File format and protocols: ``/work/shared/datasets/contraction_intensity/README.md``.
8 forearm channels at 1000 Hz, 7 classes (0 no movement .. 6 hand open), contraction levels
``20P``..``80P``, ``Ramp``, ``Light``, ``Medium``, ``Hard``, ``MVC``.

Protocols (window 200, increment 50):

- ``within``: levels 20P..80P pooled; train on reps 1–2, test on reps 3–4.
- ``level50``: train on every 50P trial; test on every other level except MVC.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

import numpy as np
import numpy.typing as npt

from myoreach.signal.config import PreprocessConfig
from myoreach_models.datasets.window_set import Representation, WindowSet, trials_windows

CLASS_NAMES: Final[tuple[str, ...]] = (
    "no_movement",
    "wrist_flexion",
    "wrist_extension",
    "wrist_pronation",
    "wrist_supination",
    "chuck_grip",
    "hand_open",
)
MAINS_HZ: Final[float] = 60.0
WINDOW: Final[int] = 200
INCREMENT: Final[int] = 50
PERCENT_LEVELS: Final[tuple[str, ...]] = ("20P", "30P", "40P", "50P", "60P", "70P", "80P")
Protocol = Literal["within", "level50"]
PROTOCOLS: Final[tuple[str, ...]] = ("within", "level50")
_REQUIRED = ("emg", "files", "level", "cls", "rep", "start", "stop", "fs")


class DatasetError(ValueError):
    """A data file is missing, malformed, or a protocol/subject is unknown."""


@dataclass(frozen=True)
class Trial:
    """One trial: ``emg`` ``(n_samples, n_channels)`` float32, class 0..6, level, repetition."""

    emg: npt.NDArray[np.float32]
    label: int
    level: str
    rep: int
    file: str


@dataclass(frozen=True)
class Subject:
    """All trials of one subject."""

    subject: int
    fs: float
    trials: tuple[Trial, ...]

    @property
    def n_channels(self) -> int:
        """Number of channels."""
        return int(self.trials[0].emg.shape[1])

    @property
    def channel_names(self) -> tuple[str, ...]:
        """Electrode names ``ch1``..``ch8`` (the cuff's bipolar pairs)."""
        return tuple(f"ch{i + 1}" for i in range(self.n_channels))


def subject_path(data_dir: Path, subject: int) -> Path:
    """``data_dir / f"S{subject}.npz"``."""
    return Path(data_dir) / f"S{subject}.npz"


def available_subjects(data_dir: Path) -> list[int]:
    """Subject numbers of the ``S{n}.npz`` files in ``data_dir``, sorted."""
    found = []
    for p in Path(data_dir).glob("S*.npz"):
        m = re.fullmatch(r"S(\d+)\.npz", p.name)
        if m:
            found.append(int(m.group(1)))
    return sorted(found)


def load_subject(path: Path) -> Subject:
    """Read one ``S{n}.npz`` file.

    Raises:
        DatasetError: missing file or field, or inconsistent trial bounds.
    """
    path = Path(path)
    if not path.is_file():
        raise DatasetError(f"no such data file: {path}")
    m = re.fullmatch(r"S(\d+)\.npz", path.name)
    subject = int(m.group(1)) if m else 0
    with np.load(path, allow_pickle=False) as z:
        missing = [k for k in _REQUIRED if k not in z.files]
        if missing:
            raise DatasetError(f"{path}: missing field(s) {', '.join(missing)}")
        emg = np.asarray(z["emg"], dtype=np.float32)
        start, stop = np.asarray(z["start"]), np.asarray(z["stop"])
        n = len(z["files"])
        if emg.ndim != 2 or any(len(z[k]) != n for k in ("level", "cls", "rep", "start", "stop")):
            raise DatasetError(f"{path}: per-trial arrays disagree in length or emg is not 2-D")
        if np.any(start < 0) or np.any(stop > emg.shape[0]) or np.any(stop <= start):
            raise DatasetError(f"{path}: trial bounds outside the emg array")
        cls = np.asarray(z["cls"], dtype=np.int64)
        if cls.min() < 1 or cls.max() > len(CLASS_NAMES):
            raise DatasetError(f"{path}: class numbers must be 1..{len(CLASS_NAMES)}")
        trials = tuple(
            Trial(
                emg=emg[start[i] : stop[i]],
                label=int(cls[i]) - 1,
                level=str(z["level"][i]),
                rep=int(z["rep"][i]),
                file=str(z["files"][i]),
            )
            for i in range(n)
        )
        fs = float(z["fs"])
    return Subject(subject=subject, fs=fs, trials=trials)


def default_config(fs: float = 1000.0) -> PreprocessConfig:
    """The README's chain: 4th-order 20–450 Hz band-pass and a 60 Hz notch."""
    return PreprocessConfig(fs=fs, band_hz=(20.0, 450.0), band_order=4, notch_hz=MAINS_HZ)


def subject_windows(
    subject: Subject,
    cfg: PreprocessConfig | None = None,
    window: int = WINDOW,
    increment: int = INCREMENT,
    representation: Representation = "filtered",
) -> WindowSet:
    """Windows of every trial, grouped by ``level`` (str), ``rep``, ``trial`` index and
    ``end`` (:func:`~myoreach_models.datasets.window_set.trials_windows`)."""
    cfg = cfg or default_config(subject.fs)
    trials = [(t.emg, t.label, {"level": t.level, "rep": t.rep}) for t in subject.trials]
    return trials_windows(trials, cfg, window, increment, representation, subject.channel_names)


def protocol_split(data: WindowSet, protocol: str) -> tuple[WindowSet, WindowSet]:
    """(train, test) windows of one subject under ``protocol`` (see module docstring)."""
    level, rep = data.groups["level"], data.groups["rep"]
    if protocol == "within":
        pct = np.isin(level, PERCENT_LEVELS)
        return data.subset(pct & (rep <= 2)), data.subset(pct & (rep >= 3))
    if protocol == "level50":
        return data.subset(level == "50P"), data.subset((level != "50P") & (level != "MVC"))
    raise DatasetError(f"unknown protocol {protocol!r}; choose from {', '.join(PROTOCOLS)}")
