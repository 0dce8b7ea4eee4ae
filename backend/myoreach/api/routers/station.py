"""``/api/v1/station``: the deliberate reset of the robot's latched emergency stop, and the
deliberate move of the handle.

A latched emergency (or protective, force-limit) stop is cleared only by a reset of its own
(ISO 13850): starting a session does not clear it, and the reset does not move the arm or
start anything. Moving the handle (e.g. back to the workspace centre) is a separate,
explicit request, refused while a stop is latched or a pass runs. Both are audited.
"""

from __future__ import annotations

import anyio.from_thread
from fastapi import APIRouter, HTTPException
from pydantic import BaseModel, Field

from myoreach.api.deps import DbSession, StationDep, WritePrincipal
from myoreach.api.errors import AUTH_ERRORS
from myoreach.api.routers._common import UNAVAILABLE
from myoreach.api.station import StationUnavailableError
from myoreach.services.audit import record_audit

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


class MoveToIn(BaseModel):
    """Where to bring the handle [m], robot base frame (the workspace is x in [-0.3, 0.3],
    y in [-0.675, -0.375])."""

    x: float = Field(ge=-5.0, le=5.0, allow_inf_nan=False)
    y: float = Field(ge=-5.0, le=5.0, allow_inf_nan=False)


@router.post("/move-to", status_code=202, responses=UNAVAILABLE)
def move_to(
    body: MoveToIn, db: DbSession, who: WritePrincipal, station: StationDep
) -> dict[str, str]:
    """Bring the handle to a point at the robot's homing speed (clinicians and admins). 503
    when no station takes it (none connected, a stop latched, a pass running, a point
    outside the workspace); audited either way."""
    target = {"x": body.x, "y": body.y}
    try:
        anyio.from_thread.run(station.move_to, body.x, body.y, who.username)
    except StationUnavailableError as exc:
        record_audit(db, who.username, "move_to_failed", "station", {**target, "reason": str(exc)})
        raise HTTPException(503, str(exc)) from None
    record_audit(db, who.username, "move_to", "station", target)
    return {"status": "moving"}
