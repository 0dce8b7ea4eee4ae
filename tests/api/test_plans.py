"""``/api/v1/patients/{id}/plans``: treatment plans, the day's session and adherence through
the live API (real uvicorn, real SQLite), and sessions given under a plan."""

from __future__ import annotations

from datetime import UTC, date, datetime, timedelta

import httpx

from .conftest import LiveServer
from .seed import add_patient, add_session, metrics_row

TODAY = datetime.now(UTC).date()


def plan_body(start: date, end: date, **changes: object) -> dict[str, object]:
    return {
        "mode": "closed-loop",
        "paths": ["circle", "sine1"],
        "sessions_per_week": 3,
        "passes_per_session": 2,
        "start_date": start.isoformat(),
        "end_date": end.isoformat(),
        "goal": "reach across",
        **changes,
    }


def test_a_plan_is_prescribed_read_and_changed(
    clin: httpx.Client, admin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "PLAN-1")
    r = clin.post(f"/api/v1/patients/{pid}/plans", json=plan_body(TODAY, TODAY + timedelta(27)))
    assert r.status_code == 201, r.text
    plan = r.json()
    assert (plan["patient_id"], plan["paths"], plan["prescribed_by"]) == (
        pid,
        ["circle", "sine1"],
        "clin",
    )
    assert clin.get(f"/api/v1/patients/{pid}/plans").json() == [plan]
    assert clin.get(f"/api/v1/patients/{pid}/plans/{plan['id']}").json() == plan

    # overlapping: 409 with the service's message; nothing stored
    r = clin.post(
        f"/api/v1/patients/{pid}/plans",
        json=plan_body(TODAY + timedelta(27), TODAY + timedelta(40)),
    )
    assert r.status_code == 409 and "may not overlap" in r.json()["error"]["message"]
    # bad bodies: 422, nothing stored
    for bad in (
        plan_body(TODAY + timedelta(60), TODAY + timedelta(50)),  # ends before it starts
        plan_body(TODAY + timedelta(60), TODAY + timedelta(70), paths=["zigzag"]),
        plan_body(TODAY + timedelta(60), TODAY + timedelta(70), paths=[]),
        plan_body(TODAY + timedelta(60), TODAY + timedelta(70), sessions_per_week=0),
        plan_body(TODAY + timedelta(60), TODAY + timedelta(70), patient_id=2),
    ):
        r = clin.post(f"/api/v1/patients/{pid}/plans", json=bad)
        assert r.status_code == 422, (bad, r.text)
    assert (
        "before its start"
        in clin.post(
            f"/api/v1/patients/{pid}/plans", json=plan_body(TODAY + timedelta(9), TODAY)
        ).json()["error"]["message"]
    )
    assert len(clin.get(f"/api/v1/patients/{pid}/plans").json()) == 1

    # a change is checked whole: a null path list is refused and nothing changes
    r = clin.patch(
        f"/api/v1/patients/{pid}/plans/{plan['id']}", json={"paths": None, "sessions_per_week": 5}
    )
    assert r.status_code == 422, r.text
    r = clin.patch(
        f"/api/v1/patients/{pid}/plans/{plan['id']}",
        json={"end_date": (TODAY + timedelta(13)).isoformat(), "sessions_per_week": 4},
    )
    assert r.status_code == 200, r.text
    assert (r.json()["sessions_per_week"], r.json()["end_date"]) == (
        4,
        (TODAY + timedelta(13)).isoformat(),
    )
    assert clin.get(f"/api/v1/patients/{pid}/plans/999999").status_code == 404
    items = admin.get("/api/v1/audit", params={"limit": 200}).json()["items"]
    mine = [
        (e["action"], e["actor"]) for e in items if e["target"].startswith(f"patient/{pid}/plan/")
    ]
    assert sorted(mine) == [("plan_create", "clin"), ("plan_update", "clin")]


