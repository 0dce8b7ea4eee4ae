"""Patients' consents: the one set of rules the API, the dashboard and the session service
follow.

A clinic records a patient's informed consent as given on a day (not in the future), with
what it covers (:data:`~myoreach.storage.people.CONSENT_SCOPES`: ``treatment`` for robot
sessions, ``data_export`` for the session data leaving the station, ``research`` for use in
studies), who recorded it and a note (where the signed form is kept). A consent is withdrawn,
not deleted: the row keeps its history.

A patient's **first and every later session needs a treatment consent in force**
(:func:`require_consent`, called by :func:`myoreach.services.sessions.plan_session`): given
on or before today and not withdrawn. The station's own virtual patient is a simulation, not
a person; its consent is recorded by the station when it is registered
(:func:`myoreach.services.patients.station_patient`).

Every function takes an open SQLAlchemy session, validates its input first (bad input raises
:class:`ConsentRuleError` and writes nothing), commits its own change and writes one audit
entry (ids only).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, date, datetime
from typing import Final

from sqlalchemy import select
from sqlalchemy.orm import Session

from myoreach.services.audit import record_audit
from myoreach.services.errors import RuleError
from myoreach.storage.people import CONSENT_SCOPES, Consent, Patient

#: Longest note [characters].
MAX_NOTE: Final[int] = 1000
#: The scope a session needs.
TREATMENT: Final[str] = "treatment"
#: The scope an export of the patient's session data (CSV, JSON, EDF+) needs.
DATA_EXPORT: Final[str] = "data_export"


class ConsentRuleError(RuleError):
    """A consent request that breaks a rule, or a session without consent; nothing written."""


@dataclass(frozen=True)
class ConsentFields:
    """A consent as recorded: the day it was given (UTC date), its scopes, a note."""

    given_on: date
    scopes: tuple[str, ...] = (TREATMENT,)
    note: str = ""


def _today() -> date:
    return datetime.now(UTC).date()


def check_consent(f: ConsentFields, today: date | None = None) -> ConsentFields:
    """The consent, checked whole (scopes in :data:`CONSENT_SCOPES` order, note stripped).

    Raises:
        ConsentRuleError: ``invalid``: not a date, a day after ``today``, no scope or an
            unknown one, a note longer than :data:`MAX_NOTE`.
    """
    today = today or _today()
    if not isinstance(f.given_on, date) or isinstance(f.given_on, datetime):
        raise ConsentRuleError("invalid", "given_on must be a date (YYYY-MM-DD)")
    if f.given_on > today:
        raise ConsentRuleError("invalid", f"a consent cannot be given in the future ({f.given_on})")
    scopes = tuple(f.scopes) if isinstance(f.scopes, list | tuple) else ()
    if not scopes:
        raise ConsentRuleError(
            "invalid", f"a consent covers one or more of {', '.join(CONSENT_SCOPES)}"
        )
    unknown = sorted(set(scopes) - set(CONSENT_SCOPES))
    if unknown:
        raise ConsentRuleError(
            "invalid", f"unknown scope {unknown[0]!r}: scopes are {', '.join(CONSENT_SCOPES)}"
        )
    note = f.note.strip() if isinstance(f.note, str) else None
    if note is None or len(note) > MAX_NOTE:
        raise ConsentRuleError("invalid", f"note must be a text of at most {MAX_NOTE} characters")
    ordered = tuple(s for s in CONSENT_SCOPES if s in scopes)
    return replace(f, scopes=ordered, note=note)


def consent_row(patient_id: int, checked: ConsentFields, actor: str) -> Consent:
    """The row of a consent already checked by :func:`check_consent` (not added)."""
    return Consent(patient_id=patient_id, given_on=checked.given_on, scopes=list(checked.scopes),
                   note=checked.note, recorded_by=actor[:64])  # fmt: skip


def record_consent(db: Session, patient_id: int, f: ConsentFields, *, actor: str) -> Consent:
    """Record a patient's consent, audited ``consent_record`` by ``actor``.

    Raises:
        ConsentRuleError: ``invalid`` (:func:`check_consent`), ``not_found`` (patient).
    """
    f = check_consent(f)
    if db.get(Patient, patient_id) is None:
        raise ConsentRuleError("not_found", f"no patient {patient_id}")
    consent = consent_row(patient_id, f, actor)
    db.add(consent)
    db.commit()
    record_audit(db, actor[:64], "consent_record", f"patient/{patient_id}/consent/{consent.id}")
    return consent


def withdraw_consent(
    db: Session, patient_id: int, consent_id: int, *, on: date | None = None, actor: str
) -> Consent:
    """Withdraw a consent from ``on`` (default today), audited ``consent_withdraw``; the row
    stays with its history.

    Raises:
        ConsentRuleError: ``not_found`` (no such consent of the patient), ``conflict``
            (already withdrawn), ``invalid`` (a day before it was given, or in the future).
    """
    consent = db.get(Consent, consent_id)
    if consent is None or consent.patient_id != patient_id:
        raise ConsentRuleError("not_found", f"patient {patient_id} has no consent {consent_id}")
    if consent.withdrawn_on is not None:
        raise ConsentRuleError("conflict", f"consent {consent_id} was withdrawn on "
                               f"{consent.withdrawn_on}")  # fmt: skip
    on = on or _today()
    if not consent.given_on <= on <= _today():
        raise ConsentRuleError(
            "invalid", f"a withdrawal falls between {consent.given_on} and today, not on {on}"
        )
    consent.withdrawn_on = on
    consent.withdrawn_by = actor[:64]
    db.commit()
    record_audit(db, actor[:64], "consent_withdraw", f"patient/{patient_id}/consent/{consent.id}")
    return consent


def consents_of(db: Session, patient_id: int) -> Sequence[Consent]:
    """The patient's consents, latest given first."""
    q = select(Consent).where(Consent.patient_id == patient_id)
    return db.scalars(q.order_by(Consent.given_on.desc(), Consent.id.desc())).all()


def in_force(db: Session, patient_id: int, scope: str, day: date | None = None) -> Consent | None:
    """The patient's consent covering ``scope`` in force on ``day`` (default today): given
    on or before it and not withdrawn by then; the latest given if several."""
    day = day or _today()
    for c in consents_of(db, patient_id):
        if (
            scope in c.scopes
            and c.given_on <= day
            and (c.withdrawn_on is None or c.withdrawn_on > day)
        ):
            return c
    return None


def require_consent(db: Session, patient: Patient, scope: str = TREATMENT) -> Consent:
    """The consent in force that covers ``scope`` for ``patient`` today.

    Raises:
        ConsentRuleError: ``conflict`` when there is none.
    """
    consent = in_force(db, patient.id, scope)
    if consent is None:
        raise ConsentRuleError(
            "conflict",
            f"patient {patient.code} has no {scope.replace('_', ' ')} consent on record: "
            "record the patient's consent (the day it was given, what it covers) first",
        )
    return consent
