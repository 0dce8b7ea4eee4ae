"""``myoreach user create``: clinician and admin accounts (argon2-hashed passwords)."""

from __future__ import annotations

import re
import sys
from typing import Annotated

import typer
from rich.console import Console

user_app = typer.Typer(help="Clinician and admin accounts.", no_args_is_help=True)
_console = Console(stderr=True)

MIN_PASSWORD_LEN = 10
_USERNAME = re.compile(r"^[A-Za-z0-9_.-]{3,64}$")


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
    from sqlalchemy import select

    from myoreach.api.security import Passwords
    from myoreach.api.settings import ApiSettings
    from myoreach.storage import (
        USER_ROLES,
        User,
        make_engine,
        make_session_factory,
        upgrade_database,
    )

    def fail(message: str) -> None:
        _console.print(f"[red]error:[/red] {message}")
        raise typer.Exit(code=1)

    if role not in USER_ROLES:
        fail(f"role must be one of {', '.join(USER_ROLES)}, got {role!r}")
    if not _USERNAME.match(username):
        fail("username must be 3-64 characters of letters, digits, '_', '.', '-'")
    if not password_stdin:
        fail("pass --password-stdin and pipe the password in")
    password = sys.stdin.readline().rstrip("\r\n")
    if len(password) < MIN_PASSWORD_LEN:
        fail(f"password must have at least {MIN_PASSWORD_LEN} characters")
    settings = ApiSettings()
    if url is None:
        if settings.database_url.startswith("sqlite"):
            settings.ensure_data_dir()
        url = settings.database_url
    passwords = Passwords(
        settings.argon2_time_cost, settings.argon2_memory_kib, settings.argon2_parallelism
    )
    upgrade_database(url)
    engine = make_engine(url)
    try:
        with make_session_factory(engine)() as db:
            if db.scalar(select(User).where(User.username == username)) is not None:
                fail(f"user {username!r} already exists")
            db.add(User(username=username, password_hash=passwords.hash(password), role=role))
            db.commit()
    finally:
        engine.dispose()
    typer.echo(f"created {role} {username}")


def register(app: typer.Typer) -> None:
    """Add ``myoreach user`` to ``app``."""
    app.add_typer(user_app, name="user")
