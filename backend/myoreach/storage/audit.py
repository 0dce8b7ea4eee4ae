"""The append-only audit log: who did what to which target, when.

Rows are never updated or deleted through the ORM: a flush that would do so raises
:class:`AuditLogImmutableError`.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any

from sqlalchemy import JSON, DateTime, Index, String, event
from sqlalchemy.engine import Connection
from sqlalchemy.orm import Mapped, Mapper, mapped_column

from myoreach.storage.base import Base, BigIntPK, utcnow


class AuditLogImmutableError(RuntimeError):
    """Raised on an attempt to update or delete an audit entry."""


class AuditEntry(Base):
    """One audit entry. ``actor`` is the username (kept even if the account is removed)."""

    __tablename__ = "audit_log"
    __table_args__ = (Index("ix_audit_log_at", "at"),)

    id: Mapped[int] = mapped_column(BigIntPK, primary_key=True)
    actor: Mapped[str] = mapped_column(String(64))
    action: Mapped[str] = mapped_column(String(64))
    target: Mapped[str] = mapped_column(String(255), default="")
    at: Mapped[datetime] = mapped_column(DateTime(timezone=True), default=utcnow)
    detail: Mapped[dict[str, Any]] = mapped_column(JSON, default=dict)


@event.listens_for(AuditEntry, "before_update")
@event.listens_for(AuditEntry, "before_delete")
def _refuse_change(mapper: Mapper[Any], connection: Connection, target: AuditEntry) -> None:
    raise AuditLogImmutableError(f"audit entry {target.id} is append-only")
