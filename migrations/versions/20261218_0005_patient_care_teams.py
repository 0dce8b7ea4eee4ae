"""Care teams: the clinicians assigned to each patient.

- ``patient_clinicians`` (patient_id, user_id, assigned_by, created_at): a clinician sees,
  changes, exports and runs sessions only for the patients assigned to them; admins see all.

Existing patients get their creator (the ``patient_create`` entry of the audit log) as
their first team member; a patient whose creator is unknown is visible to admins until one
assigns a clinician.

Revision ID: 0005
Revises: 0004
Create Date: 2026-12-18 09:00:00

"""

from collections.abc import Sequence

import sqlalchemy as sa
from alembic import context, op

revision: str = "0005"
down_revision: str | Sequence[str] | None = "0004"
branch_labels: str | Sequence[str] | None = None
depends_on: str | Sequence[str] | None = None


def upgrade() -> None:
    """Upgrade schema."""
    op.create_table(
        "patient_clinicians",
        sa.Column("patient_id", sa.Integer(), nullable=False),
        sa.Column("user_id", sa.Integer(), nullable=False),
        sa.Column("assigned_by", sa.String(length=64), nullable=False),
        sa.Column("created_at", sa.DateTime(timezone=True), nullable=False),
        sa.ForeignKeyConstraint(
            ["patient_id"], ["patients.id"],
            name=op.f("fk_patient_clinicians_patient_id_patients"), ondelete="CASCADE",
        ),
        sa.ForeignKeyConstraint(
            ["user_id"], ["users.id"],
            name=op.f("fk_patient_clinicians_user_id_users"), ondelete="CASCADE",
        ),
        sa.PrimaryKeyConstraint("patient_id", "user_id", name=op.f("pk_patient_clinicians")),
    )  # fmt: skip
    with op.batch_alter_table("patient_clinicians", schema=None) as batch_op:
        batch_op.create_index(
            batch_op.f("ix_patient_clinicians_user_id"), ["user_id"], unique=False
        )
    if context.is_offline_mode():  # rendering SQL: there are no rows to read
        return
    bind = op.get_bind()
    rows = bind.execute(
        sa.text(
            "SELECT a.target, u.id, a.at FROM audit_log a JOIN users u ON u.username = a.actor "
            "WHERE a.action = 'patient_create'"
        )
    ).fetchall()
    patients = {r[0] for r in bind.execute(sa.text("SELECT id FROM patients")).fetchall()}
    seen: set[tuple[int, int]] = set()
    for target, user_id, at in rows:
        try:
            pid = int(str(target).rpartition("/")[2])
        except ValueError:
            continue
        if pid in patients and (pid, user_id) not in seen:
            seen.add((pid, user_id))
            bind.execute(
                sa.text(
                    "INSERT INTO patient_clinicians (patient_id, user_id, assigned_by, created_at)"
                    " VALUES (:p, :u, 'migration 0005', :at)"
                ),
                {"p": pid, "u": user_id, "at": at},
            )


def downgrade() -> None:
    """Downgrade schema."""
    with op.batch_alter_table("patient_clinicians", schema=None) as batch_op:
        batch_op.drop_index(batch_op.f("ix_patient_clinicians_user_id"))
    op.drop_table("patient_clinicians")
