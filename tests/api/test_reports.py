"""``GET /sessions/{id}/report.pdf`` and ``GET /patients/{id}/report.pdf``: printable PDF
reports through the live API (real uvicorn, real SQLite), read back with pypdf."""

from __future__ import annotations

import io
from datetime import UTC, datetime

import httpx
from pypdf import PdfReader

from .conftest import LiveServer
from .seed import add_patient, add_session, add_time_series, metrics_row


def pdf_text(r: httpx.Response) -> str:
    assert r.status_code == 200, r.text
    assert r.headers["content-type"] == "application/pdf"
    assert r.headers["content-disposition"].startswith("attachment; filename=")
    pages = PdfReader(io.BytesIO(r.content)).pages
    return " ".join(" ".join(p.extract_text() or "" for p in pages).split())


def audits(admin: httpx.Client, target: str) -> list[dict]:  # type: ignore[type-arg]
    items = admin.get("/api/v1/audit", params={"limit": 200, "action": "report"}).json()["items"]
    return [e for e in items if e["target"] == target]


def test_a_session_report_is_a_pdf_of_its_passes_and_is_audited(
    clin: httpx.Client, admin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "REP-1")
    sid = add_session(live.db, pid, path="circle", mode="closed-loop",
                      trial_metrics=[metrics_row(0.612, 0.9345, 1.21, -2.9, None)])  # fmt: skip
    add_time_series(live.db, sid, seconds=1.0)
    text = pdf_text(clin.get(f"/api/v1/sessions/{sid}/report.pdf"))
    assert "REP-1" in text and f"#{sid}" in text and "2026-03-01 10:00 UTC" in text
    assert "Smoothness (λs)" in text and "0.61" in text and "0.934" in text and "1.21" in text
    assert "0.54" in text  # the paper's λs for the closed-loop circle
    [entry] = audits(admin, f"session/{sid}")
    assert entry["actor"] == "clin" and entry["detail"] == {"format": "pdf"}


def test_a_patient_report_covers_the_asked_period(
    clin: httpx.Client, admin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "REP-2")
    for day, s in [(2, 0.50), (9, 0.55), (20, 0.60)]:
        add_session(live.db, pid, started=datetime(2026, 5, day, 9, tzinfo=UTC),
                    trial_metrics=[metrics_row(s, 0.9, 1.1, -3.0, None)])  # fmt: skip
    r = clin.get(f"/api/v1/patients/{pid}/report.pdf", params={"from": "2026-05-01",
                                                               "to": "2026-05-10"})  # fmt: skip
    text = pdf_text(r)
    assert "REP-2" in text and "2026-05-01 to 2026-05-10" in text and "Sessions (2)" in text
    assert "2026-05-09" in text and "2026-05-20" not in text
    assert "Smoothness: improving" in text
    [entry] = audits(admin, f"patient/{pid}")
    assert entry["detail"] == {"format": "pdf", "from": "2026-05-01", "to": "2026-05-10"}


def test_bad_report_requests_are_refused_and_not_audited(
    clin: httpx.Client, admin: httpx.Client, live: LiveServer
) -> None:
    pid = add_patient(live.db, "REP-3")
    stranger = add_patient(live.db, "REP-HIDDEN", team=())  # not on clin's care team
    bad = [
        (f"/api/v1/patients/{pid}/report.pdf", {"from": "2026-05-10", "to": "2026-05-01"}, 422),
        (f"/api/v1/patients/{pid}/report.pdf", {"from": "yesterday"}, 422),
        (f"/api/v1/patients/{stranger}/report.pdf", {}, 404),
        ("/api/v1/sessions/999999/report.pdf", {}, 404),
    ]
    for url, params, status in bad:
        r = clin.get(url, params=params)
        assert r.status_code == status, (url, r.text)
        assert r.headers["content-type"] == "application/json"
    assert "after it ends" in clin.get(bad[0][0], params=bad[0][1]).json()["error"]["message"]
    assert audits(admin, f"patient/{pid}") == [] and audits(admin, f"patient/{stranger}") == []
    read_only = live.client(live.token("clin", scope="read"))
    assert read_only.get(f"/api/v1/patients/{pid}/report.pdf").status_code == 403
