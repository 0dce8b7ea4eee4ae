"""Alembic environment of MyoReach.

The URL comes from ``config.attributes["url"]`` (set by ``myoreach.storage.db``), else from
``-x url=...`` on the alembic command line, else from :class:`myoreach.settings.Settings`.
Batch mode is on so ALTERs work on SQLite; the same migrations run on PostgreSQL.
"""

from __future__ import annotations

from alembic import context

from myoreach.settings import Settings
from myoreach.storage import Base
from myoreach.storage.db import make_engine

config = context.config
target_metadata = Base.metadata


def _url() -> str:
    url = config.attributes.get("url") or context.get_x_argument(as_dictionary=True).get("url")
    if url:
        return str(url)
    settings = Settings()
    if settings.database_url.startswith("sqlite"):
        settings.ensure_data_dir()
    return settings.database_url


def run_migrations_offline() -> None:
    """Emit SQL to stdout instead of running it."""
    context.configure(
        url=_url(),
        target_metadata=target_metadata,
        literal_binds=True,
        render_as_batch=True,
        dialect_opts={"paramstyle": "named"},
    )
    with context.begin_transaction():
        context.run_migrations()


def run_migrations_online() -> None:
    """Run the migrations on a live connection.

    On SQLite, foreign keys are off while the migrations run: batch mode rebuilds a table it
    cannot ALTER (a new foreign key, a changed constraint) by copying it and dropping the
    old one, and with foreign keys on, dropping ``patients`` or ``sessions`` would cascade
    to every calibration, pass and sample that refers to them. The pragma only takes effect
    outside a transaction, so it is set before the migrations' transaction begins; after
    it, ``PRAGMA foreign_key_check`` must find no dangling reference.
    """
    engine = make_engine(_url())
    try:
        with engine.connect() as connection:
            sqlite = connection.dialect.name == "sqlite"
            if sqlite:
                connection.exec_driver_sql("PRAGMA foreign_keys=OFF")
                connection.commit()
            context.configure(
                connection=connection,
                target_metadata=target_metadata,
                render_as_batch=True,
                compare_type=True,
            )
            with context.begin_transaction():
                context.run_migrations()
            if sqlite:
                connection.commit()
                dangling = connection.exec_driver_sql("PRAGMA foreign_key_check").all()
                connection.exec_driver_sql("PRAGMA foreign_keys=ON")
                connection.commit()
                if dangling:
                    raise RuntimeError(f"the migration left dangling references: {dangling[:5]}")
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
