"""The authorization matrix: every operation of the OpenAPI document × every kind of caller.

:data:`RULES` is the one table of who may call what: the scope an operation needs, and
whether it concerns one patient (then only the patient's care team and admins may call it).
An operation the API serves without a rule here fails the suite (a new endpoint must be given
one), and so does an operation whose OpenAPI security declaration differs from its rule.
Then each operation is called on the real server, on a real patient and session, by an
anonymous caller, a read-only token, a clinician not on the patient's care team, one on it,
and an admin (each a fresh account, so a log-out or a revocation in one call cannot mask
another). The answer must be 401 / 403 exactly where the scope rule says, "not found" exactly
where the care-team rule hides the patient, and neither where both allow.
"""

from __future__ import annotations

import itertools

import httpx
import pytest

from myoreach.services.accounts import ROLE_SCOPES, create_account
from myoreach.services.care_teams import assign
from myoreach.services.passwords import Passwords

from .conftest import PASSWORD, LiveServer

PUBLIC = "public"
ANY = "any valid token"

#: (method, path) → the scope an operation needs (or PUBLIC, or ANY).
RULES: dict[tuple[str, str], str] = {
    ("GET", "/api/v1/health"): PUBLIC,
    ("POST", "/api/v1/auth/token"): PUBLIC,
    ("POST", "/api/v1/auth/logout"): ANY,
    ("POST", "/api/v1/auth/password"): ANY,
    ("GET", "/api/v1/users"): "admin",
    ("POST", "/api/v1/users"): "admin",
    ("PATCH", "/api/v1/users/{user_id}"): "admin",
    ("POST", "/api/v1/users/{user_id}/password"): "admin",
    ("POST", "/api/v1/users/{user_id}/revoke"): "admin",
    ("POST", "/api/v1/patients"): "write",
    ("GET", "/api/v1/patients"): "read",
    ("GET", "/api/v1/patients/{patient_id}"): "read",
    ("PATCH", "/api/v1/patients/{patient_id}"): "write",
    ("POST", "/api/v1/patients/{patient_id}/archive"): "write",
    ("POST", "/api/v1/patients/{patient_id}/restore"): "write",
    ("POST", "/api/v1/patients/{patient_id}/scores"): "write",
    ("GET", "/api/v1/patients/{patient_id}/scores"): "read",
    ("GET", "/api/v1/patients/{patient_id}/sessions"): "read",
    ("POST", "/api/v1/patients/{patient_id}/calibrations"): "write",
    ("GET", "/api/v1/patients/{patient_id}/calibrations"): "read",
    ("GET", "/api/v1/patients/{patient_id}/progress"): "read",
    ("GET", "/api/v1/patients/{patient_id}/progress.png"): "read",
    ("GET", "/api/v1/patients/{patient_id}/report.pdf"): "export",
    ("GET", "/api/v1/patients/{patient_id}/clinicians"): "read",
    ("POST", "/api/v1/patients/{patient_id}/consents"): "write",
    ("GET", "/api/v1/patients/{patient_id}/consents"): "read",
    ("POST", "/api/v1/patients/{patient_id}/consents/{consent_id}/withdraw"): "write",
    ("POST", "/api/v1/patients/{patient_id}/plans"): "write",
    ("GET", "/api/v1/patients/{patient_id}/plans"): "read",
    ("GET", "/api/v1/patients/{patient_id}/plans/today"): "read",
    ("GET", "/api/v1/patients/{patient_id}/plans/{plan_id}"): "read",
    ("PATCH", "/api/v1/patients/{patient_id}/plans/{plan_id}"): "write",
    ("GET", "/api/v1/patients/{patient_id}/plans/{plan_id}/adherence"): "read",
    ("PUT", "/api/v1/patients/{patient_id}/clinicians/{user_id}"): "admin",
    ("DELETE", "/api/v1/patients/{patient_id}/clinicians/{user_id}"): "admin",
    ("POST", "/api/v1/sessions"): "write",
    ("GET", "/api/v1/sessions/{session_id}"): "read",
    ("PUT", "/api/v1/sessions/{session_id}/notes"): "write",
    ("POST", "/api/v1/sessions/{session_id}/start"): "write",
    ("POST", "/api/v1/sessions/{session_id}/stop"): "write",
    # anyone who can see the station may stop it
    ("POST", "/api/v1/sessions/{session_id}/emergency-stop"): "read",
    ("POST", "/api/v1/sessions/{session_id}/pause"): "write",
    ("POST", "/api/v1/sessions/{session_id}/resume"): "write",
    ("GET", "/api/v1/sessions/{session_id}/trials"): "read",
    ("GET", "/api/v1/sessions/{session_id}/trials/{index}"): "read",
    ("GET", "/api/v1/sessions/{session_id}/export"): "export",
    ("GET", "/api/v1/sessions/{session_id}/report.pdf"): "export",
    ("GET", "/api/v1/models"): "read",
    ("GET", "/api/v1/models/active"): "read",
    ("POST", "/api/v1/models/{model_id}/activate"): "write",
    ("GET", "/api/v1/audit"): "admin",
    ("POST", "/api/v1/station/estop-reset"): "write",
    ("POST", "/api/v1/station/move-to"): "write",
}

#: Operations on one patient's data (by its id, or by one of its sessions): its care team's.
#: Not the emergency stop: anyone who can see the station may stop any session.
PATIENT_SCOPED: set[tuple[str, str]] = {
    key
    for key in RULES
    if ("{patient_id}" in key[1] or "{session_id}" in key[1])
    and not key[1].endswith("/emergency-stop")
}

