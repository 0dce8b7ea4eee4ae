"""EMG chunk encoding and streaming iteration."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from sqlalchemy import Engine, event
from sqlalchemy.orm import Session

from myoreach.storage import (
    EmgChunkError,
    Patient,
    TrainingSession,
    decode_chunk,
    encode_chunk,
    iter_emg_chunks,
    make_emg_chunk,
)


def test_encode_is_float32_little_endian_row_major() -> None:
    x = np.array([[1.0, -2.5], [0.25, 3.0]], dtype=np.float64)
    raw = encode_chunk(x)
    # Independent reference: struct layout of four '<f' values, sample after sample.
    import struct

    assert raw == struct.pack("<4f", 1.0, -2.5, 0.25, 3.0)


def test_round_trip_exact() -> None:
    rng = np.random.default_rng(0)
    x = (rng.standard_normal((2000, 11)) * 1e-4).astype(np.float32)
    y = decode_chunk(encode_chunk(x), 2000, 11)
    assert y.dtype == np.float32 and y.shape == (2000, 11)
    assert np.array_equal(x.view(np.uint32), y.view(np.uint32))  # bit-exact
    y[0, 0] = 1.0  # decoded array is writable


@pytest.mark.parametrize(
    "bad", [np.zeros(5), np.zeros((0, 3)), np.array([[np.nan, 0.0]]), np.zeros((2, 2, 2))]
)
def test_encode_rejects(bad: np.ndarray) -> None:
    with pytest.raises(EmgChunkError):
        encode_chunk(bad)


def test_decode_rejects_wrong_length() -> None:
    with pytest.raises(EmgChunkError, match="expected 24"):
        decode_chunk(b"\0" * 20, 3, 2)


def test_make_chunk_needs_one_owner() -> None:
    x = np.zeros((2, 2))
    with pytest.raises(EmgChunkError, match="exactly one owner"):
        make_emg_chunk(x, seq=0, t0=0.0, fs=2000.0)
    with pytest.raises(EmgChunkError, match="exactly one owner"):
        make_emg_chunk(x, seq=0, t0=0.0, fs=2000.0, session_id=1, recording_id=1)
    with pytest.raises(EmgChunkError, match="fs"):
        make_emg_chunk(x, seq=0, t0=0.0, fs=0.0, session_id=1)


def test_streaming_in_order_in_batches(db: Session, engine: Engine) -> None:
    p = Patient(code="P1")
    db.add(p)
    db.flush()
    s = TrainingSession(patient_id=p.id, mode="closed-loop", path="sine1")
    db.add(s)
    db.flush()
    fs, n, ch, n_chunks = 2000.0, 100, 11, 23
    rng = np.random.default_rng(1)
    full = rng.standard_normal((n * n_chunks, ch)).astype(np.float32)
    # insert in shuffled order: iteration must still follow seq
    for k in rng.permutation(n_chunks):
        k = int(k)
        db.add(
            make_emg_chunk(full[k * n : (k + 1) * n], seq=k, t0=k * n / fs, fs=fs, session_id=s.id)
        )
    db.commit()

    selects: list[str] = []

    def _count(conn: Any, cursor: Any, statement: str, *args: Any) -> None:
        if "FROM emg_chunks" in statement:
            selects.append(statement)

    event.listen(engine, "before_cursor_execute", _count)
    try:
        blocks = list(iter_emg_chunks(db, session_id=s.id, batch=5))
    finally:
        event.remove(engine, "before_cursor_execute", _count)
    assert [b.seq for b in blocks] == list(range(n_chunks))
    assert [b.t0 for b in blocks] == [k * n / fs for k in range(n_chunks)]
    assert np.array_equal(np.concatenate([b.data for b in blocks]), full)
    assert len(selects) == 5 + 1  # ceil(23 / 5) pages, then one empty page
    assert all("LIMIT" in q for q in selects)
    assert list(iter_emg_chunks(db, session_id=s.id + 1)) == []


def test_iter_needs_one_owner(db: Session) -> None:
    with pytest.raises(EmgChunkError):
        next(iter_emg_chunks(db))
