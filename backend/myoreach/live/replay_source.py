"""File replay: an :class:`~myoreach.live.emg_source.EmgSource` over a project recording."""

from __future__ import annotations

from pathlib import Path

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.live.emg_source import SampleChunk, validate_chunk
from myoreach.recording import Recording, load_recording


class ReplaySource:
    """Hands out a recording's samples in order, as fast as they are read.

    Pacing to real time is the reader's business (the sensor process sleeps between
    chunks); ``read`` never blocks.

    Args:
        recording: a :class:`~myoreach.recording.Recording` or the path of its ``.npz``.
        expected_fs: rate the pipeline runs at [Hz].
        n_channels: channel count the pipeline expects.

    Raises:
        ChunkError: the recording's rate or channel count does not fit the pipeline.
    """

    name = "replay"

    def __init__(
        self,
        recording: Recording | Path | str,
        *,
        expected_fs: float = EMG_FS,
        n_channels: int = N_CHANNELS,
    ) -> None:
        rec = recording if isinstance(recording, Recording) else load_recording(Path(recording))
        self._emg = validate_chunk(rec.emg, rec.fs, expected_fs=expected_fs, n_channels=n_channels)
        self.recording = rec
        self.fs = rec.fs
        self.n_channels = n_channels
        self._pos = 0

    @property
    def exhausted(self) -> bool:
        """All samples were read."""
        return self._pos >= self._emg.shape[0]

    @property
    def n_samples(self) -> int:
        """Samples in the whole recording."""
        return int(self._emg.shape[0])

    def read(self, max_samples: int, timeout: float = 0.0) -> SampleChunk | None:
        """Next chunk of at most ``max_samples`` samples, ``None`` at the end."""
        if max_samples <= 0:
            raise ValueError(f"max_samples must be positive, got {max_samples}")
        if self.exhausted:
            return None
        start = self._pos
        stop = min(start + max_samples, self._emg.shape[0])
        self._pos = stop
        return SampleChunk(self._emg[start:stop], self.fs, start, start / self.fs)

    def close(self) -> None:
        """Nothing to release."""
