"""Sessions keep the clinician's notes.

- ``sessions.notes`` (text, default ``''``): what the clinician noted about the session
  (how the patient felt, what was changed); sessions stored before have none.

Runs on SQLite (batch mode) and PostgreSQL.

Revision ID: 0008
Revises: 0007
Create Date: 2026-12-22 18:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0008"
down_revision: str | Sequence[str] | None = "0007"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("notes", sa.Text(), server_default=sa.text("''"), nullable=False)
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_column("notes")
