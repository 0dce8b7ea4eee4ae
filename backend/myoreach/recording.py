"""The project's recording file format: one ``.npz`` per recording.

A recording holds, as arrays of the same names:

- ``emg`` (n_samples, n_channels) float32, volts
- ``fs`` () float64, sampling rate [Hz]
- ``label`` (n_samples,) int8, the cued class 0..8 of each sample
- ``force_level`` () float64, cued force [N] (0 for MVC or free sessions)
- ``region`` () str, ``"L"``, ``"M"`` or ``"R"`` (workspace third of the hand)
- ``date_group`` () int64, recording day index (1..7 in the paper's protocol)
- ``subject`` () int64, subject number
- ``channel_names`` (n_channels,) str, muscle of each channel

The file replay source, the trainers and the database export all use this format.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from myoreach.channels import CHANNEL_NAMES, EMG_FS


class RecordingError(ValueError):
    """A recording file is missing a field or its fields disagree."""


@dataclass(frozen=True)
class Recording:
    """One recording in memory. See the module docstring for the fields' units and shapes."""

    emg: npt.NDArray[np.float32]
    label: npt.NDArray[np.int8]
    fs: float = EMG_FS
    force_level: float = 0.0
    region: str = "M"
    date_group: int = 0
    subject: int = 0
    channel_names: tuple[str, ...] = CHANNEL_NAMES

    def __post_init__(self) -> None:
        if self.emg.ndim != 2:
            raise RecordingError(f"emg must be (n_samples, n_channels), got shape {self.emg.shape}")
        if self.emg.shape[1] != len(self.channel_names):
            raise RecordingError(
                f"emg has {self.emg.shape[1]} channels but {len(self.channel_names)} channel names"
            )
        if self.label.shape != (self.emg.shape[0],):
            raise RecordingError(
                f"label must have shape ({self.emg.shape[0]},), got {self.label.shape}"
            )
        if not np.all(np.isfinite(self.emg)):
            raise RecordingError("emg contains NaN or inf")
        if self.fs <= 0:
            raise RecordingError(f"fs must be positive, got {self.fs}")
        if self.region not in ("L", "M", "R"):
            raise RecordingError(f"region must be L, M or R, got {self.region!r}")

    @property
    def n_samples(self) -> int:
        """Number of samples."""
        return int(self.emg.shape[0])

    @property
    def duration(self) -> float:
        """Duration [s]."""
        return self.n_samples / self.fs


_FIELDS = ("emg", "fs", "label", "force_level", "region", "date_group", "subject", "channel_names")


def save_recording(path: Path, rec: Recording) -> None:
    """Write ``rec`` to ``path`` (compressed ``.npz``) via a temporary file and a rename."""
    path = Path(path)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(
        tmp,
        emg=rec.emg.astype(np.float32, copy=False),
        fs=np.float64(rec.fs),
        label=rec.label.astype(np.int8, copy=False),
        force_level=np.float64(rec.force_level),
        region=np.str_(rec.region),
        date_group=np.int64(rec.date_group),
        subject=np.int64(rec.subject),
        channel_names=np.array(rec.channel_names, dtype=np.str_),
    )
    tmp.replace(path)


def load_recording(path: Path) -> Recording:
    """Read a recording written by :func:`save_recording` (or by any tool following the format).

    Raises:
        RecordingError: a field is missing or inconsistent.
    """
    with np.load(Path(path), allow_pickle=False) as z:
        missing = [f for f in _FIELDS if f not in z.files]
        if missing:
            raise RecordingError(f"{path}: missing field(s) {', '.join(missing)}")
        return Recording(
            emg=np.asarray(z["emg"], dtype=np.float32),
            label=np.asarray(z["label"], dtype=np.int8),
            fs=float(z["fs"]),
            force_level=float(z["force_level"]),
            region=str(z["region"]),
            date_group=int(z["date_group"]),
            subject=int(z["subject"]),
            channel_names=tuple(str(c) for c in z["channel_names"]),
        )
