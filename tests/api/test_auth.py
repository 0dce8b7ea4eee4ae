"""Accounts, tokens and scopes over the real server."""

from __future__ import annotations

import time

import jwt
import pytest

from myoreach.api.security import create_access_token, decode_access_token

from .conftest import JWT_SECRET, PASSWORD, LiveServer


def _ops(live: LiveServer) -> list[tuple[str, str]]:
    with live.client() as c:
        spec = c.get("/openapi.json").json()
    return [(m.upper(), p) for p, item in spec["paths"].items() for m in item]


def test_health_is_open_and_everything_else_needs_a_token(live: LiveServer) -> None:
    ops = _ops(live)
    assert len(ops) >= 20
    with live.client() as c:
        assert c.get("/api/v1/health").status_code == 200
        for method, path in ops:
            if path in ("/api/v1/health", "/api/v1/auth/token"):
                continue
            r = c.request(
                method,
                path.replace("{", "")
                .replace("}", "")
                .replace("patient_id", "1")
                .replace("session_id", "1")
                .replace("model_id", "1")
                .replace("index", "0"),
            )
            assert r.status_code == 401, (method, path, r.status_code)
            assert r.headers["www-authenticate"].startswith("Bearer")
            assert r.json()["error"]["code"] == "unauthorized"


def test_login_grants_role_scopes(live: LiveServer) -> None:
    with live.client() as c:
        r = c.post("/api/v1/auth/token", data={"username": "clin", "password": PASSWORD})
    assert r.status_code == 200
    body = r.json()
    assert body["token_type"] == "bearer"
    assert body["expires_in"] == 900
    assert body["scope"] == "read write export"
    claims = decode_access_token(body["access_token"], JWT_SECRET)
    assert claims.subject == "clin" and claims.scopes == ("read", "write", "export")
    assert 890 <= claims.expires_at - time.time() <= 901
    admin = decode_access_token(live.token("admin"), JWT_SECRET)
    assert "admin" in admin.scopes
    # asking for admin as a clinician grants nothing beyond the role
    assert decode_access_token(live.token("clin", scope="read admin"), JWT_SECRET).scopes == (
        "read",
    )


def test_wrong_credentials_do_not_say_which_part(live: LiveServer) -> None:
    with live.client() as c:
        bad_pw = c.post("/api/v1/auth/token", data={"username": "admin", "password": "nope"})
        bad_user = c.post("/api/v1/auth/token", data={"username": "nobody", "password": "x"})
        inactive = c.post("/api/v1/auth/token", data={"username": "gone", "password": PASSWORD})
    for r in (bad_pw, bad_user, inactive):
        assert r.status_code == 401
    assert bad_pw.json() == bad_user.json() == inactive.json()
    assert "password" in bad_pw.json()["error"]["message"]  # "username or password"


def test_repeated_failures_are_slowed_down(live: LiveServer) -> None:
    throttle = live.app.state.login_throttle
    key = "user:victim"
    assert throttle.delay_for(key) == 0.0
    with live.client() as c:
        for _ in range(live.settings.login_free_failures + 2):
            r = c.post("/api/v1/auth/token", data={"username": "victim", "password": "x"})
            assert r.status_code == 401
    assert throttle.failures(key) == live.settings.login_free_failures + 2
    assert throttle.delay_for(key) == pytest.approx(
        min(live.settings.login_delay_max_s, live.settings.login_delay_base_s * 4)
    )


def test_throttle_growth_and_reset() -> None:
    from myoreach.api.security import LoginThrottle

    t = LoginThrottle(free_failures=2, base_s=0.5, max_s=3.0)
    delays = []
    for _ in range(6):
        delays.append(t.delay_for("k"))
        t.record_failure("k")
    assert delays == [0.0, 0.0, 0.5, 1.0, 2.0, 3.0]
    t.reset("k")
    assert t.delay_for("k") == 0.0


def test_read_only_token_cannot_write_export_or_audit(live: LiveServer) -> None:
    token = live.token("clin", scope="read")
    with live.client(token) as c:
        assert c.get("/api/v1/patients").status_code == 200
        r = c.post("/api/v1/patients", json={"code": "RO-1"})
        assert r.status_code == 403 and "write" in r.json()["error"]["message"]
        assert c.get("/api/v1/sessions/1/export", params={"format": "csv"}).status_code == 403
        assert c.get("/api/v1/audit").status_code == 403
    with live.client(live.token("clin")) as c:
        assert c.get("/api/v1/audit").status_code == 403  # clinicians hold no admin scope


@pytest.mark.parametrize(
    "make",
    [
        lambda: create_access_token("clin", ["read"], JWT_SECRET, 900, now=time.time() - 3600),
        lambda: create_access_token("clin", ["read"], "another-secret-" + "y" * 40, 900),
        lambda: jwt.encode(
            {
                "sub": "clin",
                "scope": "read",
                "exp": time.time() + 900,
                "iat": time.time(),
                "typ": "access",
            },
            None,
            algorithm="none",
        ),
        lambda: create_access_token("nobody", ["read"], JWT_SECRET, 900),
        lambda: create_access_token("gone", ["read"], JWT_SECRET, 900),
        lambda: "not.a.jwt",
    ],
    ids=["expired", "forged", "alg-none", "unknown-user", "inactive-user", "garbage"],
)
def test_bad_tokens_get_401(live: LiveServer, make) -> None:
    with live.client(make()) as c:
        r = c.get("/api/v1/patients")
    assert r.status_code == 401
    assert r.json()["error"]["status"] == 401


def test_tampered_token_gets_401(live: LiveServer) -> None:
    token = live.token("clin", scope="read")
    header, _payload, sig = token.split(".")
    forged_payload = jwt.utils.base64url_encode(
        b'{"sub":"admin","scope":"read write export admin","exp":9999999999,"iat":1,"typ":"access"}'
    ).decode()
    with live.client(f"{header}.{forged_payload}.{sig}") as c:
        assert c.get("/api/v1/audit").status_code == 401
