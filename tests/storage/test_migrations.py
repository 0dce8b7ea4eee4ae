"""Alembic migrations: up, down, agreement with the models, PostgreSQL SQL."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

from alembic import command
from alembic.autogenerate import compare_metadata
from alembic.runtime.migration import MigrationContext
from alembic.script import ScriptDirectory
from sqlalchemy import inspect, select, text
from typer.testing import CliRunner

from myoreach.cli.main import app
from myoreach.storage import (
    Base,
    Calibration,
    alembic_config,
    current_revision,
    downgrade_database,
    make_engine,
    make_session_factory,
    upgrade_database,
)

EXPECTED_TABLES = {
    "users",
    "patients",
    "patient_clinicians",
    "login_failures",
    "clinical_scores",
    "consents",
    "calibrations",
    "recordings",
    "classifier_models",
    "sessions",
    "trials",
    "trial_metrics",
    "treatment_plans",
    "robot_samples",
    "intents",
    "session_events",
    "emg_chunks",
    "audit_log",
}


def _tables(url: str) -> set[str]:
    eng = make_engine(url)
    try:
        return set(inspect(eng).get_table_names())
    finally:
        eng.dispose()


def test_upgrade_then_downgrade_to_base(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'm.db'}"
    head = ScriptDirectory.from_config(alembic_config(url)).get_current_head()
    assert current_revision(url) is None
    upgrade_database(url)
    assert current_revision(url) == head
    assert _tables(url) == EXPECTED_TABLES | {"alembic_version"}
    downgrade_database(url, "base")
    assert current_revision(url) is None
    assert _tables(url) == {"alembic_version"}
    upgrade_database(url)  # and up again on the same file
    assert _tables(url) == EXPECTED_TABLES | {"alembic_version"}


def test_models_and_migration_agree(db_url: str) -> None:
    eng = make_engine(db_url)
    try:
        with eng.connect() as conn:
            ctx = MigrationContext.configure(conn, opts={"compare_type": True})
            diff = compare_metadata(ctx, Base.metadata)
    finally:
        eng.dispose()
    assert diff == []


def test_migration_renders_for_postgresql() -> None:
    cfg = alembic_config("postgresql://user@localhost/myoreach")
    out = io.StringIO()
    cfg.output_buffer = out
    with contextlib.redirect_stdout(out):
        command.upgrade(cfg, "head", sql=True)
    sql = out.getvalue()
    assert sql.count("CREATE TABLE") == len(EXPECTED_TABLES) + 1  # + alembic_version
    assert "BYTEA" in sql  # LargeBinary
    assert "TIMESTAMP WITH TIME ZONE" in sql
    assert "CONSTRAINT ck_emg_chunks_exactly_one_owner" in sql
    assert "AUTOINCREMENT" not in sql.upper()


def test_every_constraint_is_named() -> None:
    for table in Base.metadata.tables.values():
        for constraint in table.constraints:
            assert constraint.name, f"unnamed constraint on {table.name}: {constraint}"
        for index in table.indexes:
            assert index.name


def test_cli_upgrade_current_downgrade(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'cli.db'}"
    runner = CliRunner()
    r = runner.invoke(app, ["db", "current", "--url", url])
    assert r.exit_code == 0 and r.stdout.strip() == "base"
    r = runner.invoke(app, ["db", "upgrade", "--url", url])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, ["db", "current", "--url", url])
    assert r.stdout.strip() == current_revision(url) and r.stdout.strip() != "base"
    r = runner.invoke(app, ["db", "downgrade", "no-such-rev", "--url", url])
    assert r.exit_code == 1
    assert "no-such-rev" in r.output and "Traceback" not in r.output
    assert current_revision(url) is not None  # bad input changed nothing
    r = runner.invoke(app, ["db", "downgrade", "base", "--url", url])
    assert r.exit_code == 0 and current_revision(url) is None


def test_0002_keeps_calibrations_and_marks_them_measured(tmp_path: Path) -> None:
    """A calibration stored under 0001 survives 0002 with no estimated channel; 0002's column
    round-trips; going back to 0001 keeps the row."""
    url = f"sqlite:///{tmp_path / 'm2.db'}"
    upgrade_database(url, "0001")
    eng = make_engine(url)
    try:
        with eng.begin() as conn:
            conn.execute(
                text(
                    "INSERT INTO patients (code, sex, affected_side, diagnosis, notes, created_at)"
                    " VALUES ('P-OLD', 'unknown', 'none', '', '', '2026-12-01 10:00:00')"
                )
            )
            conn.execute(
                text(
                    "INSERT INTO calibrations (patient_id, mvc, channel_names, fs, created_at)"
                    " VALUES (1, '[0.0004, 0.0005]', '[\"a\", \"b\"]', 2000.0,"
                    " '2026-12-01 10:05:00')"
                )
            )
    finally:
        eng.dispose()
    upgrade_database(url)
    eng = make_engine(url)
    factory = make_session_factory(eng)
    with factory() as db:
        old = db.scalars(select(Calibration)).one()
        assert (old.mvc, old.channel_names, old.estimated_channels) == (
            [0.0004, 0.0005],
            ["a", "b"],
            [],
        )
        db.add(
            Calibration(
                patient_id=1, mvc=[1e-4, 2e-4], channel_names=["a", "b"], fs=2000.0,
                estimated_channels=["b"],
            )
        )  # fmt: skip
        db.commit()
    with factory() as db:
        new = db.scalars(select(Calibration).order_by(Calibration.id.desc())).first()
        assert new is not None and new.estimated_channels == ["b"]
    eng.dispose()
    downgrade_database(url, "0001")
    eng = make_engine(url)
    try:
        with eng.connect() as conn:
            rows = conn.execute(text("SELECT mvc FROM calibrations ORDER BY id")).all()
            cols = {c["name"] for c in inspect(conn).get_columns("calibrations")}
    finally:
        eng.dispose()
    assert len(rows) == 2 and "estimated_channels" not in cols


def test_upgrading_a_stations_database_keeps_every_session_and_its_children(
    tmp_path: Path,
) -> None:
    """A database at 0006 with a patient, a calibration, a session, a pass with metrics,
    robot samples and an event upgrades to the head and back to 0006 without losing a row.
    On SQLite, batch mode rebuilds ``sessions`` (0007 adds a foreign key) and ``patients``;
    with foreign keys on, dropping the old table cascaded to the rows below it."""
    url = f"sqlite:///{tmp_path / 'station.db'}"
    upgrade_database(url, "0006")
    rows = [
        "INSERT INTO patients (code, sex, affected_side, diagnosis, notes, created_at)"
        " VALUES ('P-OLD', 'unknown', 'none', '', '', '2026-12-01 10:00:00')",
        "INSERT INTO calibrations (patient_id, mvc, channel_names, fs, estimated_channels,"
        " created_at) VALUES (1, '[0.0004]', '[\"a\"]', 2000.0, '[]', '2026-12-01 10:05:00')",
        "INSERT INTO sessions (patient_id, mode, path, status, station, planned_passes,"
        " end_reason, created_at) VALUES (1, 'closed-loop', 'circle', 'completed', '{}', 1, '',"
        " '2026-12-01 10:10:00')",
        "INSERT INTO trials (session_id, trial_index, path, status, end_reason)"
        " VALUES (1, 0, 'circle', 'completed', '')",
        "INSERT INTO trial_metrics (trial_id, smoothness, range_deviation, normalized_path_length,"
        " sparc, n_speed_peaks, movement_time, mean_speed, max_speed, extra)"
        " VALUES (1, 0.5, 0.9, 1.1, -3.0, 4, 10.0, 0.05, 0.1, '{}')",
        *(
            "INSERT INTO robot_samples (session_id, t, x, y, vx, vy, fx, fy, intent, safety_state)"
            f" VALUES (1, {k / 60}, 0.1, 0.2, 0, 0, 0, 0, 0, 'ok')"
            for k in range(3)
        ),
        "INSERT INTO session_events (session_id, t, kind, payload, created_at)"
        " VALUES (1, 0.0, 'started', '{}', '2026-12-01 10:10:00')",
    ]
    eng = make_engine(url)
    try:
        with eng.begin() as conn:
            for sql in rows:
                conn.execute(text(sql))
    finally:
        eng.dispose()
    counted = ("patients", "calibrations", "sessions", "trials", "trial_metrics",
               "robot_samples", "session_events")  # fmt: skip

    def counts() -> dict[str, int]:
        e = make_engine(url)
        try:
            with e.connect() as conn:
                return {t: conn.execute(text(f"SELECT count(*) FROM {t}")).scalar_one()
                        for t in counted}  # fmt: skip
        finally:
            e.dispose()

    before = {"patients": 1, "calibrations": 1, "sessions": 1, "trials": 1, "trial_metrics": 1,
              "robot_samples": 3, "session_events": 1}  # fmt: skip
    assert counts() == before
    upgrade_database(url)
    assert counts() == before
    e = make_engine(url)
    try:
        with e.connect() as conn:
            plan, notes = conn.execute(text("SELECT plan_id, notes FROM sessions")).one()
            assert (plan, notes) == (None, "")
            fks = conn.execute(text("PRAGMA foreign_keys")).scalar_one()
            assert fks == 1  # the station's connections still enforce them
    finally:
        e.dispose()
    downgrade_database(url, "0006")
    assert counts() == before
