"""``myoreach user create``: clinician and admin accounts (argon2-hashed passwords)."""

from __future__ import annotations

import sys
from typing import Annotated

import typer
from rich.console import Console

user_app = typer.Typer(help="Clinician and admin accounts.", no_args_is_help=True)
_console = Console(stderr=True)


@user_app.command("create")
def create(
    username: Annotated[
        str, typer.Option("--username", help="Login name (3-64 of A-Z a-z 0-9 _.-)")
    ],
    role: Annotated[str, typer.Option("--role", help="clinician or admin")] = "clinician",
    password_stdin: Annotated[
        bool, typer.Option("--password-stdin", help="Read the password from standard input")
    ] = False,
    url: Annotated[str | None, typer.Option("--url", help="SQLAlchemy URL")] = None,
) -> None:
    """Create an account. The password is read from stdin (never from the command line)."""
    from myoreach.api.accounts import AccountError, create_account, passwords_for
    from myoreach.api.settings import ApiSettings
    from myoreach.storage import make_engine, make_session_factory, upgrade_database

    def fail(message: str) -> None:
        _console.print(f"[red]error:[/red] {message}")
        raise typer.Exit(code=1)

    if not password_stdin:
        fail("pass --password-stdin and pipe the password in")
    password = sys.stdin.readline().rstrip("\r\n")
    settings = ApiSettings()
    if url is None:
        if settings.database_url.startswith("sqlite"):
            settings.ensure_data_dir()
        url = settings.database_url
    upgrade_database(url)
    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as db:
            create_account(db, passwords_for(settings), username, role, password, actor="cli")
    except AccountError as exc:
        fail(str(exc))
    finally:
        engine.dispose()
    typer.echo(f"created {role} {username}")


def register(app: typer.Typer) -> None:
    """Add ``myoreach user`` to ``app``."""
    app.add_typer(user_app, name="user")
