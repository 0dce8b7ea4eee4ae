"""Accounts tab of the clinician dashboard, for admins: accounts, care teams, the audit log.

Every change goes through :mod:`myoreach.services.accounts` (the API's and the CLI's rules:
user-name and password rules, the last active admin kept, each change audited and the
account's log-ins revoked at once). The audit log is paged and filtered by account and
action, as ``GET /api/v1/audit`` is.
"""

from __future__ import annotations

from collections.abc import Callable

import viser
from sqlalchemy import select
from sqlalchemy.orm import Session, sessionmaker

from myoreach.services.accounts import (
    AccountError,
    create_account,
    list_accounts,
    revoke_tokens,
    set_password,
    update_account,
)
from myoreach.services.audit import list_audit
from myoreach.services.care_teams import CareTeamError, assign, team, unassign
from myoreach.services.passwords import Passwords
from myoreach.storage import USER_ROLES, AuditEntry, Patient, User

NO_ACCOUNT = "(none)"
AUDIT_PAGE = 20
"""Audit entries per page."""


def accounts_table(users: list[User]) -> str:
    """Markdown table of ``users``: id, name, role, active, created (UTC)."""
    rows = [
        f"| {u.id} | {u.username} | {u.role} | {'yes' if u.active else '**no**'} | "
        f"{u.created_at:%Y-%m-%d} |"
        for u in users
    ]
    return "\n".join(
        ["| id | user name | role | may log in | created |", "|---|---|---|---|---|", *rows]
    )


def audit_table(entries: list[AuditEntry], offset: int, total: int) -> str:
    """Markdown table of one page of the audit log, with its position in the whole."""
    if not entries:
        return "_No audit entries match._"
    rows = [f"| {e.at:%Y-%m-%d %H:%M:%S} | {e.actor} | {e.action} | {e.target} |" for e in entries]
    head = f"Entries {offset + 1}–{offset + len(entries)} of {total}, newest first (UTC)."
    return "\n".join([head, "", "| when | who | action | on |", "|---|---|---|---|", *rows])


