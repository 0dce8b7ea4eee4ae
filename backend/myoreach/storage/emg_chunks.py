"""Raw EMG in the database: encode/decode chunks and stream a session's EMG in order.

A chunk is an ``(n_samples, n_channels)`` float32 array [V] stored as little-endian bytes,
row-major. :func:`iter_emg_chunks` pages through the chunks of one owner by ``seq`` (keyset
pagination, ``batch`` chunks per query), so memory stays bounded by one batch whatever the
length of the session.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt
from sqlalchemy import select
from sqlalchemy.orm import Session

from myoreach.storage.timeseries import EmgChunk

_DTYPE = np.dtype("<f4")


class EmgChunkError(ValueError):
    """An EMG chunk has a bad shape, bad values, or bytes that do not match its shape."""


@dataclass(frozen=True)
class EmgBlock:
    """One decoded chunk: ``data`` (n_samples, n_channels) float32 [V], first sample at ``t0``
    [s], sampled at ``fs`` [Hz]."""

    seq: int
    t0: float
    fs: float
    data: npt.NDArray[np.float32]


def encode_chunk(data: npt.ArrayLike) -> bytes:
    """Encode an ``(n_samples, n_channels)`` array as float32 little-endian bytes, row-major.

    Raises:
        EmgChunkError: if ``data`` is not 2-D, is empty, or holds NaN/inf.
    """
    arr = np.asarray(data)
    if arr.ndim != 2 or arr.shape[0] == 0 or arr.shape[1] == 0:
        raise EmgChunkError(f"EMG chunk must be non-empty (n_samples, n_channels), got {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=_DTYPE)
    if not np.all(np.isfinite(arr)):
        raise EmgChunkError("EMG chunk contains NaN or inf")
    return arr.tobytes(order="C")


def decode_chunk(raw: bytes, n_samples: int, n_channels: int) -> npt.NDArray[np.float32]:
    """Decode bytes from :func:`encode_chunk` into a writable (n_samples, n_channels) float32.

    Raises:
        EmgChunkError: if the byte count does not match the shape.
    """
    expected = n_samples * n_channels * _DTYPE.itemsize
    if len(raw) != expected:
        raise EmgChunkError(
            f"chunk has {len(raw)} bytes, expected {expected} for ({n_samples}, {n_channels})"
        )
    arr = np.frombuffer(raw, dtype=_DTYPE).reshape(n_samples, n_channels)
    return arr.astype(np.float32, copy=True)


def make_emg_chunk(
    data: npt.ArrayLike,
    *,
    seq: int,
    t0: float,
    fs: float,
    session_id: int | None = None,
    recording_id: int | None = None,
) -> EmgChunk:
    """Build an :class:`EmgChunk` row (not yet added) owned by a session or a recording.

    Args:
        data: (n_samples, n_channels) EMG [V].
        seq: position of the chunk among its owner's chunks, from 0.
        t0: time of the first sample [s].
        fs: sampling rate [Hz].

    Raises:
        EmgChunkError: bad data, ``fs <= 0``, or not exactly one owner.
    """
    if (session_id is None) == (recording_id is None):
        raise EmgChunkError("an EMG chunk needs exactly one owner: session_id or recording_id")
    if not fs > 0:
        raise EmgChunkError(f"fs must be positive, got {fs}")
    arr = np.asarray(data)
    raw = encode_chunk(arr)
    return EmgChunk(
        session_id=session_id,
        recording_id=recording_id,
        seq=seq,
        t0=float(t0),
        n_samples=int(arr.shape[0]),
        n_channels=int(arr.shape[1]),
        fs=float(fs),
        data=raw,
    )


def iter_emg_chunks(
    db: Session,
    *,
    session_id: int | None = None,
    recording_id: int | None = None,
    batch: int = 16,
) -> Iterator[EmgBlock]:
    """Yield the EMG chunks of one owner in ``seq`` order, ``batch`` chunks per query.

    Only one batch of chunks is held at a time. Rows are expunged after decoding so the
    session's identity map does not grow.
    """
    if (session_id is None) == (recording_id is None):
        raise EmgChunkError("give exactly one of session_id or recording_id")
    if batch < 1:
        raise EmgChunkError(f"batch must be >= 1, got {batch}")
    owner = (
        EmgChunk.session_id == session_id
        if session_id is not None
        else EmgChunk.recording_id == recording_id
    )
    last_seq = -1
    while True:
        rows = db.execute(
            select(
                EmgChunk.seq,
                EmgChunk.t0,
                EmgChunk.fs,
                EmgChunk.n_samples,
                EmgChunk.n_channels,
                EmgChunk.data,
            )
            .where(owner, EmgChunk.seq > last_seq)
            .order_by(EmgChunk.seq)
            .limit(batch)
        ).all()
        if not rows:
            return
        for seq, t0, fs, n, ch, raw in rows:
            yield EmgBlock(seq=seq, t0=t0, fs=fs, data=decode_chunk(raw, n, ch))
            last_seq = seq
        del rows
