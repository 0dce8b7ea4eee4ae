"""Care teams over the real server: a clinician sees, lists, changes, exports and runs
sessions only for the patients assigned to them; an admin assigns and sees all; every read
of patient data is in the audit log. The issue's reproduction: clinician B read, PATCHed
and exported clinician A's patient and stopped A's sessions."""

from __future__ import annotations

from myoreach.services.accounts import create_account
from myoreach.services.passwords import Passwords
from myoreach.storage import AuditEntry

from .conftest import PASSWORD, LiveServer


def _clinician(live: LiveServer, name: str):  # type: ignore[no-untyped-def]
    with live.db() as db:
        user = create_account(db, Passwords(1, 1024, 1), name, "clinician", PASSWORD, "test")
    return user.id, live.client(live.token(name))


def test_a_clinician_sees_only_their_care_teams_patients(live: LiveServer, admin) -> None:
    a_id, a = _clinician(live, "dr_a")
    b_id, b = _clinician(live, "dr_b")
    with a, b:
        pid = a.post("/api/v1/patients", json={"code": "TEAM-A", "consent": {
            "given_on": "2026-12-01"}}).json()["id"]  # fmt: skip
        sid = a.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                               "path": "circle"}).json()["id"]  # fmt: skip
        assert [u["username"] for u in a.get(f"/api/v1/patients/{pid}/clinicians").json()] == [
            "dr_a"]  # fmt: skip
        # B: the patient does not exist for them, in every way it could be reached
        codes = {
            p["code"] for p in b.get("/api/v1/patients", params={"limit": 200}).json()["items"]
        }
        assert "TEAM-A" not in codes
        hidden = [
            b.get(f"/api/v1/patients/{pid}"),
            b.patch(f"/api/v1/patients/{pid}", json={"diagnosis": "seen by B"}),
            b.get(f"/api/v1/patients/{pid}/sessions"),
            b.get(f"/api/v1/patients/{pid}/progress"),
            b.get(f"/api/v1/sessions/{sid}"),
            b.get(f"/api/v1/sessions/{sid}/export", params={"format": "csv"}),
            b.post(f"/api/v1/sessions/{sid}/stop"),
            b.post(
                "/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop", "path": "circle"}
            ),
        ]
        assert [r.status_code for r in hidden] == [404] * len(hidden), [r.text for r in hidden]
        assert a.get(f"/api/v1/patients/{pid}").json()["diagnosis"] == ""  # B changed nothing
        # but anyone may press the emergency stop of any session
        assert b.post(f"/api/v1/sessions/{sid}/emergency-stop").status_code == 200
        # an admin sees all, and assigns B; then B sees the patient, A still does
        assert admin.get(f"/api/v1/patients/{pid}").status_code == 200
        assert admin.put(f"/api/v1/patients/{pid}/clinicians/{b_id}").status_code == 204
        assert admin.put(f"/api/v1/patients/{pid}/clinicians/{b_id}").status_code == 204
        assert b.get(f"/api/v1/patients/{pid}").status_code == 200
        assert b.put(f"/api/v1/patients/{pid}/clinicians/{b_id}").status_code == 403
        assert admin.delete(f"/api/v1/patients/{pid}/clinicians/{a_id}").status_code == 204
        assert a.get(f"/api/v1/patients/{pid}").status_code == 404
        assert admin.put(f"/api/v1/patients/{pid}/clinicians/999999").status_code == 404
        assert admin.put("/api/v1/patients/999999/clinicians/1").status_code == 404
    with live.db() as db:
        rows = [(e.actor, e.action, e.target) for e in db.query(AuditEntry).order_by(AuditEntry.id)]
    assert ("dr_a", "care_team_read", f"patient/{pid}") in rows
    assert ("dr_b", "patient_read", f"patient/{pid}") in rows  # B's read once assigned
    assert ("admin", "care_team_assign", f"patient/{pid}") in rows
    assert ("admin", "care_team_unassign", f"patient/{pid}") in rows
    assert ("dr_b", "patients_list", "patients?offset=0&limit=200") in rows
    # B's refused reads are not reads: nothing of the patient reached them
    b_reads_before = [r for r in rows if r[0] == "dr_b" and r[2] == f"patient/{pid}"]
    assert b_reads_before == [("dr_b", "patient_read", f"patient/{pid}")]
