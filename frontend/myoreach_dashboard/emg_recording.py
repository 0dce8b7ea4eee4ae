"""Raw EMG of the dashboard's own sessions, stored as the live recorder stores it.

In the in-process modes (``sim``, ``kinematic``) the EMG of a session is the virtual
patient's, synthesised by the runner each control period; nothing else records it. The
control thread hands each period's chunk to :meth:`SessionEmgRecorder.push` (cheap, under a
lock); the UI thread calls :meth:`SessionEmgRecorder.flush`, which writes whole blocks of
:data:`BLOCK_SAMPLES` to the ``emg_chunks`` table (and the rest when the session changes or
:meth:`SessionEmgRecorder.close` is called), so the session's EDF+ export has its EMG.
In relay mode the station's recorder stores the EMG and this class is not used.
"""

from __future__ import annotations

import threading

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.exc import SQLAlchemyError

from myoreach.channels import EMG_FS
from myoreach_dashboard.records import PatientRecords, RecordError

#: Samples per stored block (1 s at 2000 Hz).
BLOCK_SAMPLES = int(EMG_FS)


class SessionEmgRecorder:
    """Collects the EMG chunks of the running session and writes them in blocks.

    Args:
        records: the patient store.
        fs: sampling rate of the chunks [Hz].
        block_samples: samples per stored block.
    """

    def __init__(
        self, records: PatientRecords, fs: float = EMG_FS, block_samples: int = BLOCK_SAMPLES
    ) -> None:
        if block_samples < 1:
            raise ValueError(f"block_samples must be >= 1, got {block_samples}")
        self.records = records
        self.fs = fs
        self.block_samples = block_samples
        self._lock = threading.Lock()
        self._write_lock = threading.Lock()
        self._pending: list[tuple[int, NDArray[np.float32]]] = []
        self._session: int | None = None
        self._buffer: list[NDArray[np.float32]] = []
        self._buffered = 0
        self._seq = 0
        self._written = 0  # samples of the session written or buffered before the buffer
        self.errors: list[str] = []

    def push(self, session_id: int, chunk: NDArray[np.float32]) -> None:
        """Queue one chunk (n_samples, n_channels) [V] of session ``session_id``."""
        if chunk.shape[0] == 0:
            return
        with self._lock:
            self._pending.append((session_id, chunk.astype(np.float32, copy=True)))

    def flush(self) -> int:
        """Write every full block queued so far; returns the blocks written."""
        return self._drain(final=False)

    def close(self) -> int:
        """Write everything queued, the partial last block too; returns the blocks written."""
        return self._drain(final=True)

    def _drain(self, final: bool) -> int:
        with self._lock:
            pending, self._pending = self._pending, []
        written = 0
        with self._write_lock:
            for sid, chunk in pending:
                if sid != self._session:
                    written += self._write_buffer(everything=True)
                    self._session, self._seq, self._written = sid, 0, 0
                self._buffer.append(chunk)
                self._buffered += chunk.shape[0]
            written += self._write_buffer(everything=final)
        return written

    def _write_buffer(self, everything: bool) -> int:
        if self._session is None or not self._buffered:
            return 0
        data = np.concatenate(self._buffer)
        n_blocks = data.shape[0] // self.block_samples
        ends = [(k + 1) * self.block_samples for k in range(n_blocks)]
        if everything and data.shape[0] % self.block_samples:
            ends.append(data.shape[0])
        start = 0
        for end in ends:
            try:
                self.records.add_emg_chunk(
                    self._session,
                    self._seq,
                    self._written / self.fs,
                    self.fs,
                    data[start:end],
                )
            except (RecordError, SQLAlchemyError) as e:  # the session goes on; gap reported
                self.errors.append(f"EMG block {self._seq} of session {self._session}: {e!r}")
            self._seq += 1
            self._written += end - start
            start = end
        rest = data[start:]
        self._buffer = [rest] if rest.shape[0] else []
        self._buffered = rest.shape[0]
        return len(ends)
