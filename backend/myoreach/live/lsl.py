"""Lab Streaming Layer: an EMG outlet for recordings and an inlet :class:`EmgSource`.

LSL discovers streams by UDP multicast. MyoReach keeps that traffic on the machine: before
the first LSL call of a process, :func:`use_local_lsl` points liblsl (env ``LSLAPICFG``,
read once per process by liblsl's ``api_config``) at a configuration with ``ResolveScope =
machine`` (multicast group 127.0.0.1 only, TTL 0), IPv6 off and ``KnownPeers =
{127.0.0.1}``, under a session id of its own so that other LSL streams on the machine are
not mixed in.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final

import numpy as np

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach.live.emg_source import ChunkError, SampleChunk, validate_chunk
from myoreach.recording import Recording

#: Name of the stream ``myoreach replay --lsl`` publishes and the LSL source looks for.
DEFAULT_STREAM_NAME: Final[str] = "MyoReach-EMG"
LSL_SESSION_ID: Final[str] = "myoreach"

LOCAL_LSL_CONFIG: Final[str] = f"""\
; written by myoreach: keep LSL discovery on this machine
[ports]
IPv6 = disable
[multicast]
ResolveScope = machine
[lab]
SessionID = {LSL_SESSION_ID}
KnownPeers = {{127.0.0.1}}
[log]
level = -3
"""


class LslError(RuntimeError):
    """No matching LSL stream, or the stream was lost."""


def write_local_lsl_config(path: Path) -> Path:
    """Write the machine-local ``lsl_api.cfg`` to ``path`` (parents created) and return it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text() != LOCAL_LSL_CONFIG:
        tmp = path.with_name(path.name + ".tmp")
        tmp.write_text(LOCAL_LSL_CONFIG)
        tmp.replace(path)
    return path


def use_local_lsl(config_path: Path) -> Path:
    """Make this process's liblsl use the configuration at ``config_path``.

    Writes the machine-local configuration there if the file does not exist. Must run
    before the process's first LSL call (liblsl reads its configuration once).
    """
    config_path = Path(config_path)
    if not config_path.exists():
        write_local_lsl_config(config_path)
    os.environ["LSLAPICFG"] = str(config_path.resolve())
    return config_path


def _pylsl() -> Any:
    import pylsl  # imported late: LSLAPICFG must be set first

    return pylsl


class LslOutlet:
    """An 11-channel float32 EMG outlet.

    Args:
        name: stream name.
        fs: nominal rate [Hz].
        n_channels: channel count.
        source_id: LSL source id (lets inlets recover a restarted outlet).
    """

    def __init__(
        self,
        name: str = DEFAULT_STREAM_NAME,
        fs: float = EMG_FS,
        n_channels: int = N_CHANNELS,
        source_id: str = "myoreach-replay",
    ) -> None:
        pylsl = _pylsl()
        info = pylsl.StreamInfo(name, "EMG", n_channels, fs, pylsl.cf_float32, source_id)
        self.fs = fs
        self.n_channels = n_channels
        self._outlet = pylsl.StreamOutlet(info, chunk_size=0, max_buffered=60)

    def wait_for_consumers(self, timeout: float) -> bool:
        """Wait up to ``timeout`` [s] for an inlet to connect; whether one did."""
        return bool(self._outlet.wait_for_consumers(timeout))

    def push(self, samples: np.ndarray) -> None:
        """Push ``(n_samples, n_channels)`` samples [V], stamped with LSL's clock."""
        arr = validate_chunk(samples, self.fs, expected_fs=self.fs, n_channels=self.n_channels)
        self._outlet.push_chunk(arr)

    def close(self) -> None:
        """Destroy the outlet (inlets see the stream as lost)."""
        del self._outlet


def publish_recording(
    outlet: LslOutlet,
    rec: Recording,
    *,
    chunk_size: int = 100,
    realtime: bool = True,
    on_chunk: Callable[[int], None] | None = None,
) -> int:
    """Push a whole recording through ``outlet``; return the number of samples pushed.

    Args:
        outlet: an open outlet of the recording's rate and channel count.
        rec: the recording.
        chunk_size: samples per push.
        realtime: pace pushes to the recording's rate (else as fast as possible).
        on_chunk: called with the number of samples of each push (progress).
    """
    emg = validate_chunk(rec.emg, rec.fs, expected_fs=outlet.fs, n_channels=outlet.n_channels)
    t0 = time.monotonic()
    for start in range(0, emg.shape[0], chunk_size):
        block = emg[start : start + chunk_size]
        if realtime:
            delay = t0 + (start + block.shape[0]) / rec.fs - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        outlet.push(block)
        if on_chunk is not None:
            on_chunk(block.shape[0])
    return int(emg.shape[0])


class LslSource:
    """:class:`~myoreach.live.emg_source.EmgSource` reading an LSL EMG stream.

    Args:
        stream_name: LSL stream name to resolve.
        resolve_timeout: how long to look for the stream [s].
        expected_fs: rate the pipeline runs at [Hz].
        n_channels: channel count the pipeline expects.

    Raises:
        LslError: no stream of that name found in time.
        ChunkError: the stream's channel count, rate or format does not fit the pipeline.
    """

    name = "lsl"

    def __init__(
        self,
        stream_name: str = DEFAULT_STREAM_NAME,
        *,
        resolve_timeout: float = 5.0,
        expected_fs: float = EMG_FS,
        n_channels: int = N_CHANNELS,
    ) -> None:
        pylsl = _pylsl()
        found = pylsl.resolve_byprop("name", stream_name, 1, resolve_timeout)
        if not found:
            raise LslError(f"no LSL stream named {stream_name!r} found in {resolve_timeout} s")
        info = found[0]
        if info.channel_count() != n_channels:
            raise ChunkError(
                f"LSL stream {stream_name!r} has {info.channel_count()} channels,"
                f" expected {n_channels}"
            )
        if not np.isclose(info.nominal_srate(), expected_fs, rtol=1e-6, atol=0.0):
            raise ChunkError(
                f"LSL stream {stream_name!r} runs at {info.nominal_srate()} Hz,"
                f" expected {expected_fs} Hz"
            )
        if info.channel_format() not in (pylsl.cf_float32, pylsl.cf_double64):
            raise ChunkError(f"LSL stream {stream_name!r} is not a floating-point stream")
        self.fs = float(info.nominal_srate())
        self.n_channels = n_channels
        self._lost_error = pylsl.util.LostError
        self._inlet = pylsl.StreamInlet(info, max_buflen=60, recover=False, as_numpy=True)
        self._inlet.open_stream(timeout=resolve_timeout)
        self._next = 0
        self._exhausted = False

    @property
    def exhausted(self) -> bool:
        """The outlet is gone and every sample it sent was read."""
        return self._exhausted

    def read(self, max_samples: int, timeout: float) -> SampleChunk | None:
        """Next chunk (waits up to ``timeout`` [s] for the first sample), ``None`` if none.

        Raises:
            ChunkError: the chunk has NaN/inf samples (it is dropped; the stream goes on).
        """
        if self._exhausted:
            return None
        try:
            samples, stamps = self._inlet.pull_chunk(
                timeout=timeout, max_samples=max_samples, min_samples=1
            )
        except self._lost_error:
            self._exhausted = True
            return None
        if samples is None or len(stamps) == 0:
            return None
        first = self._next
        self._next += len(stamps)
        arr = validate_chunk(samples, self.fs, expected_fs=self.fs, n_channels=self.n_channels)
        return SampleChunk(arr, self.fs, first, float(stamps[0]))

    def close(self) -> None:
        """Close the inlet."""
        self._inlet.close_stream()
