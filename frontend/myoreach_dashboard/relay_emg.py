"""Every EMG sample the station's sensor sends, received over the relay, for a recording.

The dashboard's :class:`~myoreach_dashboard.relay_station.RelayStation` only needs the newest
EMG chunk for its plot (the relay keeps the latest ``emg`` frame for a dashboard and drops
older ones). A calibration recording needs all of them, so :class:`RelayEmgRecorder` is a
second relay peer, of role ``recorder`` (the relay's lossless queue: a slow reader slows the
link down instead of losing frames), subscribed to ``emg`` only, in its own thread. While
capturing it keeps each chunk's samples in order and counts the samples missing between
chunks (``first_index`` jumps: a restarted sensor).
"""

from __future__ import annotations

import threading
import time

import numpy as np
from numpy.typing import NDArray

from myoreach import protocol as p
from myoreach.channels import N_CHANNELS
from myoreach.live.peer import Peer
from myoreach_dashboard.peer_thread import PeerThread, PeerThreadError

#: Silence timeout the recorder asks the relay for [s] (not safety-critical).
RECORDER_TIMEOUT_S = 2.0


class RelayEmgError(RuntimeError):
    """The EMG recorder is not connected to the relay."""


class RelayEmgRecorder:
    """Lossless EMG capture from the relay (see module docstring).

    Args:
        url: relay URL.
        token: station token.
        name: peer name shown in presence notices.
    """

    def __init__(self, url: str, token: str, name: str = "calibration") -> None:
        self.url = url
        self._lock = threading.Lock()
        self._capturing = False
        self._chunks: list[NDArray[np.float32]] = []
        self._next_index: int | None = None
        self.fs: float | None = None
        self.sources: set[str] = set()
        self.first_index: int | None = None
        """Sensor index of the first captured sample."""
        self.lost = 0
        """Samples missing between captured chunks."""
        self.last_arrival = 0.0
        """``time.monotonic()`` of the last captured chunk."""
        self._peer = Peer(
            url, "recorder", token, name=name, subscribe=("emg",),
            timeout_s=RECORDER_TIMEOUT_S, lossless=True,
        )  # fmt: skip
        self._link = PeerThread(self._peer, self._receive, name="relay-emg")

    async def _receive(self) -> None:
        while True:
            msg = await self._peer.recv()
            if not isinstance(msg, p.EmgChunk) or msg.n_channels != N_CHANNELS:
                continue
            try:
                x = msg.samples().copy()
            except p.ProtocolError:
                continue
            with self._lock:
                if not self._capturing:
                    continue
                if self._next_index is None:
                    self.first_index = msg.first_index
                elif msg.first_index > self._next_index:
                    self.lost += msg.first_index - self._next_index
                self._next_index = msg.first_index + x.shape[0]
                self._chunks.append(x)
                self.fs = msg.fs
                self.sources.add(msg.source)
                self.last_arrival = time.monotonic()

    def wait_connected(self, timeout: float = 5.0) -> None:
        """Block until the link is up.

        Raises:
            RelayEmgError: not connected within ``timeout`` [s].
        """
        try:
            self._link.wait_connected(timeout, f"EMG recorder: relay at {self.url}")
        except PeerThreadError as exc:
            raise RelayEmgError(str(exc)) from None

    @property
    def connected(self) -> bool:
        """The link to the relay is up."""
        return self._peer.connected

    def start(self) -> None:
        """Start a new capture (forgets anything captured before)."""
        with self._lock:
            self._capturing = True
            self._chunks = []
            self._next_index = None
            self.first_index = None
            self.lost = 0
            self.sources = set()
            self.last_arrival = time.monotonic()

    def stop(self) -> None:
        """Stop capturing (what was not taken is dropped)."""
        with self._lock:
            self._capturing = False
            self._chunks = []

    def take(self) -> NDArray[np.float32]:
        """The samples captured since the last call, (n_samples, 11) float32 [V]."""
        with self._lock:
            chunks, self._chunks = self._chunks, []
        if not chunks:
            return np.zeros((0, N_CHANNELS), dtype=np.float32)
        return np.concatenate(chunks)

    def close(self) -> None:
        """Leave the relay and stop the thread (idempotent)."""
        self._link.close()

    def __enter__(self) -> RelayEmgRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
