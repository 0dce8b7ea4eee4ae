"""Sessions: plan, start (no station: 503; with a station: running), stop, e-stop, trials;
the station's emergency-stop reset."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import httpx
import pytest
from sqlalchemy import select

from myoreach.api import StartCommand, StationClient
from myoreach.storage import AuditEntry, SessionEvent

from .conftest import LiveServer, start_server
from .seed import add_patient, add_session, metrics_row


def _events(live: LiveServer, sid: int) -> list[str]:
    with live.db() as db:
        return list(
            db.scalars(
                select(SessionEvent.kind)
                .where(SessionEvent.session_id == sid)
                .order_by(SessionEvent.id)
            )
        )


def _plan(c: httpx.Client, pid: int, **kw: Any) -> dict:
    r = c.post(
        "/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop", "path": "circle", **kw}
    )
    assert r.status_code == 201, r.text
    return r.json()


def test_start_without_station_is_503_and_recorded(live: LiveServer, clin: httpx.Client) -> None:
    pid = add_patient(live.db, "SES-1")
    s = _plan(clin, pid)
    assert s["status"] == "planned" and s["started_at"] is None
    r = clin.post(f"/api/v1/sessions/{s['id']}/start")
    assert r.status_code == 503
    assert "no station connected" in r.json()["error"]["message"]
    assert clin.get(f"/api/v1/sessions/{s['id']}").json()["status"] == "planned"
    assert _events(live, s["id"]) == ["start_requested", "start_failed"]
    listed = clin.get(f"/api/v1/patients/{pid}/sessions").json()
    assert listed["total"] == 1 and listed["items"][0]["id"] == s["id"]


def test_stop_and_emergency_stop_mark_the_session(live: LiveServer, clin: httpx.Client) -> None:
    pid = add_patient(live.db, "SES-2")
    a, b = _plan(clin, pid), _plan(clin, pid, mode="closed-loop", path="sine1")
    r = clin.post(f"/api/v1/sessions/{a['id']}/stop")
    assert r.status_code == 200 and r.json()["status"] == "stopped" and r.json()["ended_at"]
    assert clin.post(f"/api/v1/sessions/{a['id']}/stop").status_code == 409
    assert clin.post(f"/api/v1/sessions/{a['id']}/start").status_code == 409
    # any authenticated user, even read-only, may press the emergency stop
    with live.client(live.token("clin", scope="read")) as ro:
        r = ro.post(f"/api/v1/sessions/{b['id']}/emergency-stop")
    assert r.status_code == 200 and r.json()["status"] == "emergency_stopped"
    assert _events(live, b["id"]) == ["emergency_stop", "station_unreachable"]
    # an ended session keeps its status but the e-stop is still recorded and forwarded
    r = clin.post(f"/api/v1/sessions/{a['id']}/emergency-stop")
    assert r.json()["status"] == "stopped"


def test_plan_for_unknown_patient_is_404(clin: httpx.Client) -> None:
    r = clin.post(
        "/api/v1/sessions", json={"patient_id": 987654, "mode": "open-loop", "path": "circle"}
    )
    assert r.status_code == 404
    r = clin.post("/api/v1/sessions", json={"patient_id": 1, "mode": "teleport", "path": "circle"})
    assert r.status_code == 422


def test_trials_with_metrics(live: LiveServer, clin: httpx.Client) -> None:
    pid = add_patient(live.db, "SES-3")
    sid = add_session(
        live.db,
        pid,
        trial_metrics=[
            metrics_row(0.5, 0.9, 1.1, -2.0, 0.95),
            metrics_row(0.6, 0.8, 1.05, -1.8, None),
        ],
    )
    trials = clin.get(f"/api/v1/sessions/{sid}/trials").json()
    assert [t["index"] for t in trials] == [0, 1]
    assert trials[0]["metrics"]["smoothness"] == 0.5
    assert trials[1]["metrics"]["classifier_accuracy"] is None
    one = clin.get(f"/api/v1/sessions/{sid}/trials/1").json()
    assert one == trials[1]
    assert clin.get(f"/api/v1/sessions/{sid}/trials/7").status_code == 404


class RecordingStation:
    """A station that accepts every command and remembers it (stands in for the relay)."""

    def __init__(self) -> None:
        self.commands: list[tuple[str, Any]] = []

    async def start_session(self, command: StartCommand) -> dict[str, Any]:
        self.commands.append(("start", command))
        return {"station": "bench-1", "channel_names": ["a", "b"]}

    async def stop_session(self, session_id: int, by: str) -> bool:
        self.commands.append(("stop", session_id))
        return False  # it does not end sessions itself: the API does

    async def emergency_stop(self, session_id: int, by: str) -> bool:
        self.commands.append(("estop", session_id))
        return False

    async def pause(self, session_id: int, by: str) -> None:
        self.commands.append(("pause", session_id))

    async def resume(self, session_id: int, by: str) -> None:
        self.commands.append(("resume", session_id))

    async def reset_estop(self, by: str) -> bool:
        self.commands.append(("estop_reset", by))
        return True

    async def move_to(self, x: float, y: float, by: str) -> None:
        self.commands.append(("move_to", (x, y)))


@pytest.fixture(scope="module")
def with_station(
    tmp_path_factory: pytest.TempPathFactory,
) -> Iterator[tuple[LiveServer, RecordingStation]]:
    station = RecordingStation()
    assert isinstance(station, StationClient)
    srv, server, thread = start_server(tmp_path_factory.mktemp("station"), station=station)
    yield srv, station
    server.should_exit = True
    thread.join(timeout=10)


def test_commands_are_forwarded_to_the_station(with_station) -> None:
    srv, station = with_station
    pid = add_patient(srv.db, "ST-1")
    with srv.client(srv.token("clin")) as c:
        s = _plan(c, pid, options={"force_n": 4.0})
        r = c.post(f"/api/v1/sessions/{s['id']}/start")
        assert r.status_code == 200, r.text
        body = r.json()
        assert body["status"] == "running" and body["started_at"]
        assert body["station"]["station"] == "bench-1"
        assert c.post(f"/api/v1/sessions/{s['id']}/emergency-stop").json()["status"] == (
            "emergency_stopped"
        )
    kind, cmd = station.commands[0]
    assert kind == "start" and cmd == StartCommand(
        session_id=s["id"],
        patient_id=pid,
        mode="open-loop",
        path="circle",
        passes=1,
        by="clin",
        options={"force_n": 4.0},
    )
    assert station.commands[1] == ("estop", s["id"])
    assert _events(srv, s["id"]) == ["start_requested", "started", "emergency_stop"]


def _audit(live: LiveServer, action: str) -> list[AuditEntry]:
    with live.db() as db:
        return list(db.scalars(select(AuditEntry).where(AuditEntry.action == action)))


def test_estop_reset_is_forwarded_audited_and_needs_write(with_station) -> None:
    srv, station = with_station
    with srv.client(srv.token("clin", scope="read")) as c:
        assert c.post("/api/v1/station/estop-reset").status_code == 403
    assert ("estop_reset", "clin") not in station.commands
    with srv.client(srv.token("clin")) as c:
        r = c.post("/api/v1/station/estop-reset")
    assert r.status_code == 200, r.text
    assert r.json() == {"robot_confirmed": True}
    assert station.commands[-1] == ("estop_reset", "clin")
    [entry] = _audit(srv, "estop_reset")
    assert (entry.actor, entry.target, entry.detail) == (
        "clin",
        "station",
        {"robot_confirmed": True},
    )


def test_estop_reset_without_station_is_503_and_audited(
    live: LiveServer, clin: httpx.Client
) -> None:
    r = clin.post("/api/v1/station/estop-reset")
    assert r.status_code == 503 and "no station connected" in r.json()["error"]["message"]
    [entry] = _audit(live, "estop_reset_failed")
    assert entry.actor == "clin" and "no station connected" in entry.detail["reason"]
    assert _audit(live, "estop_reset") == []


def test_passes_are_planned_and_bounded(live: LiveServer, clin: httpx.Client) -> None:
    pid = add_patient(live.db, "SES-PASSES")
    assert _plan(clin, pid, passes=3)["planned_passes"] == 3
    assert _plan(clin, pid)["planned_passes"] == 1
    for bad in (0, 21, "two", 2.5):
        r = clin.post("/api/v1/sessions",
                      json={"patient_id": pid, "mode": "open-loop", "path": "circle",
                            "passes": bad})  # fmt: skip
        assert r.status_code == 422, (bad, r.text)
    r = clin.post("/api/v1/sessions",
                  json={"patient_id": pid, "mode": "open-loop", "path": "zigzag"})  # fmt: skip
    assert r.status_code == 422 and "path must be one of" in r.json()["error"]["message"]


def test_pause_and_resume_need_a_running_session_and_a_station(
    live: LiveServer, clin: httpx.Client, with_station
) -> None:
    pid = add_patient(live.db, "SES-PAUSE")
    s = _plan(clin, pid)
    assert clin.post(f"/api/v1/sessions/{s['id']}/pause").status_code == 409
    assert clin.post(f"/api/v1/sessions/{s['id']}/resume").status_code == 409
    srv, station = with_station
    pid2 = add_patient(srv.db, "SES-PAUSE-2")
    with srv.client(srv.token("clin")) as c:
        s2 = _plan(c, pid2)
        assert c.post(f"/api/v1/sessions/{s2['id']}/start").status_code == 200
        assert c.post(f"/api/v1/sessions/{s2['id']}/pause").status_code == 200
        assert c.post(f"/api/v1/sessions/{s2['id']}/resume").status_code == 200
        r = c.post("/api/v1/station/move-to", json={"x": 0.0, "y": -0.525})
        assert r.status_code == 202
        assert c.post("/api/v1/station/move-to", json={"x": 9.0, "y": 0}).status_code == 422
    assert ("pause", s2["id"]) in station.commands and ("resume", s2["id"]) in station.commands
    assert ("move_to", (0.0, -0.525)) in station.commands


def test_health_reports_the_station(live: LiveServer) -> None:
    with live.client() as c:
        body = c.get("/api/v1/health").json()
    assert body["status"] == "ok"
    assert body["station"]["state"] == "unknown" and body["station"]["processes"] == {}


def test_session_options_are_bounded_and_finite_and_a_refused_plan_stores_nothing(
    live: LiveServer, clin: httpx.Client
) -> None:
    """A NaN or an infinity would make the session's JSON export invalid; huge keys or
    values would bloat every read of the session. Each is a 422 naming the option."""
    import json
    import math

    pid = add_patient(live.db, "SES-OPT")
    base = {"patient_id": pid, "mode": "open-loop", "path": "circle"}
    bad_options = (
        {"force_n": math.nan},
        {"force_n": math.inf},
        {"force_n": -math.inf},
        {"force_n": 1e12},
        {"k" * 1000: 1},  # (under the body limit, which answers 413 to a 100k key)
        {"note": "x" * 20_000},
        {"bad key!": 1},
        # the pass timing the station acts on: seconds in [1, 3600]
        {"pass_duration_s": 0.5},
        {"pass_duration_s": "10"},
        {"pass_timeout_s": 4000},
        {"pass_timeout_s": True},
    )
    for options in bad_options:
        raw = json.dumps({**base, "options": options})  # NaN / Infinity written as such
        r = clin.post("/api/v1/sessions", content=raw,
                      headers={"Content-Type": "application/json"})  # fmt: skip
        assert r.status_code == 422, (next(iter(options))[:20], r.text[:200])
        assert all(d["loc"][:2] == ["body", "options"] for d in r.json()["error"]["detail"])
    assert clin.get(f"/api/v1/patients/{pid}/sessions").json()["total"] == 0
    ok = _plan(clin, pid, options={"force_n": 4.0, "assist": True, "note": "left arm", "n": 3,
                                   "pass_duration_s": 30, "pass_timeout_s": 90.0})  # fmt: skip
    assert ok["status"] == "planned"
    assert clin.get(f"/api/v1/patients/{pid}/sessions").json()["total"] == 1


def test_session_notes_are_set_through_the_api_and_refused_when_too_long(
    clin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "NOTES-1")
    sid = clin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                              "path": "circle"}).json()["id"]  # fmt: skip
    r = clin.put(f"/api/v1/sessions/{sid}/notes", json={"notes": "Tired after pass 2."})
    assert r.status_code == 200, r.text
    assert r.json()["notes"] == "Tired after pass 2."
    assert clin.get(f"/api/v1/sessions/{sid}").json()["notes"] == "Tired after pass 2."
    for bad in ({"notes": "x" * 10_001}, {"notes": None}, {"note": "x"}):
        assert clin.put(f"/api/v1/sessions/{sid}/notes", json=bad).status_code == 422
    assert clin.get(f"/api/v1/sessions/{sid}").json()["notes"] == "Tired after pass 2."
    assert clin.put("/api/v1/sessions/999999/notes", json={"notes": "x"}).status_code == 404


def test_a_sessions_assistance_is_planned_checked_and_shown(
    clin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "AAN-1")
    aan = {"adaptive": True, "guidance": 0.6, "guidance_min": 0.2, "guidance_max": 0.8,
           "speed": 1.0, "speed_min": 0.8, "speed_max": 1.3, "target_error_mm": 4.0}  # fmt: skip
    s = _plan(clin, pid, passes=3, assistance=aan)
    assert s["assistance"] == aan
    assert clin.get(f"/api/v1/sessions/{s['id']}").json()["assistance"] == aan
    assert _plan(clin, pid)["assistance"] is None  # the paper's
    for bad, where in (
        ({"guidance": 1.5}, "guidance"),
        ({"speed": 0.1}, "speed"),
        ({"target_error_mm": 0}, "target_error_mm"),
        ({"stiffness": 3}, "stiffness"),
        ({"guidance_min": 0.9, "guidance_max": 0.1}, "guidance_min (0.9) is above"),
        ({"adaptive": True, "guidance": 0.9, "guidance_max": 0.5}, "outside [0, 0.5]"),
    ):
        r = clin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                                "path": "circle", "assistance": bad})  # fmt: skip
        assert r.status_code == 422 and where in r.text, (bad, r.text[:300])
    assert clin.get(f"/api/v1/patients/{pid}/sessions").json()["total"] == 2
    trials = clin.get(f"/api/v1/sessions/{s['id']}/trials")
    assert trials.status_code == 200 and trials.json() == []
