"""``/api/v1/station``: the deliberate reset of the robot's latched emergency stop.

A latched emergency (or protective, force-limit) stop is cleared only by a reset of its own
(ISO 13850): starting a session does not clear it, and the reset does not move the arm or
start anything. The reset is audited as ``estop_reset``.
"""

from __future__ import annotations

import anyio.from_thread
from fastapi import APIRouter, HTTPException
from pydantic import BaseModel

from myoreach.api.audit_log import record_audit
from myoreach.api.deps import DbSession, StationDep, WritePrincipal
from myoreach.api.errors import AUTH_ERRORS
from myoreach.api.routers._common import UNAVAILABLE
from myoreach.api.station import StationUnavailableError

router = APIRouter(prefix="/station", tags=["station"], responses=AUTH_ERRORS)


class EstopResetOut(BaseModel):
    """Answer to an emergency-stop reset.

    Attributes:
        robot_confirmed: the robot reported, within 0.5 s, that no stop is latched.
    """

    robot_confirmed: bool


@router.post("/estop-reset", responses=UNAVAILABLE)
def reset_estop(db: DbSession, who: WritePrincipal, station: StationDep) -> EstopResetOut:
    """Clear the robot's latched emergency or protective stop (clinicians and admins). 503 when
    no station is connected; the attempt is audited either way."""
    try:
        confirmed = anyio.from_thread.run(station.reset_estop, who.username)
    except StationUnavailableError as exc:
        record_audit(db, who.username, "estop_reset_failed", "station", {"reason": str(exc)})
        raise HTTPException(503, str(exc)) from None
    record_audit(db, who.username, "estop_reset", "station", {"robot_confirmed": confirmed})
    return EstopResetOut(robot_confirmed=confirmed)