def test_todays_session_and_adherence_follow_the_sessions_given_under_the_plan(
    clin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "PLAN-2")
    start = TODAY - timedelta(days=7)  # the first plan week ended yesterday
    plan = clin.post(
        f"/api/v1/patients/{pid}/plans", json=plan_body(start, TODAY + timedelta(13))
    ).json()
    rx = clin.get(f"/api/v1/patients/{pid}/plans/today")
    assert rx.status_code == 200, rx.text
    assert (rx.json()["path"], rx.json()["passes"], rx.json()["sessions_planned_this_week"]) == (
        "circle",
        2,
        3,
    )
    # two past sessions under the plan in week 0, one completed pass each
    for days_ago in (6, 3):
        sid = add_session(
            live.db,
            pid,
            started=datetime.combine(TODAY - timedelta(days=days_ago), datetime.min.time(), UTC)
            + timedelta(hours=10),
            trial_metrics=[metrics_row(0.5, 0.9, 1.1, -3.0, None)],
        )
        with live.db() as db:
            from myoreach.storage import TrainingSession

            s = db.get(TrainingSession, sid)
            assert s is not None
            s.plan_id = plan["id"]
            db.commit()
    a = clin.get(f"/api/v1/patients/{pid}/plans/{plan['id']}/adherence").json()
    assert [(w["state"], w["sessions_planned"], w["sessions_done"]) for w in a["weeks"]] == [
        ("ended", 3, 2),
        ("current", 3, 0),
        ("coming", 3, 0),
    ]
    assert a["ratio"] == 2 / 3 and a["sessions_done_to_date"] == 2
    assert clin.get(f"/api/v1/patients/{pid}/plans/today").json()["path"] == "circle"

    # a session given under the plan today: its mode and one of its paths, or refused
    body = {"patient_id": pid, "mode": "closed-loop", "path": "sine1", "plan_id": plan["id"]}
    r = clin.post("/api/v1/sessions", json={**body, "mode": "open-loop"})
    assert r.status_code == 422 and "prescribes closed-loop" in r.json()["error"]["message"]
    r = clin.post("/api/v1/sessions", json={**body, "path": "co-ptp"})
    assert r.status_code == 422 and "prescribes circle, sine1" in r.json()["error"]["message"]
    other = add_patient(live.db, "PLAN-3")
    r = clin.post("/api/v1/sessions", json={**body, "patient_id": other})
    assert r.status_code == 404 and "has no plan" in r.json()["error"]["message"]
    r = clin.post("/api/v1/sessions", json=body)
    assert r.status_code == 201, r.text
    assert r.json()["plan_id"] == plan["id"]

    # no plan covers the day: 404 with the reason
    r = clin.get(
        f"/api/v1/patients/{pid}/plans/today", params={"day": (TODAY + timedelta(14)).isoformat()}
    )
    assert r.status_code == 404 and "no plan covers" in r.json()["error"]["message"]


def test_a_plans_assistance_is_prescribed_and_given_to_its_sessions(
    clin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "PLAN-AAN")
    aan = {"adaptive": True, "guidance": 0.7, "guidance_min": 0.1}
    bad = plan_body(TODAY, TODAY + timedelta(6), assistance={"guidance": 7})
    assert clin.post(f"/api/v1/patients/{pid}/plans", json=bad).status_code == 422
    r = clin.post(f"/api/v1/patients/{pid}/plans",
                  json=plan_body(TODAY, TODAY + timedelta(6), assistance=aan))  # fmt: skip
    assert r.status_code == 201, r.text
    plan = r.json()
    assert plan["assistance"]["adaptive"] and plan["assistance"]["guidance"] == 0.7
    today = clin.get(f"/api/v1/patients/{pid}/plans/today").json()
    assert today["assistance"] == plan["assistance"]
    s = clin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "closed-loop",
                                            "path": today["path"], "plan_id": plan["id"]})
    assert s.status_code == 201, s.text
    assert s.json()["assistance"] == plan["assistance"]
    r = clin.patch(f"/api/v1/patients/{pid}/plans/{plan['id']}", json={"assistance": None})
    assert r.status_code == 200 and r.json()["assistance"] is None
