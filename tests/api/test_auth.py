"""Accounts, tokens and scopes over the real server."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import jwt
import pytest

from myoreach.api.security import create_access_token, decode_access_token
from myoreach.storage import AuditEntry

from .conftest import JWT_SECRET, PASSWORD, LiveServer, start_server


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
    assert claims.user_id == live.user_id("clin") and claims.version == 0
    assert claims.scopes == ("read", "write", "export")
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
        lambda: create_access_token(1, ["read"], JWT_SECRET, 900, 0, now=time.time() - 3600),
        lambda: create_access_token(1, ["read"], "another-secret-" + "y" * 40, 900, 0),
        lambda: jwt.encode(
            {
                "sub": "1",
                "ver": 0,
                "scope": "read",
                "exp": time.time() + 900,
                "iat": time.time(),
                "typ": "access",
            },
            None,
            algorithm="none",
        ),
        lambda: create_access_token(10_000, ["read"], JWT_SECRET, 900, 0),
        lambda: create_access_token(3, ["read"], JWT_SECRET, 900, 0),  # "gone", inactive
        lambda: create_access_token(1, ["read"], JWT_SECRET, 900, 7),  # a revoked version
        lambda: jwt.encode(  # a token of before: the subject was the user name
            {
                "sub": "clin",
                "scope": "read",
                "exp": time.time() + 900,
                "iat": time.time(),
                "typ": "access",
            },
            JWT_SECRET,
            algorithm="HS256",
        ),
        lambda: "not.a.jwt",
    ],
    ids=[
        "expired",
        "forged",
        "alg-none",
        "unknown-user",
        "inactive-user",
        "revoked-version",
        "username-subject",
        "garbage",
    ],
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


def _new_account(admin, name: str, role: str = "clinician") -> int:  # type: ignore[no-untyped-def]
    r = admin.post("/api/v1/users", json={"username": name, "role": role, "password": PASSWORD})
    assert r.status_code == 201, r.text
    assert r.json()["username"] == name and r.json()["active"] is True
    return int(r.json()["id"])


def test_a_role_change_or_deactivation_takes_effect_on_the_next_request(live, admin) -> None:
    """Before, an admin demoted to clinician kept ``admin`` until the token expired."""
    uid = _new_account(admin, "acting_admin", "admin")
    token = live.token("acting_admin")
    with live.client(token) as c:
        assert c.get("/api/v1/audit").status_code == 200
        assert admin.patch(f"/api/v1/users/{uid}", json={"role": "clinician"}).status_code == 200
        assert c.get("/api/v1/audit").status_code == 401  # revoked at once
    with live.client(live.token("acting_admin")) as c:  # a new log-in: the role's scopes only
        assert c.get("/api/v1/audit").status_code == 403
        assert c.get("/api/v1/patients").status_code == 200
        assert admin.patch(f"/api/v1/users/{uid}", json={"active": False}).status_code == 200
        assert c.get("/api/v1/patients").status_code == 401
    with live.client() as c:
        r = c.post("/api/v1/auth/token", data={"username": "acting_admin", "password": PASSWORD})
    assert r.status_code == 401


def test_log_out_revokes_every_token_of_the_account(live, admin) -> None:
    _new_account(admin, "leaver")
    first, second = live.token("leaver"), live.token("leaver")
    with live.client(first) as a, live.client(second) as b:
        assert a.get("/api/v1/patients").status_code == 200
        assert a.post("/api/v1/auth/logout").status_code == 204
        assert a.get("/api/v1/patients").status_code == 401
        assert b.get("/api/v1/patients").status_code == 401  # the other program's too
    with live.client(live.token("leaver")) as c:  # logging in again works
        assert c.get("/api/v1/patients").status_code == 200


def test_changing_ones_password_checks_the_old_one_and_revokes(live, admin) -> None:
    _new_account(admin, "changer")
    token = live.token("changer")
    with live.client(token) as c:
        wrong = {"current_password": "wrong-password", "new_password": "n" * 12}
        r = c.post("/api/v1/auth/password", json=wrong)
        assert r.status_code == 422 and "current password" in r.json()["error"]["message"]
        r = c.post("/api/v1/auth/password",
                   json={"current_password": PASSWORD, "new_password": "short"})  # fmt: skip
        assert r.status_code == 422
        assert c.get("/api/v1/patients").status_code == 200  # nothing changed so far
        r = c.post("/api/v1/auth/password",
                   json={"current_password": PASSWORD, "new_password": "n" * 12})  # fmt: skip
        assert r.status_code == 204
        assert c.get("/api/v1/patients").status_code == 401
    assert live.token("changer", password="n" * 12)
    with live.client() as c:
        r = c.post("/api/v1/auth/token", data={"username": "changer", "password": PASSWORD})
    assert r.status_code == 401


def test_accounts_are_managed_by_admins_only(live, admin, clin) -> None:
    assert clin.get("/api/v1/users").status_code == 403
    assert clin.post("/api/v1/users", json={"username": "sneaky", "password": PASSWORD}
                     ).status_code == 403  # fmt: skip
    names = {u["username"] for u in admin.get("/api/v1/users").json()}
    assert {"clin", "admin", "gone"} <= names
    assert "password_hash" not in admin.get("/api/v1/users").json()[0]
    uid = _new_account(admin, "temp_clin")
    assert admin.post("/api/v1/users", json={"username": "temp_clin", "password": PASSWORD}
                      ).status_code == 409  # fmt: skip
    for bad in ({"username": "x", "password": PASSWORD}, {"username": "ok_name", "password": "s"},
                {"username": "ok_name", "password": PASSWORD, "role": "root"},
                {"username": "ok_name", "password": PASSWORD, "extra": 1}):  # fmt: skip
        assert admin.post("/api/v1/users", json=bad).status_code == 422, bad
    assert admin.patch("/api/v1/users/999999", json={"active": False}).status_code == 404
    token = live.token("temp_clin")
    r = admin.post(f"/api/v1/users/{uid}/password", json={"new_password": "reset-by-admin"})
    assert r.status_code == 204
    with live.client(token) as c:
        assert c.get("/api/v1/patients").status_code == 401
    token = live.token("temp_clin", password="reset-by-admin")
    assert admin.post(f"/api/v1/users/{uid}/revoke").status_code == 204
    with live.client(token) as c:
        assert c.get("/api/v1/patients").status_code == 401
    with live.db() as db:
        actions = [e.action for e in db.query(AuditEntry).filter_by(target=f"user:{uid}")]
    assert actions == ["account_create", "password_reset", "tokens_revoked"]


def test_parallel_guesses_over_http_get_429_and_the_rest_still_log_in(tmp_path) -> None:
    """Twenty guesses at once for one account: at most the free failures are checked, every
    other answer is 429 with ``Retry-After``; another account logs in from the same client
    at once."""
    srv, server, thread = start_server(
        tmp_path, login_lockout_base_s=60.0, login_lockout_max_s=600.0, login_client_in_flight=8
    )
    try:
        gate = srv.app.state.login_gate

        def guess(i: int) -> httpx.Response:
            with srv.client() as c:
                return c.post("/api/v1/auth/token", data={"username": "clin", "password": f"g{i}"})

        with ThreadPoolExecutor(20) as pool:
            answers = list(pool.map(guess, range(20)))
        codes = [r.status_code for r in answers]
        assert set(codes) <= {401, 429} and codes.count(401) == gate.checks
        assert gate.checks <= srv.settings.login_free_failures
        assert all(int(r.headers["retry-after"]) >= 1 for r in answers if r.status_code == 429)
        assert srv.token("admin")  # another account, same client: not held up
        for i in range(srv.settings.login_free_failures):  # what the burst left, one by one
            if guess(100 + i).status_code == 429:
                break
        assert gate.failures("user:clin") == srv.settings.login_free_failures  # no more checked
        with srv.client() as c:
            r = c.post("/api/v1/auth/token", data={"username": "clin", "password": PASSWORD})
        assert r.status_code == 429 and "try again" in r.json()["error"]["message"]
    finally:
        server.should_exit = True
        thread.join(timeout=10)
