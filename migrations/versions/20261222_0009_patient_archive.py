"""Patients can be archived (and restored).

- ``patients.archived_at`` (nullable, UTC): when the patient was archived; ``NULL``: active.
- ``patients.archived_by`` (default ``''``): the account that archived it.

An archived patient keeps every record; it is listed only on request and gets no new
session or treatment plan until restored. Runs on SQLite (batch mode) and PostgreSQL;
patients stored before are active.

Revision ID: 0009
Revises: 0008
Create Date: 2026-12-22 19:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0009"
down_revision: str | Sequence[str] | None = "0008"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    with op.batch_alter_table("patients", schema=None) as batch_op:
        batch_op.add_column(sa.Column("archived_at", sa.DateTime(timezone=True), nullable=True))
        batch_op.add_column(
            sa.Column(
                "archived_by", sa.String(length=64), server_default=sa.text("''"), nullable=False
            )
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("patients", schema=None) as batch_op:
        batch_op.drop_column("archived_by")
        batch_op.drop_column("archived_at")
