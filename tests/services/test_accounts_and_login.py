"""Accounts and the log-in gate, on a real (migrated) SQLite file with real argon2 hashes.

The gate is tried the way an attacker would: many guesses in parallel threads, guesses
after a lock-out, a guessing client next to a legitimate user.
"""

from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import pytest
from sqlalchemy import select

from myoreach.services import accounts as svc
from myoreach.services.accounts import AccountError, UnknownAccountError
from myoreach.services.login import LoginGate, LoginPolicy, LoginRefused
from myoreach.services.passwords import Passwords
from myoreach.storage import AuditEntry, User

PASSWORD = "correct-horse-battery"


class GaugedPasswords(Passwords):
    """Real argon2 checks that also record how many ran at once."""

    def __init__(self, *args: int) -> None:
        super().__init__(*args)
        self._lock = threading.Lock()
        self.running = 0
        self.most = 0

    def verify(self, password_hash: str | None, password: str) -> bool:
        with self._lock:
            self.running += 1
            self.most = max(self.most, self.running)
        try:
            return super().verify(password_hash, password)
        finally:
            with self._lock:
                self.running -= 1


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


@pytest.fixture
def factory(migrated_factory):
    pw = Passwords(1, 1024, 1)
    with migrated_factory() as db:
        for i in range(12):
            svc.create_account(db, pw, f"clin{i}", "clinician", PASSWORD, "test")
        svc.create_account(db, pw, "boss", "admin", PASSWORD, "test")
    return migrated_factory


def gate(factory, passwords: Passwords | None = None, clock=None, **policy) -> LoginGate:  # type: ignore[no-untyped-def]
    # a hash that takes a while (8 MiB, 2 passes), so parallel attempts really overlap
    return LoginGate(factory, passwords or GaugedPasswords(2, 8192, 1), LoginPolicy(**policy),
                     **({"clock": clock} if clock else {}))  # fmt: skip


def test_parallel_guesses_on_one_account_are_checked_one_at_a_time(factory) -> None:
    """The issue's reproduction: 10 concurrent guesses ran 4.4x faster than sequential ones.
    Now a second guess for an account is refused while one is checked, and after the free
    failures none is checked at all: 40 parallel guesses cost at most 5 hashes."""
    g = gate(factory, base_s=60.0, client_in_flight=64)
    with ThreadPoolExecutor(16) as pool:
        outcomes = list(pool.map(lambda i: g.attempt("clin0", f"guess{i}", f"c{i}"), range(40)))
    refused = [o for o in outcomes if isinstance(o, LoginRefused)]
    assert g.checks == 40 - len(refused) <= 5
    assert all(o is None for o in outcomes if not isinstance(o, LoginRefused))
    assert {r.reason for r in refused} <= {"locked", "in_progress"} and refused
    assert g.failures("user:clin0") == g.checks
    # the guesses one after another until the free failures are used up (the burst may have
    # had fewer checked, the others refused while one ran)
    while g.failures("user:clin0") < LoginPolicy().free_failures:
        assert g.attempt("clin0", "one-more-guess", "c0") is None
    # locked now: even the right password is not checked, and says when to come back
    checks = g.checks
    locked = g.attempt("clin0", PASSWORD, "elsewhere")
    assert isinstance(locked, LoginRefused) and locked.reason == "locked"
    assert 1 <= locked.retry_after_s <= 60 and g.checks == checks


def test_hashing_is_bounded_and_one_client_cannot_take_every_slot(factory) -> None:
    pw = GaugedPasswords(2, 8192, 1)
    g = gate(factory, pw, max_hashes=3, client_in_flight=64)
    with ThreadPoolExecutor(12) as pool:  # 12 accounts, 12 clients, all at once
        list(pool.map(lambda i: g.attempt(f"clin{i}", "wrong", f"c{i}"), range(12)))
    assert 1 <= pw.most <= 3  # never more than max_hashes argon2 checks at once
    pw2 = GaugedPasswords(2, 8192, 1)
    g2 = gate(factory, pw2, client_in_flight=2)
    with ThreadPoolExecutor(12) as pool:  # one client, 12 accounts
        outcomes = list(pool.map(lambda i: g2.attempt(f"clin{i}", "wrong", "one"), range(12)))
    assert pw2.most <= 2 and g2.checks == sum(o is None for o in outcomes)
    assert all(o.reason == "in_progress" for o in outcomes if isinstance(o, LoginRefused))


