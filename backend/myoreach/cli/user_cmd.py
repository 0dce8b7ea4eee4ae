"""``myoreach user``: clinician and admin accounts (argon2-hashed passwords).

Every command goes through :mod:`myoreach.services.accounts` (the same rules and audit log
as the API and the dashboard); a change of password, role or active flag revokes the
account's tokens at once.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from typing import Annotated, NoReturn, TypeVar

import typer
from rich.console import Console
from rich.table import Table
from sqlalchemy import select
from sqlalchemy.orm import Session

from myoreach.cli.database import open_database

user_app = typer.Typer(help="Clinician and admin accounts.", no_args_is_help=True)
_console = Console(stderr=True)
T = TypeVar("T")

Username = Annotated[str, typer.Option("--username", help="Login name (3-64 of A-Z a-z 0-9 _.-)")]
Url = Annotated[str | None, typer.Option("--url", help="SQLAlchemy URL")]
PasswordStdin = Annotated[
    bool, typer.Option("--password-stdin", help="Read the password from standard input")
]


def _fail(message: str) -> NoReturn:
    _console.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=1)


def _password(password_stdin: bool) -> str:
    if not password_stdin:
        _fail("pass --password-stdin and pipe the password in")
    return sys.stdin.readline().rstrip("\r\n")


def _on_account(url: str | None, username: str, change: Callable[[Session, int], T]) -> T:
    """Run ``change(db, user_id)`` for the account ``username``; account errors exit 1."""
    from myoreach.services.accounts import AccountError
    from myoreach.storage import User

    with open_database(url) as db:
        user_id = db.scalar(select(User.id).where(User.username == username))
        if user_id is None:
            _fail(f"no account {username!r}")
        try:
            return change(db, user_id)
        except AccountError as exc:
            _fail(str(exc))


@user_app.command("create")
def create(
    username: Username,
    role: Annotated[str, typer.Option("--role", help="clinician or admin")] = "clinician",
    password_stdin: PasswordStdin = False,
    url: Url = None,
) -> None:
    """Create an account. The password is read from stdin (never from the command line)."""
    from myoreach.services.access_settings import AccessSettings
    from myoreach.services.accounts import AccountError, create_account

    password = _password(password_stdin)
    with open_database(url) as db:
        try:
            create_account(db, AccessSettings().passwords(), username, role, password, "cli")
        except AccountError as exc:
            _fail(str(exc))
    typer.echo(f"created {role} {username}")


@user_app.command("list")
def list_users(url: Url = None) -> None:
    """Every account: id, name, role, active."""
    from myoreach.services.accounts import list_accounts

    table = Table("id", "username", "role", "active", "created (UTC)")
    with open_database(url) as db:
        for u in list_accounts(db):
            table.add_row(str(u.id), u.username, u.role, "yes" if u.active else "no",
                          f"{u.created_at:%Y-%m-%d %H:%M}")  # fmt: skip
    Console().print(table)


@user_app.command("set-role")
def set_role(
    username: Username,
    role: Annotated[str, typer.Option("--role", help="clinician or admin")],
    url: Url = None,
) -> None:
    """Change an account's role (its tokens are revoked)."""
    from myoreach.services.accounts import update_account

    _on_account(url, username, lambda db, uid: update_account(db, uid, "cli", role=role))
    typer.echo(f"{username} is now {role}")


@user_app.command("deactivate")
def deactivate(username: Username, url: Url = None) -> None:
    """Stop an account from logging in (its tokens are revoked; its records stay)."""
    from myoreach.services.accounts import update_account

    _on_account(url, username, lambda db, uid: update_account(db, uid, "cli", active=False))
    typer.echo(f"deactivated {username}")


@user_app.command("activate")
def activate(username: Username, url: Url = None) -> None:
    """Let a deactivated account log in again."""
    from myoreach.services.accounts import update_account

    _on_account(url, username, lambda db, uid: update_account(db, uid, "cli", active=True))
    typer.echo(f"activated {username}")


@user_app.command("reset-password")
def reset_password(
    username: Username, password_stdin: PasswordStdin = False, url: Url = None
) -> None:
    """Set a new password (read from stdin); the account's tokens are revoked."""
    from myoreach.services.access_settings import AccessSettings
    from myoreach.services.accounts import set_password

    password = _password(password_stdin)
    pw = AccessSettings().passwords()
    _on_account(
        url, username, lambda db, uid: set_password(db, pw, uid, password, "cli", own=False)
    )
    typer.echo(f"new password set for {username}")


@user_app.command("revoke")
def revoke(username: Username, url: Url = None) -> None:
    """Revoke every token of the account now."""
    from myoreach.services.accounts import revoke_tokens

    _on_account(
        url, username, lambda db, uid: revoke_tokens(db, uid, "cli", "revoked from the CLI")
    )
    typer.echo(f"revoked the tokens of {username}")


def register(app: typer.Typer) -> None:
    """Add ``myoreach user`` to ``app``."""
    app.add_typer(user_app, name="user")
