"""``myoreach db ...``: database migrations (upgrade, downgrade, current revision)."""

from __future__ import annotations

from typing import Annotated

import typer
from rich.console import Console

from myoreach.settings import Settings

db_app = typer.Typer(help="Database schema: run Alembic migrations.", no_args_is_help=True)
_console = Console(stderr=True)

UrlOption = Annotated[
    str | None,
    typer.Option("--url", help="SQLAlchemy URL (default: MYOREACH_DATABASE_URL or data_dir)."),
]


def _db_errors() -> tuple[type[Exception], ...]:
    from alembic.util.exc import CommandError
    from sqlalchemy.exc import ArgumentError, SQLAlchemyError

    return (CommandError, SQLAlchemyError, ArgumentError, OSError, ValueError)


_DB_ERRORS = _db_errors()


def _resolve_url(url: str | None) -> str:
    if url:
        return url
    settings = Settings()
    if settings.database_url.startswith("sqlite"):
        settings.ensure_data_dir()
    return settings.database_url


def _fail(exc: Exception) -> None:
    _console.print(f"[red]error:[/red] {type(exc).__name__}: {exc}")
    raise typer.Exit(code=1)


@db_app.command("upgrade")
def upgrade(revision: str = "head", url: UrlOption = None) -> None:
    """Migrate the database up to REVISION (default: the latest)."""
    from myoreach.storage.db import current_revision, upgrade_database

    target = _resolve_url(url)
    try:
        upgrade_database(target, revision)
        typer.echo(f"database at revision {current_revision(target)}")
    except _DB_ERRORS as exc:
        _fail(exc)


@db_app.command("downgrade")
def downgrade(revision: str, url: UrlOption = None) -> None:
    """Migrate the database down to REVISION ("base" drops every table)."""
    from myoreach.storage.db import current_revision, downgrade_database

    target = _resolve_url(url)
    try:
        downgrade_database(target, revision)
        typer.echo(f"database at revision {current_revision(target) or 'base'}")
    except _DB_ERRORS as exc:
        _fail(exc)


@db_app.command("current")
def current(url: UrlOption = None) -> None:
    """Print the revision the database is at ("base" if never migrated)."""
    from myoreach.storage.db import current_revision

    try:
        typer.echo(current_revision(_resolve_url(url)) or "base")
    except _DB_ERRORS as exc:
        _fail(exc)


def register(app: typer.Typer) -> None:
    """Add ``myoreach db``, and the ``user`` and ``api`` commands of the same owner."""
    from myoreach.cli import api_cmd, user_cmd
    from myoreach.cli.bench import bench_app
    from myoreach.cli.export_bench import bench_export

    app.add_typer(db_app, name="db")
    user_cmd.register(app)
    api_cmd.register(app)
    bench_app.command("export")(bench_export)
