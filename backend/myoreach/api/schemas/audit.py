"""Schema of audit log entries."""

from __future__ import annotations

from typing import Any

from myoreach.api.schemas.common import OutModel, UtcDatetime


class AuditOut(OutModel):
    """One audit entry: who did what to which target, when."""

    id: int
    actor: str
    action: str
    target: str
    at: UtcDatetime
    detail: dict[str, Any]
