"""The authorization matrix: every operation of the OpenAPI document × every kind of caller.

:data:`RULES` is the one table of who may call what. An operation the API serves without a
rule here fails the suite (a new endpoint must be given one), and so does an operation whose
OpenAPI security declaration differs from its rule. Then each operation is called on the real
server by an anonymous caller, a read-only token, a clinician and an admin (each a fresh
account, so a log-out or a revocation in one call cannot mask another), and the answer must
be 401 / 403 exactly where the rule says, and neither where it allows.
"""

from __future__ import annotations

import itertools

import pytest

from myoreach.services.accounts import ROLE_SCOPES, create_account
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
    ("POST", "/api/v1/patients/{patient_id}/scores"): "write",
    ("GET", "/api/v1/patients/{patient_id}/scores"): "read",
    ("GET", "/api/v1/patients/{patient_id}/sessions"): "read",
    ("POST", "/api/v1/patients/{patient_id}/calibrations"): "write",
    ("GET", "/api/v1/patients/{patient_id}/calibrations"): "read",
    ("GET", "/api/v1/patients/{patient_id}/progress"): "read",
    ("GET", "/api/v1/patients/{patient_id}/progress.png"): "read",
    ("POST", "/api/v1/sessions"): "write",
    ("GET", "/api/v1/sessions/{session_id}"): "read",
    ("POST", "/api/v1/sessions/{session_id}/start"): "write",
    ("POST", "/api/v1/sessions/{session_id}/stop"): "write",
    # anyone who can see the station may stop it
    ("POST", "/api/v1/sessions/{session_id}/emergency-stop"): "read",
    ("POST", "/api/v1/sessions/{session_id}/pause"): "write",
    ("POST", "/api/v1/sessions/{session_id}/resume"): "write",
    ("GET", "/api/v1/sessions/{session_id}/trials"): "read",
    ("GET", "/api/v1/sessions/{session_id}/trials/{index}"): "read",
    ("GET", "/api/v1/sessions/{session_id}/export"): "export",
    ("GET", "/api/v1/models"): "read",
    ("GET", "/api/v1/models/active"): "read",
    ("POST", "/api/v1/models/{model_id}/activate"): "write",
    ("GET", "/api/v1/audit"): "admin",
    ("POST", "/api/v1/station/estop-reset"): "write",
    ("POST", "/api/v1/station/move-to"): "write",
}

#: caller → (role of its account, scope asked for at log-in); ``None``: no token at all.
CALLERS: dict[str, tuple[str, str | None] | None] = {
    "anonymous": None,
    "read-only": ("clinician", "read"),
    "clinician": ("clinician", None),
    "admin": ("admin", None),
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


def _expected(rule: str, caller: str) -> str:
    """``401``, ``403`` or ``allowed`` for ``caller`` on an operation needing ``rule``."""
    if rule == PUBLIC:
        return "allowed"
    spec = CALLERS[caller]
    if spec is None:
        return "401"
    role, asked = spec
    scopes = (asked,) if asked else ROLE_SCOPES[role]
    return "allowed" if rule == ANY or rule in scopes else "403"


_counter = itertools.count()


def _token_for(live: LiveServer, caller: str) -> str | None:
    spec = CALLERS[caller]
    if spec is None:
        return None
    role, asked = spec
    name = f"matrix_{role}_{next(_counter)}"
    with live.db() as db:
        create_account(db, Passwords(1, 1024, 1), name, role, PASSWORD, "test")
    return live.token(name, scope=asked)


@pytest.mark.parametrize("caller", list(CALLERS))
def test_each_caller_gets_exactly_what_the_rules_allow(live: LiveServer, caller: str) -> None:
    wrong = []
    for (method, path), rule in sorted(RULES.items()):
        url = path.format(user_id=1, patient_id=1, session_id=1, model_id=1, index=0)
        with live.client(_token_for(live, caller)) as c:
            r = c.request(method, url)
        got = str(r.status_code) if r.status_code in (401, 403) else "allowed"
        if got != _expected(rule, caller) or r.status_code == 500:  # 503: no station here
            wrong.append((method, path, rule, r.status_code))
    assert not wrong, f"{caller}: (method, path, rule, status) against the rules: {wrong}"
