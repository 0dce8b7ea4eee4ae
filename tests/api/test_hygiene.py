"""No patient data in the application log; unexpected errors get the common 500 body."""

from __future__ import annotations

import logging
import re
from pathlib import Path

import httpx
import pytest
from fastapi.testclient import TestClient

from myoreach.api import ApiSettings, create_app

from .conftest import LiveServer


def test_no_patient_data_in_logs(
    live: LiveServer, clin: httpx.Client, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.DEBUG)
    r = clin.post("/api/v1/patients", json={"code": "ZX-SECRET-77", "diagnosis": "rare-dx-q"})
    pid = r.json()["id"]
    assert clin.post("/api/v1/patients", json={"code": "ZX-SECRET-77"}).status_code == 409
    clin.get(f"/api/v1/patients/{pid}", params={"q": "ZX-SECRET-77"})
    clin.patch(f"/api/v1/patients/{pid}", json={"notes": "rare-dx-q again"})
    clin.post("/api/v1/patients", json={"code": "bad code ZX-SECRET-77"})
    # the server's loggers (the test's own HTTP client logs its URLs: not the app's log)
    text = "\n".join(
        r.getMessage() for r in caplog.records if not r.name.startswith(("httpx", "httpcore"))
    )
    assert "ZX-SECRET-77" not in text and "rare-dx-q" not in text
    access = [r.getMessage() for r in caplog.records if r.name == "myoreach.api.access"]
    assert "GET /api/v1/patients/{patient_id} 200" in " ".join(access)
    assert not any(re.search(r"/\d+(/|$)", m.split()[1]) for m in access)  # no concrete ids


def test_unexpected_error_is_a_plain_500(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    settings = ApiSettings(data_dir=tmp_path, jwt_secret="s" * 40, allowed_hosts=["testserver"])
    app = create_app(settings)

    @app.get("/api/v1/boom")
    def boom() -> None:
        raise RuntimeError("patient ZX-SECRET-99 exploded")

    caplog.set_level(logging.DEBUG)
    with TestClient(app, raise_server_exceptions=False) as c:
        r = c.get("/api/v1/boom")
    assert r.status_code == 500
    assert r.json() == {
        "error": {
            "status": 500,
            "code": "internal_server_error",
            "message": "internal server error",
            "detail": None,
        }
    }
    assert "ZX-SECRET-99" not in caplog.text
    assert "unhandled RuntimeError in GET /api/v1/boom" in caplog.text
