"""SQLite connection settings and the schema's constraints."""

from __future__ import annotations

from datetime import date

import numpy as np
import pytest
from sqlalchemy import Engine, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from myoreach.storage import (
    SQLITE_BUSY_TIMEOUT_MS,
    AuditEntry,
    AuditLogImmutableError,
    Calibration,
    ClinicalScore,
    Patient,
    TrainingSession,
    Trial,
    User,
    make_emg_chunk,
)
from myoreach.storage.timeseries import EmgChunk


def test_sqlite_pragmas(engine: Engine) -> None:
    with engine.connect() as conn:
        assert conn.execute(text("PRAGMA journal_mode")).scalar() == "wal"
        assert conn.execute(text("PRAGMA foreign_keys")).scalar() == 1
        assert conn.execute(text("PRAGMA busy_timeout")).scalar() == SQLITE_BUSY_TIMEOUT_MS


def test_foreign_keys_enforced(db: Session) -> None:
    db.add(Calibration(patient_id=999, mvc=[1.0], channel_names=["a"], fs=2000.0))
    with pytest.raises(IntegrityError, match="FOREIGN KEY"):
        db.commit()


def test_delete_patient_cascades(db: Session) -> None:
    p = Patient(code="P001", age=30, sex="male")
    p.scores.append(ClinicalScore(instrument="FMA-UE", value=42.0, date=date(2026, 1, 5)))
    db.add(p)
    db.commit()
    db.delete(p)
    db.commit()
    assert db.query(ClinicalScore).count() == 0


def test_unique_patient_code(db: Session) -> None:
    db.add(Patient(code="P001"))
    db.commit()
    db.add(Patient(code="P001"))
    with pytest.raises(IntegrityError, match="UNIQUE"):
        db.commit()


@pytest.mark.parametrize(
    "obj",
    [
        Patient(code="X", sex="robot"),
        Patient(code="X", age=-1),
        Patient(code="X", height_cm=0.0),
        User(username="u", password_hash="h", role="superuser"),
    ],
)
def test_check_constraints(db: Session, obj: object) -> None:
    db.add(obj)
    with pytest.raises(IntegrityError, match="CHECK"):
        db.commit()


def _session(db: Session) -> TrainingSession:
    p = Patient(code="P1")
    db.add(p)
    db.flush()
    s = TrainingSession(patient_id=p.id, mode="open-loop", path="circle")
    db.add(s)
    db.commit()
    return s


def test_session_mode_checked(db: Session) -> None:
    s = _session(db)
    s.mode = "teleport"
    with pytest.raises(IntegrityError, match="CHECK"):
        db.commit()


def test_trial_index_unique_per_session(db: Session) -> None:
    s = _session(db)
    db.add_all(
        [
            Trial(session_id=s.id, index=0, path="circle"),
            Trial(session_id=s.id, index=0, path="circle"),
        ]
    )
    with pytest.raises(IntegrityError, match="UNIQUE"):
        db.commit()


def test_emg_chunk_owner_and_seq_constraints(db: Session) -> None:
    s = _session(db)
    x = np.zeros((4, 2), np.float32)
    db.add(make_emg_chunk(x, seq=0, t0=0.0, fs=2000.0, session_id=s.id))
    db.commit()
    db.add(make_emg_chunk(x, seq=0, t0=0.002, fs=2000.0, session_id=s.id))
    with pytest.raises(IntegrityError, match="UNIQUE"):
        db.commit()
    db.rollback()
    # Bypass the helper's own check: the database refuses an ownerless chunk too.
    db.add(EmgChunk(seq=1, t0=0.0, n_samples=4, n_channels=2, fs=2000.0, data=b"\0" * 32))
    with pytest.raises(IntegrityError, match="CHECK"):
        db.commit()


def test_audit_log_is_append_only(db: Session) -> None:
    e = AuditEntry(actor="admin", action="export", target="session/1", detail={"fmt": "csv"})
    db.add(e)
    db.commit()
    e.action = "nothing"
    with pytest.raises(AuditLogImmutableError):
        db.commit()
    db.rollback()
    db.delete(e)
    with pytest.raises(AuditLogImmutableError):
        db.commit()
    db.rollback()
    assert db.get(AuditEntry, e.id) is not None
    assert db.get(AuditEntry, e.id).action == "export"  # type: ignore[union-attr]
