"""The append-only audit log: every service that changes or exports patient data writes here."""

from __future__ import annotations

from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session

from myoreach.storage import AuditEntry


def record_audit(
    db: Session, actor: str, action: str, target: str = "", detail: dict[str, Any] | None = None
) -> AuditEntry:
    """Append one audit entry and commit it (the action is logged even if a later step
    fails). ``detail`` must not hold patient data beyond ids."""
    entry = AuditEntry(actor=actor, action=action, target=target, detail=detail or {})
    db.add(entry)
    db.commit()
    return entry


def list_audit(
    db: Session, offset: int = 0, limit: int = 50, actor: str = "", action: str = ""
) -> tuple[list[AuditEntry], int]:
    """One page of the audit log, newest first, and how many entries match.

    Args:
        offset, limit: the page (entries skipped, entries returned).
        actor: only entries by this account name (exact; empty: everyone).
        action: only entries whose action starts with this (``login``, ``export``...).
    """
    if offset < 0 or limit < 1:
        raise ValueError(f"offset must be >= 0 and limit >= 1, got {offset}, {limit}")
    q = select(AuditEntry)
    if actor:
        q = q.where(AuditEntry.actor == actor)
    if action:
        q = q.where(AuditEntry.action.startswith(action, autoescape=True))
    total = db.scalar(select(func.count()).select_from(q.subquery())) or 0
    rows = db.scalars(q.order_by(AuditEntry.id.desc()).offset(offset).limit(limit))
    return list(rows), int(total)