def test_a_guessing_client_does_not_slow_down_another_account(factory) -> None:
    clock = Clock()
    g = gate(factory, clock=clock, free_failures=3, client_free_failures=6, base_s=10.0)
    for i in range(3):
        assert g.attempt("clin1", f"guess{i}", "attacker") is None
    # clin1 is locked for everyone; the attacker's client is not yet (3 < 6)
    assert isinstance(g.attempt("clin1", PASSWORD, "nurse-pc"), LoginRefused)
    assert isinstance(g.attempt("clin2", PASSWORD, "nurse-pc"), User)  # another account: fine
    for i in range(3):  # spraying other accounts from the same client
        assert g.attempt(f"clin{3 + i}", "x", "attacker") is None
    refused = g.attempt("clin9", PASSWORD, "attacker")
    assert isinstance(refused, LoginRefused) and refused.retry_after_s == 10
    assert isinstance(g.attempt("clin9", PASSWORD, "nurse-pc"), User)  # not the nurse
    # the lock-out grows with each further failure, capped
    clock.t += 10.1
    assert g.attempt("clin9", "wrong", "attacker") is None  # one more failure: 7 → 20 s
    refused = g.attempt("clin9", PASSWORD, "attacker")
    assert isinstance(refused, LoginRefused) and refused.retry_after_s == 20
    # a success of the account clears the account's count, not the client's
    clock.t += 20.1
    assert isinstance(g.attempt("clin9", PASSWORD, "attacker"), User)
    assert g.failures("user:clin9") == 0 and g.failures("client:attacker") == 7
    clock.t += LoginPolicy().forget_s + 1  # a client's failures are forgotten after a while
    assert isinstance(g.attempt("clin5", PASSWORD, "attacker"), User)
    assert g.failures("client:attacker") == 0


def test_the_api_and_the_dashboard_share_one_budget_that_outlives_a_restart(factory) -> None:
    """Two gates on one database (the API's and the dashboard's processes): failures in one
    count in the other, the lock-out holds in both and in a gate started afterwards."""
    clock = Clock()
    api = gate(factory, clock=clock, free_failures=4, base_s=30.0)
    dashboard = gate(factory, clock=clock, free_failures=4, base_s=30.0)
    for i in range(2):  # two guesses through each
        assert api.attempt("clin1", f"api{i}", "10.0.0.9") is None
        assert dashboard.attempt("clin1", f"dash{i}", "tab-7") is None
    assert api.failures("user:clin1") == dashboard.failures("user:clin1") == 4
    for g in (api, dashboard, gate(factory, clock=clock, free_failures=4, base_s=30.0)):
        refused = g.attempt("clin1", PASSWORD, "nurse-pc")
        assert isinstance(refused, LoginRefused) and refused.reason == "locked", refused
        assert refused.retry_after_s == 30
    # parallel failures through both count every one (an atomic increment)
    with ThreadPoolExecutor(8) as pool:
        results = list(pool.map(lambda i: (api if i % 2 else dashboard).attempt(
            "clin2", f"g{i}", f"client-{i}"), range(8)))  # fmt: skip
    failed = sum(r is None for r in results)  # the others were refused, unchecked
    assert failed >= 2
    assert api.failures("user:clin2") == dashboard.failures("user:clin2") == failed
    # the wall clock set back an hour (the failures are stored in wall time): the lock-out
    # is still at most its own length, not an hour longer
    clock.t -= 3600
    refused = api.attempt("clin1", PASSWORD, "nurse-pc")
    assert isinstance(refused, LoginRefused) and refused.retry_after_s == 30
    clock.t += 3600
    # a success through one clears the account for both
    clock.t += 31
    assert isinstance(dashboard.attempt("clin1", PASSWORD, "nurse-pc"), User)
    assert api.failures("user:clin1") == 0