class AccountsPanel:
    """Builds the accounts widgets in ``client``'s GUI (call inside a tab context).

    Args:
        client: the logged-in browser tab (an admin's).
        session_factory: database sessions.
        passwords: the argon2 hasher for new passwords.
        actor: the admin's user name (for the audit log).
        touch: called on every interaction (resets the idle timer).
    """

    def __init__(
        self,
        client: viser.ClientHandle,
        session_factory: sessionmaker[Session],
        passwords: Passwords,
        actor: str,
        touch: Callable[[], None],
    ) -> None:
        self._factory = session_factory
        self._passwords = passwords
        self.actor = actor
        self._touch = touch
        self._ids: dict[str, int] = {}
        self._patients: dict[str, int] = {}
        self._audit_offset = 0
        gui = client.gui
        self.table = gui.add_markdown("")
        self.choice = gui.add_dropdown("Account", options=(NO_ACCOUNT,))
        self.role = gui.add_dropdown("Role", options=USER_ROLES, initial_value="clinician")
        self.set_role_button = gui.add_button("Set role")
        self.deactivate_button = gui.add_button("Deactivate")
        self.activate_button = gui.add_button("Activate")
        self.reset_password = gui.add_text("New password", "", hint="At least 10 characters")
        self.reset_button = gui.add_button("Reset password")
        self.revoke_button = gui.add_button("End all log-ins")
        with gui.add_folder("Care teams"):
            self.team_patient = gui.add_dropdown("Patient of the team", options=(NO_ACCOUNT,))
            self.assign_button = gui.add_button("Add account to the care team")
            self.unassign_button = gui.add_button("Remove account from the care team")
            self.team = gui.add_markdown("")
        with gui.add_folder("New account"):
            self.new_username = gui.add_text("User name", "", hint="3-64 of A-Z a-z 0-9 _ . -")
            self.new_role = gui.add_dropdown(
                "New account role", options=USER_ROLES, initial_value="clinician"
            )
            self.new_password = gui.add_text("First password", "", hint="At least 10 characters")
            self.create_button = gui.add_button("Create account")
        self.message = gui.add_markdown("")
        with gui.add_folder("Audit log", expand_by_default=False):
            self.audit_actor = gui.add_text("Who", "", hint="An account name (empty: everyone)")
            self.audit_action = gui.add_text("Action", "", hint="e.g. login, export, account")
            self.audit_newer = gui.add_button("Newer")
            self.audit_older = gui.add_button("Older")
            self.audit = gui.add_markdown("")

        self.set_role_button.on_click(lambda _: self._do(self._set_role))
        self.deactivate_button.on_click(lambda _: self._do(lambda: self._set_active(False)))
        self.activate_button.on_click(lambda _: self._do(lambda: self._set_active(True)))
        self.reset_button.on_click(lambda _: self._do(self._reset))
        self.revoke_button.on_click(lambda _: self._do(self._revoke))
        self.create_button.on_click(lambda _: self._do(self._create))
        self.assign_button.on_click(lambda _: self._do(lambda: self._team_change(True)))
        self.unassign_button.on_click(lambda _: self._do(lambda: self._team_change(False)))
        self.team_patient.on_update(lambda _: self._show_team())
        self.audit_actor.on_update(lambda _: self._page_audit(0))
        self.audit_action.on_update(lambda _: self._page_audit(0))
        self.audit_newer.on_click(lambda _: self._page_audit(self._audit_offset - AUDIT_PAGE))
        self.audit_older.on_click(lambda _: self._page_audit(self._audit_offset + AUDIT_PAGE))
        self.refresh()

    @property
    def password_fields(self) -> tuple[viser.GuiTextHandle, viser.GuiTextHandle]:
        """The fields that hold passwords (shown masked by the page's script)."""
        return (self.reset_password, self.new_password)

    def refresh(self) -> None:
        """Re-read the accounts and the current page of the audit log."""
        with self._factory() as db:
            users = list_accounts(db)
        self.table.content = accounts_table(users)
        self._ids = {u.username: u.id for u in users}
        current = self.choice.value
        self.choice.options = tuple(self._ids) or (NO_ACCOUNT,)
        if current in self._ids:
            self.choice.value = current  # type: ignore[misc]  # viser's setter follows another def
        with self._factory() as db:
            self._patients = {
                p.code: p.id for p in db.scalars(select(Patient).order_by(Patient.code))
            }
        chosen = self.team_patient.value
        self.team_patient.options = tuple(self._patients) or (NO_ACCOUNT,)
        if chosen in self._patients:
            self.team_patient.value = chosen  # type: ignore[misc]  # viser's setter follows another def
        self._show_team()
        self._page_audit(self._audit_offset)

    def _show_team(self) -> None:
        pid = self._patients.get(self.team_patient.value)
        if pid is None:
            self.team.content = "_No patient yet._"
            return
        with self._factory() as db:
            names = [u.username for u in team(db, pid)]
        who = ", ".join(names) if names else "nobody yet (admins only)"
        self.team.content = f"Care team of **{self.team_patient.value}**: {who}"

    def _team_change(self, add: bool) -> str:
        uid = self._chosen()
        pid = self._patients.get(self.team_patient.value)
        if pid is None:
            raise AccountError("choose a patient first")
        with self._factory() as db:
            try:
                changed = (assign if add else unassign)(db, pid, uid, self.actor)
            except CareTeamError as e:
                raise AccountError(str(e)) from e
        name, code = self.choice.value, self.team_patient.value
        if add:
            return (
                f"**{name}** is on the care team of {code}." if changed else f"{name} already was."
            )
        return (
            f"**{name}** is off the care team of {code}." if changed else f"{name} was not on it."
        )

    def _page_audit(self, offset: int) -> None:
        self._touch()
        actor = self.audit_actor.value.strip()[:64]
        action = self.audit_action.value.strip()[:64]
        offset = max(0, offset)
        with self._factory() as db:
            entries, total = list_audit(db, offset, AUDIT_PAGE, actor=actor, action=action)
            if offset >= total > 0:  # past the end: the last page
                offset = (total - 1) // AUDIT_PAGE * AUDIT_PAGE
                entries, total = list_audit(db, offset, AUDIT_PAGE, actor=actor, action=action)
        self._audit_offset = offset
        self.audit.content = audit_table(entries, offset, total)

    def _do(self, action: Callable[[], str]) -> None:
        """Run one change; show what it did or why it was refused; re-read the lists."""
        self._touch()
        try:
            self.message.content = action()
        except AccountError as e:
            self.message.content = f"**Not changed:** {e}"
        self.refresh()

    def _chosen(self) -> int:
        uid = self._ids.get(self.choice.value)
        if uid is None:
            raise AccountError("choose an account first")
        return uid

    def _set_role(self) -> str:
        uid, role = self._chosen(), self.role.value
        with self._factory() as db:
            user = update_account(db, uid, self.actor, role=role)
            return f"**{user.username}** is now {user.role}; their log-ins were ended."

    def _set_active(self, active: bool) -> str:
        uid = self._chosen()
        with self._factory() as db:
            user = update_account(db, uid, self.actor, active=active)
            if active:
                return f"**{user.username}** may log in again."
            return f"**{user.username}** is deactivated and logged out everywhere."

    def _reset(self) -> str:
        uid, password = self._chosen(), self.reset_password.value
        self.reset_password.value = ""  # type: ignore[misc]  # viser's setter follows another def
        with self._factory() as db:
            user = set_password(db, self._passwords, uid, password, self.actor, own=False)
            return f"New password set for **{user.username}**; their log-ins were ended."

    def _revoke(self) -> str:
        uid = self._chosen()
        with self._factory() as db:
            revoke_tokens(db, uid, self.actor, "ended by an admin (dashboard)")
        return f"Every log-in of **{self.choice.value}** was ended."

    def _create(self) -> str:
        name, role, password = (
            self.new_username.value.strip(),
            self.new_role.value,
            self.new_password.value,
        )
        self.new_password.value = ""  # type: ignore[misc]  # viser's setter follows another def
        with self._factory() as db:
            user = create_account(db, self._passwords, name, role, password, self.actor)
        self.new_username.value = ""  # type: ignore[misc]  # viser's setter follows another def
        return f"Created {user.role} **{user.username}**."