#: caller → (role of its account, scope asked for at log-in, on the patient's care team);
#: ``None``: no token at all.
CALLERS: dict[str, tuple[str, str | None, bool] | None] = {
    "anonymous": None,
    "read-only": ("clinician", "read", True),
    "clinician not on the team": ("clinician", None, False),
    "clinician on the team": ("clinician", None, True),
    "admin": ("admin", None, False),
}


def _operations(live: LiveServer) -> dict[tuple[str, str], dict]:  # type: ignore[type-arg]
    with live.client() as c:
        spec = c.get("/openapi.json").json()
    return {(m.upper(), p): op for p, item in spec["paths"].items() for m, op in item.items()}


def _rule_in_openapi(op: dict) -> str:  # type: ignore[type-arg]
    security = op.get("security")
    if not security:
        return PUBLIC
    ((_, scopes),) = (next(iter(s.items())) for s in security)
    if not scopes:
        return ANY
    (scope,) = scopes
    return str(scope)


def test_every_operation_has_a_rule_and_openapi_declares_it(live: LiveServer) -> None:
    ops = _operations(live)
    missing = sorted(set(ops) - set(RULES))
    assert not missing, f"operations without an authorization rule in RULES: {missing}"
    gone = sorted(set(RULES) - set(ops))
    assert not gone, f"rules for operations the API no longer has: {gone}"
    declared = {key: _rule_in_openapi(op) for key, op in ops.items()}
    assert declared == RULES


def _expected(key: tuple[str, str], caller: str) -> str:
    """``401``, ``403``, ``hidden`` or ``allowed`` for ``caller`` on operation ``key``."""
    rule = RULES[key]
    if rule == PUBLIC:
        return "allowed"
    spec = CALLERS[caller]
    if spec is None:
        return "401"
    role, asked, on_team = spec
    scopes = (asked,) if asked else ROLE_SCOPES[role]
    if rule != ANY and rule not in scopes:
        return "403"
    if key in PATIENT_SCOPED and role != "admin" and not on_team:
        return "hidden"
    return "allowed"


def _answer(r: httpx.Response) -> str:
    if r.status_code in (401, 403):
        return str(r.status_code)
    if r.status_code == 404 and r.json()["error"]["message"] in HIDDEN:
        return "hidden"
    return "allowed"


HIDDEN = ("patient not found", "session not found")

#: Valid bodies of the operations that need one, so that a call reaches the care-team rule
#: (a body that fails validation is answered 422 first).
BODIES: dict[tuple[str, str], dict[str, object]] = {
    ("PATCH", "/api/v1/patients/{patient_id}"): {"diagnosis": "stroke"},
    ("POST", "/api/v1/patients/{patient_id}/scores"): {"instrument": "FMA-UE", "value": 30,
                                                       "date": "2026-12-01"},
    ("POST", "/api/v1/patients/{patient_id}/calibrations"): {"mvc": [0.5], "fs": 2000.0,
                                                             "channel_names": ["biceps"]},
    ("POST", "/api/v1/patients/{patient_id}/plans"): {"mode": "closed-loop", "paths": ["circle"],
        "sessions_per_week": 3, "passes_per_session": 2, "start_date": "2027-01-04",
        "end_date": "2027-01-31"},
    ("PATCH", "/api/v1/patients/{patient_id}/plans/{plan_id}"): {"goal": "reach further"},
    ("PUT", "/api/v1/sessions/{session_id}/notes"): {"notes": "Tired after pass 2."},
    ("POST", "/api/v1/patients/{patient_id}/consents"): {"given_on": "2026-12-02",
                                                         "scopes": ["research"]},
    ("POST", "/api/v1/patients/{patient_id}/consents/{consent_id}/withdraw"): {},
}  # fmt: skip
_counter = itertools.count()


def _token_for(live: LiveServer, caller: str, patient_id: int) -> str | None:
    spec = CALLERS[caller]
    if spec is None:
        return None
    role, asked, on_team = spec
    name = f"matrix_{role}_{next(_counter)}"
    with live.db() as db:
        user = create_account(db, Passwords(1, 1024, 1), name, role, PASSWORD, "test")
        if on_team:
            assign(db, patient_id, user.id, "test")
    return live.token(name, scope=asked)


@pytest.fixture(scope="module")
def subject(live: LiveServer, admin) -> tuple[int, int]:  # type: ignore[no-untyped-def]
    """A patient (created by an admin: no clinician on its team yet) and a session of it."""
    pid = admin.post("/api/v1/patients", json={"code": "MATRIX-1", "consent": {
        "given_on": "2026-12-01"}}).json()["id"]  # fmt: skip
    r = admin.post("/api/v1/sessions", json={"patient_id": pid, "mode": "open-loop",
                                             "path": "circle"})  # fmt: skip
    assert r.status_code == 201, r.text
    return int(pid), int(r.json()["id"])


@pytest.mark.parametrize("caller", list(CALLERS))
def test_each_caller_gets_exactly_what_the_rules_allow(
    live: LiveServer, subject: tuple[int, int], caller: str
) -> None:
    pid, sid = subject
    wrong = []
    for key in sorted(RULES):
        method, path = key
        url = path.format(
            user_id=1,
            patient_id=pid,
            session_id=sid,
            model_id=1,
            index=0,
            plan_id=1,
            consent_id=999,
        )
        with live.client(_token_for(live, caller, pid)) as c:
            r = c.request(method, url, json=BODIES.get(key))
        if _answer(r) != _expected(key, caller) or r.status_code == 500:  # 503: no station
            wrong.append((method, path, RULES[key], r.status_code, r.text[:80]))
    assert not wrong, f"{caller}: (method, path, rule, status, body) against the rules: {wrong}"
