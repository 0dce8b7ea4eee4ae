"""The station's database for a CLI command: the configured URL (``MYOREACH_DATABASE_URL``,
default the SQLite file in the data directory) or ``--url``, migrated to the newest schema."""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

from sqlalchemy.orm import Session


@contextmanager
def open_database(url: str | None) -> Iterator[Session]:
    """An open database session on ``url`` (None: the settings' URL); the engine is disposed
    on exit."""
    from myoreach.settings import Settings
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    settings = Settings()
    if url is None:
        if settings.database_url.startswith("sqlite"):
            settings.ensure_data_dir()
        url = settings.database_url
    upgrade_database(url)
    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as db:
            yield db
    finally:
        engine.dispose()
