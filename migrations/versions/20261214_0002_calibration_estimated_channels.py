"""Calibrations say which channels' MVC was estimated rather than measured.

Adds ``calibrations.estimated_channels`` (JSON list of channel names, default ``[]``: rows
stored before it count as fully measured). Runs on SQLite (batch mode) and PostgreSQL.

Revision ID: 0002
Revises: 0001
Create Date: 2026-12-14 02:05:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0002"
down_revision: str | Sequence[str] | None = "0001"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    with op.batch_alter_table("calibrations", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column(
                "estimated_channels", sa.JSON(), server_default=sa.text("'[]'"), nullable=False
            )
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("calibrations", schema=None) as batch_op:
        batch_op.drop_column("estimated_channels")
