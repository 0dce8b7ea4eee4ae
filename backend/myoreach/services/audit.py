"""The append-only audit log: every service that changes or exports patient data writes here."""

from __future__ import annotations

from typing import Any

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
