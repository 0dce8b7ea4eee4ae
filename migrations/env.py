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
    """Run the migrations on a live connection."""
    engine = make_engine(_url())
    try:
        with engine.connect() as connection:
            context.configure(
                connection=connection,
                target_metadata=target_metadata,
                render_as_batch=True,
                compare_type=True,
            )
            with context.begin_transaction():
                context.run_migrations()
    finally:
        engine.dispose()


if context.is_offline_mode():
    run_migrations_offline()
else:
    run_migrations_online()
