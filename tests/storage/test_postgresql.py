"""The same Alembic migration on a real PostgreSQL server: up, models agree, data, down."""

from __future__ import annotations

from collections.abc import Iterator

import numpy as np
import pytest
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from sqlalchemy import inspect, select
from sqlalchemy.exc import IntegrityError

from myoreach.storage import (
    Base,
    Patient,
    TrainingSession,
    User,
    current_revision,
    downgrade_database,
    iter_emg_chunks,
    make_emg_chunk,
    make_engine,
    make_session_factory,
    upgrade_database,
)

from .postgres_server import postgres_server
from .test_migrations import EXPECTED_TABLES


@pytest.fixture(scope="module")
def pg_url() -> Iterator[str]:
    with postgres_server() as url:
        yield url


def test_migration_up_agrees_with_models_and_down_to_base(pg_url: str) -> None:
    upgrade_database(pg_url)
    eng = make_engine(pg_url)
    try:
        assert set(inspect(eng).get_table_names()) == EXPECTED_TABLES | {"alembic_version"}
        with eng.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            assert compare_metadata(ctx, Base.metadata) == []
    finally:
        eng.dispose()
    downgrade_database(pg_url, "base")
    assert current_revision(pg_url) is None
    eng = make_engine(pg_url)
    try:
        assert set(inspect(eng).get_table_names()) == {"alembic_version"}
    finally:
        eng.dispose()


def test_emg_chunks_and_constraints_on_postgresql(pg_url: str) -> None:
    upgrade_database(pg_url)
    eng = make_engine(pg_url)
    try:
        with make_session_factory(eng)() as db:
            user = User(username="dr_pg", password_hash="x", role="clinician")
            patient = Patient(code="PG-1")
            db.add_all([user, patient])
            db.flush()
            session = TrainingSession(
                patient_id=patient.id, clinician_id=user.id, mode="open-loop", path="circle"
            )
            db.add(session)
            db.flush()
            rng = np.random.default_rng(1)
            chunks = [rng.normal(0, 1e-4, (100, 11)).astype(np.float32) for _ in range(3)]
            for seq, x in enumerate(chunks):
                db.add(make_emg_chunk(x, seq=seq, t0=seq * 0.05, fs=2000.0, session_id=session.id))
            db.commit()
            back = [c.data for c in iter_emg_chunks(db, session_id=session.id, batch=2)]
            assert len(back) == 3
            for got, want in zip(back, chunks, strict=True):
                np.testing.assert_array_equal(got, want)
            assert db.scalar(select(Patient.code)) == "PG-1"
            db.add(Patient(code="PG-1"))  # unique pseudonymous code
            with pytest.raises(IntegrityError):
                db.commit()
    finally:
        eng.dispose()
    downgrade_database(pg_url, "base")
