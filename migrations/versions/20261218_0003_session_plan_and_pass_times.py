"""Sessions keep their planned passes and why they ended; passes their session times.

- ``sessions.planned_passes`` (default 1): passes the session was planned with.
- ``sessions.end_reason`` (default ``''``): why an interrupted, stopped or emergency-stopped
  session ended (``the host (classifier) was lost``, ``timeout``...).
- ``trials.t_start``, ``trials.t_end`` (nullable): the pass's start and end in seconds since
  the session start, the time base of every time series of the session.
- ``trials.end_reason`` (default ``''``): why a pass ended the way it did.

Runs on SQLite (batch mode) and PostgreSQL; rows stored before keep working (one planned
pass, no reasons, unknown pass times).

Revision ID: 0003
Revises: 0002
Create Date: 2026-12-18 01:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0003"
down_revision: str | Sequence[str] | None = "0002"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.add_column(
            sa.Column("planned_passes", sa.Integer(), server_default=sa.text("1"), nullable=False)
        )
        batch_op.add_column(
            sa.Column(
                "end_reason", sa.String(length=255), server_default=sa.text("''"), nullable=False
            )
        )
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.add_column(sa.Column("t_start", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("t_end", sa.Float(), nullable=True))
        batch_op.add_column(
            sa.Column(
                "end_reason", sa.String(length=255), server_default=sa.text("''"), nullable=False
            )
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_column("end_reason")
        batch_op.drop_column("t_end")
        batch_op.drop_column("t_start")
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_column("end_reason")
        batch_op.drop_column("planned_passes")
