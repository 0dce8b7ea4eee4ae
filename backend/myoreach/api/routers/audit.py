"""``GET /api/v1/audit``: the audit log, for admins (paged, filtered by actor and action)."""

from __future__ import annotations

from typing import Annotated

from fastapi import APIRouter, Query

from myoreach.api.deps import AdminPrincipal, DbSession
from myoreach.api.errors import AUTH_ERRORS
from myoreach.api.routers._common import Limit, Offset
from myoreach.api.schemas.audit import AuditOut
from myoreach.api.schemas.common import Page
from myoreach.services.audit import list_audit

router = APIRouter(prefix="/audit", tags=["audit"], responses=AUTH_ERRORS)

Actor = Annotated[str, Query(max_length=64, description="Only entries by this account name")]
Action = Annotated[
    str, Query(max_length=64, description="Only entries whose action starts with this")
]


@router.get("")
def list_audit_entries(
    db: DbSession,
    who: AdminPrincipal,
    offset: Offset = 0,
    limit: Limit = 50,
    actor: Actor = "",
    action: Action = "",
) -> Page[AuditOut]:
    """Audit entries, newest first."""
    items, total = list_audit(db, offset, limit, actor=actor, action=action)
    return Page[AuditOut](
        items=[AuditOut.model_validate(e) for e in items], total=total, offset=offset, limit=limit
    )
