"""Treatment plans: the dose a clinician prescribes, and the sessions given under it.

- ``treatment_plans`` (patient, mode, paths, sessions per week, passes per session, start
  and end date, goal, prescribed by): one prescription of a patient over a period.
- ``sessions.plan_id`` (nullable, ``SET NULL`` when the plan is deleted with its patient's
  other rows): the plan a session was given under; sessions stored before are outside any
  plan.

Runs on SQLite (batch mode) and PostgreSQL; starts empty.

Revision ID: 0007
Revises: 0006
Create Date: 2026-12-22 17:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import op

revision: str = "0007"
down_revision: str | Sequence[str] | None = "0006"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    op.create_table(
        "treatment_plans",
        sa.Column("patient_id", sa.Integer(), nullable=False),
        sa.Column("mode", sa.String(length=16), nullable=False),
        sa.Column("paths", sa.JSON(), nullable=False),
        sa.Column("sessions_per_week", sa.Integer(), nullable=False),
        sa.Column("passes_per_session", sa.Integer(), nullable=False),
        sa.Column("start_date", sa.Date(), nullable=False),
        sa.Column("end_date", sa.Date(), nullable=False),
        sa.Column("goal", sa.Text(), nullable=False),
        sa.Column("prescribed_by", sa.String(length=64), nullable=False),
        sa.Column("id", sa.Integer(), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.CheckConstraint(
            "mode IN ('open-loop', 'closed-loop')", name=op.f("ck_treatment_plans_mode")
        ),
        sa.CheckConstraint(
            "sessions_per_week >= 1 AND sessions_per_week <= 14",
            name=op.f("ck_treatment_plans_dose"),
        ),
        sa.CheckConstraint(
            "passes_per_session >= 1 AND passes_per_session <= 20",
            name=op.f("ck_treatment_plans_passes"),
        ),
        sa.CheckConstraint("end_date >= start_date", name=op.f("ck_treatment_plans_dates")),
        sa.ForeignKeyConstraint(
            ["patient_id"],
            ["patients.id"],
            name=op.f("fk_treatment_plans_patient_id_patients"),
            ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("id", name=op.f("pk_treatment_plans")),
    )
    with op.batch_alter_table("treatment_plans", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_treatment_plans_patient_id"), ["patient_id"], unique=False
        )
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.add_column(sa.Column("plan_id", sa.Integer(), nullable=True))
        batch_op.create_index(batch_op.f("ix_sessions_plan_id"), ["plan_id"], unique=False)
        batch_op.create_foreign_key(
            batch_op.f("fk_sessions_plan_id_treatment_plans"),
            "treatment_plans",
            ["plan_id"],
            ["id"],
            ondelete="SET NULL",
        )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("sessions", schema=None) as batch_op:
        batch_op.drop_constraint(
            batch_op.f("fk_sessions_plan_id_treatment_plans"), type_="foreignkey"
        )
        batch_op.drop_index(batch_op.f("ix_sessions_plan_id"))
        batch_op.drop_column("plan_id")
    with op.batch_alter_table("treatment_plans", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_treatment_plans_patient_id"))
    op.drop_table("treatment_plans")
