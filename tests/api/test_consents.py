"""``/api/v1/patients/{id}/consents`` through the live API (real uvicorn, real SQLite): a
session needs a treatment consent in force; consents are recorded at registration or later,
and withdrawn without being deleted."""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import httpx

TODAY = datetime.now(UTC).date()


def test_a_session_needs_a_consent_recorded_and_not_withdrawn(
    clin: httpx.Client, admin: httpx.Client
) -> None:
    pid = clin.post("/api/v1/patients", json={"code": "CONS-1"}).json()["id"]
    session = {"patient_id": pid, "mode": "open-loop", "path": "circle"}
    r = clin.post("/api/v1/sessions", json=session)
    assert r.status_code == 409 and "no treatment consent" in r.json()["error"]["message"]

    for bad in (
        {"given_on": (TODAY + timedelta(days=1)).isoformat()},  # in the future
        {"given_on": TODAY.isoformat(), "scopes": []},
        {"given_on": TODAY.isoformat(), "scopes": ["marketing"]},
        {"given_on": "yesterday"},
    ):
        assert clin.post(f"/api/v1/patients/{pid}/consents", json=bad).status_code == 422, bad
    assert clin.get(f"/api/v1/patients/{pid}/consents").json() == []

    r = clin.post(f"/api/v1/patients/{pid}/consents",
                  json={"given_on": TODAY.isoformat(), "note": "form 17"})  # fmt: skip
    assert r.status_code == 201, r.text
    consent = r.json()
    assert (consent["scopes"], consent["recorded_by"], consent["withdrawn_on"]) == (
        ["treatment"], "clin", None
    )  # fmt: skip
    assert clin.post("/api/v1/sessions", json=session).status_code == 201

    r = clin.post(f"/api/v1/patients/{pid}/consents/{consent['id']}/withdraw", json={})
    assert r.status_code == 200 and r.json()["withdrawn_on"] == TODAY.isoformat()
    again = clin.post(f"/api/v1/patients/{pid}/consents/{consent['id']}/withdraw", json={})
    assert again.status_code == 409
    r = clin.post("/api/v1/sessions", json=session)
    assert r.status_code == 409 and "no treatment consent" in r.json()["error"]["message"]
    assert [c["id"] for c in clin.get(f"/api/v1/patients/{pid}/consents").json()] == [
        consent["id"]
    ]  # the withdrawn one is kept
    items = admin.get("/api/v1/audit", params={"limit": 200}).json()["items"]
    mine = [e["action"] for e in items if e["target"].startswith(f"patient/{pid}/consent/")]
    assert sorted(mine) == ["consent_record", "consent_withdraw"]


def test_a_consent_given_at_registration_is_stored_with_the_patient(clin: httpx.Client) -> None:
    body = {"code": "CONS-2", "consent": {"given_on": TODAY.isoformat(),
                                          "scopes": ["treatment", "research"]}}  # fmt: skip
    r = clin.post("/api/v1/patients", json=body)
    assert r.status_code == 201, r.text
    pid = r.json()["id"]
    (c,) = clin.get(f"/api/v1/patients/{pid}/consents").json()
    assert c["scopes"] == ["treatment", "research"] and c["given_on"] == TODAY.isoformat()
    session = {"patient_id": pid, "mode": "closed-loop", "path": "sine1"}
    assert clin.post("/api/v1/sessions", json=session).status_code == 201
    # a bad consent at registration: 422, and the patient is not created either
    bad = {"code": "CONS-3", "consent": {"given_on": (TODAY + timedelta(days=2)).isoformat()}}
    r = clin.post("/api/v1/patients", json=bad)
    assert r.status_code == 422 and "future" in r.json()["error"]["message"]
    codes = [p["code"] for p in clin.get("/api/v1/patients", params={"limit": 200}).json()["items"]]
    assert "CONS-3" not in codes
