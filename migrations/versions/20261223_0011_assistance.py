"""Sessions, passes and treatment plans keep their assistance (assist-as-needed).

- ``sessions.assistance`` and ``treatment_plans.assistance`` (JSON, nullable): the path
  guidance and speed settings (``None``: the paper's, no guidance, speed 1, fixed).
- ``trials.guidance``, ``trials.speed`` (float, nullable: passes stored before ran with the
  paper's 0 and 1) and ``trials.assistance_note`` (text, default ``''``): each pass's
  settings and why they changed from the previous pass.

Runs on SQLite (batch mode) and PostgreSQL.

Revision ID: 0011
Revises: 0010
Create Date: 2026-12-23 17:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0011"
down_revision: str | Sequence[str] | None = "0010"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    for table in ("sessions", "treatment_plans"):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.add_column(sa.Column("assistance", sa.JSON(), nullable=True))
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.add_column(sa.Column("guidance", sa.Float(), nullable=True))
        batch_op.add_column(sa.Column("speed", sa.Float(), nullable=True))
        batch_op.add_column(
            sa.Column(
                "assistance_note", sa.String(length=255), server_default=sa.text("''"),
                nullable=False,
            )
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("trials", schema=None) as batch_op:
        batch_op.drop_column("assistance_note")
        batch_op.drop_column("speed")
        batch_op.drop_column("guidance")
    for table in ("treatment_plans", "sessions"):
        with op.batch_alter_table(table, schema=None) as batch_op:
            batch_op.drop_column("assistance")
