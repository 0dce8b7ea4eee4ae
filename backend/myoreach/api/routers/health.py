"""``GET /api/v1/health``: liveness of the API and the station's health, the only endpoint
without a token (it tells no patient data)."""

from __future__ import annotations

from fastapi import APIRouter
from pydantic import BaseModel

from myoreach.api.deps import SettingsDep
from myoreach.live.station_health import read_health

router = APIRouter(tags=["health"])


class StationHealthOut(BaseModel):
    """The station's health as its supervisor reports it.

    Attributes:
        state: ``ok``, ``degraded`` (a process is being restarted), ``failed`` (a process
            crashed more often than the restart budget allows and stays down), ``stopped``
            (no supervisor), ``unknown`` (no station has run here).
        message: one line for the operator.
        processes: each supervised process's state (``running``, ``restarting``,
            ``failed``, ``stopped``).
        restarts: each process's restarts so far.
    """

    state: str
    message: str
    processes: dict[str, str]
    restarts: dict[str, int]


class HealthOut(BaseModel):
    """Liveness answer: the API is up; how the station is."""

    status: str
    station: StationHealthOut


@router.get("/health")
def health(settings: SettingsDep) -> HealthOut:
    """The API is up, and the station's health (``myoreach up``'s supervisor)."""
    h = read_health(settings.data_dir)
    return HealthOut(
        status="ok",
        station=StationHealthOut(
            state=h.state,
            message=h.message,
            processes={n: c.state for n, c in h.children.items()},
            restarts={n: c.restarts for n, c in h.children.items()},
        ),
    )
