"""Failed log-ins kept in the database: one budget for the API and the dashboard.

- ``login_failures`` (account, count, last_at): consecutive failed log-ins of one account
  (the user name typed), read before any password is hashed by every process that checks
  passwords, so a lock-out earned through the API holds in the dashboard and survives a
  restart. A successful log-in deletes the row.

Runs on SQLite and PostgreSQL; starts empty.

Revision ID: 0006
Revises: 0005
Create Date: 2026-12-18 11:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0006"
down_revision: str | Sequence[str] | None = "0005"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    op.create_table(
        "login_failures",
        sa.Column("account", sa.String(length=128), nullable=False),
        sa.Column("count", sa.Integer(), nullable=False),
        sa.Column("last_at", sa.Float(), nullable=False),
        sa.PrimaryKeyConstraint("account", name=op.f("pk_login_failures")),
    )


def downgrade() -> None:
    """Downgrade schema."""
    op.drop_table("login_failures")
