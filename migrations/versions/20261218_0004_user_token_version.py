"""Accounts keep a token version: raising it revokes every token issued to the account.

- ``users.token_version`` (default 0): written into each access token as ``ver``; a token
  whose ``ver`` differs from the account's is refused (log-out, password change,
  deactivation and role change raise it).

Runs on SQLite (batch mode) and PostgreSQL; accounts stored before start at version 0
(tokens issued before this revision name the account by user name and are refused anyway).

Revision ID: 0004
Revises: 0003
Create Date: 2026-12-18 08:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0004"
down_revision: str | Sequence[str] | None = "0003"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("token_version", sa.Integer(), server_default=sa.text("0"), nullable=False)
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("users", schema=None) as batch_op:
        batch_op.drop_column("token_version")
