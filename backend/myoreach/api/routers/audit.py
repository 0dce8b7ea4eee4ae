"""``GET /api/v1/audit``: the audit log, for admins."""

from __future__ import annotations

from fastapi import APIRouter
from sqlalchemy import select

from myoreach.api.deps import AdminPrincipal, DbSession
from myoreach.api.errors import AUTH_ERRORS
from myoreach.api.routers._common import Limit, Offset, paginate
from myoreach.api.schemas.audit import AuditOut
from myoreach.api.schemas.common import Page
from myoreach.storage import AuditEntry

router = APIRouter(prefix="/audit", tags=["audit"], responses=AUTH_ERRORS)


@router.get("")
def list_audit(
    db: DbSession, who: AdminPrincipal, offset: Offset = 0, limit: Limit = 50
) -> Page[AuditOut]:
    """Audit entries, newest first."""
    q = select(AuditEntry).order_by(AuditEntry.id.desc())
    items, total = paginate(db, q, offset, limit)
    return Page[AuditOut](
        items=[AuditOut.model_validate(e) for e in items], total=total, offset=offset, limit=limit
    )