def test_every_attempt_is_audited_and_names_are_bounded(factory) -> None:
    g = gate(factory, free_failures=1, base_s=60.0)
    assert g.attempt("clin0", "wrong", "c") is None
    assert isinstance(g.attempt("clin0", PASSWORD, "c"), LoginRefused)
    assert isinstance(g.attempt("boss", PASSWORD, "d"), User)
    assert g.attempt("x" * 10_000, "y", "z" * 10_000) is None  # an absurd name: one failure
    assert all(len(k) <= 128 for k in g._failures)
    with factory() as db:
        rows = [(e.actor, e.action) for e in db.scalars(select(AuditEntry).order_by(AuditEntry.id))
                if e.target == "auth"]  # fmt: skip
    assert rows == [("clin0", "login_failed"), ("clin0", "login_refused"), ("boss", "login"),
                    ("x" * 64, "login_failed")]  # fmt: skip


@pytest.mark.parametrize(
    "policy",
    [{"free_failures": -1}, {"max_hashes": 0}, {"base_s": float("nan")}, {"max_s": float("inf")}],
)
def test_a_bad_policy_is_refused(policy) -> None:
    with pytest.raises(ValueError):
        LoginPolicy(**policy)


def test_changes_revoke_tokens_and_are_audited(factory) -> None:
    pw = Passwords(1, 1024, 1)
    with factory() as db:
        uid = db.scalar(select(User.id).where(User.username == "clin0"))
        assert uid is not None
        assert svc.authorize(db, uid, 0, ("read", "admin")).scopes == ("read",)  # role caps it
        svc.update_account(db, uid, "boss", role="admin")
        assert svc.authorize(db, uid, 0, ("read",)) is None  # the old version is revoked
        assert svc.authorize(db, uid, 1, ("read", "admin")).scopes == ("read", "admin")
        svc.update_account(db, uid, "boss", role="admin")  # no change: nothing revoked
        assert svc.authorize(db, uid, 1, ("read",)) is not None
        svc.set_password(db, pw, uid, "a-new-long-password", "clin0", own=True)
        assert svc.authorize(db, uid, 1, ("read",)) is None
        svc.revoke_tokens(db, uid, "clin0")
        svc.update_account(db, uid, "boss", active=False)
        assert svc.authorize(db, uid, 4, ("read",)) is None  # inactive, even at its version
        user = db.get(User, uid)
        assert user is not None and user.token_version == 4
        assert pw.verify(user.password_hash, "a-new-long-password")
        actions = [e.action for e in db.scalars(select(AuditEntry).where(
            AuditEntry.target == f"user:{uid}").order_by(AuditEntry.id))]  # fmt: skip
    assert actions == ["account_create", "account_update", "password_change", "tokens_revoked",
                       "account_update"]  # fmt: skip


def test_bad_changes_change_nothing(factory) -> None:
    pw = Passwords(1, 1024, 1)
    with factory() as db:
        boss = db.scalar(select(User).where(User.username == "boss"))
        assert boss is not None
        with pytest.raises(AccountError, match="last active admin"):
            svc.update_account(db, boss.id, "boss", active=False)
        with pytest.raises(AccountError, match="last active admin"):
            svc.update_account(db, boss.id, "boss", role="clinician")
        with pytest.raises(AccountError, match="role must be"):
            svc.update_account(db, boss.id, "boss", role="root")
        with pytest.raises(AccountError, match="at least 10"):
            svc.set_password(db, pw, boss.id, "short", "boss", own=False)
        with pytest.raises(UnknownAccountError):
            svc.revoke_tokens(db, 999, "boss")
        with pytest.raises(AccountError, match="already exists"):
            svc.create_account(db, pw, "boss", "admin", PASSWORD, "test")
        db.refresh(boss)
        assert (boss.role, boss.active, boss.token_version) == ("admin", True, 0)
        assert pw.verify(boss.password_hash, PASSWORD)
        # with a second admin, the first may step down
        second = svc.create_account(db, pw, "boss2", "admin", PASSWORD, "test")
        svc.update_account(db, boss.id, "boss2", role="clinician")
        with pytest.raises(AccountError, match="last active admin"):
            svc.update_account(db, second.id, "boss2", active=False)
