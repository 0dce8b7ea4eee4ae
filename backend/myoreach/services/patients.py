"""Patients and their clinical scores: the one set of rules the API, the dashboard, the CLI
and the station follow.

A patient is known only by a pseudonymous code (:data:`CODE_PATTERN`: letters, digits,
``-`` and ``_``, so a name with a space or an accent cannot be typed in by mistake). The
code never changes. A patient is archived (:func:`archive_patient`) rather than deleted:
every record stays, and it gets no new session or plan until restored. Demographics follow
the paper's Table 2 with the limits of :data:`LIMITS`; sex and affected side are one of
:data:`~myoreach.storage.people.SEXES` and :data:`~myoreach.storage.people.SIDES`.

Every function takes an open SQLAlchemy session, validates its whole input first (bad input
raises :class:`PatientRuleError` and writes nothing), commits its own change and writes one
audit entry (ids only, never patient data).
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from datetime import UTC, date, datetime
from typing import Any, Final

from sqlalchemy import select
from sqlalchemy.exc import IntegrityError
from sqlalchemy.orm import Session

from myoreach.services import consents
from myoreach.services.audit import record_audit
from myoreach.services.care_teams import assign
from myoreach.services.errors import RuleError
from myoreach.storage.people import CONSENT_SCOPES, SEXES, SIDES, ClinicalScore, Patient
from myoreach.storage.sessions import TrainingSession

#: A patient code: 1 to 64 letters, digits, ``-`` or ``_`` (pseudonymous, never a name).
CODE_PATTERN: Final[str] = r"^[A-Za-z0-9_-]{1,64}$"
_CODE = re.compile(CODE_PATTERN)


@dataclass(frozen=True)
class Limits:
    """The accepted ranges: age [years], height [cm], weight [kg], text lengths [characters],
    a clinical score's magnitude."""

    age: tuple[int, int] = (0, 150)
    max_height_cm: float = 300.0
    max_weight_kg: float = 500.0
    max_diagnosis: int = 255
    max_notes: int = 10_000
    max_instrument: int = 64
    max_score: float = 1e6


#: The one set of limits (the API's schemas quote them; the database checks a subset).
LIMITS: Final[Limits] = Limits()

#: Upper-limb scales a clinic commonly records, with the range of their total score: Fugl-Meyer
#: upper extremity (0–66), Action Research Arm Test (0–57), Box and Block Test (blocks in a
#: minute), Modified Ashworth Scale (0–4, "1+" entered as 1.5). Another instrument's name is
#: accepted with the general limit only.
INSTRUMENT_RANGES: Final[dict[str, tuple[float, float]]] = {
    "FMA-UE": (0.0, 66.0),
    "ARAT": (0.0, 57.0),
    "BBT": (0.0, 150.0),
    "MAS": (0.0, 4.0),
}


class PatientRuleError(RuleError):
    """A patient or score request that breaks a rule; nothing was written."""


@dataclass(frozen=True)
class PatientFields:
    """A patient's editable fields. Age [years], height [cm], weight [kg]; ``None``: unknown."""

    age: int | None = None
    sex: str = "unknown"
    height_cm: float | None = None
    weight_kg: float | None = None
    affected_side: str = "none"
    diagnosis: str = ""
    notes: str = ""


@dataclass(frozen=True)
class ScoreFields:
    """A clinical score: instrument (e.g. ``FMA-UE``), value, date of the assessment."""

    instrument: str
    value: float
    date: date


_FIELD_NAMES: Final[frozenset[str]] = frozenset(f.name for f in fields(PatientFields))


def check_code(code: str) -> str:
    """The code, stripped of surrounding blanks.

    Raises:
        PatientRuleError: ``invalid`` unless it matches :data:`CODE_PATTERN`.
    """
    stripped = code.strip() if isinstance(code, str) else ""
    if not _CODE.fullmatch(stripped):
        raise PatientRuleError(
            "invalid",
            "patient code must be 1 to 64 letters, digits, '-' or '_' "
            "(a pseudonymous code such as P001, never a name)",
        )
    return stripped


def _positive(name: str, value: float | None, most: float, unit: str) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise PatientRuleError("invalid", f"{name} must be a number of {unit}")
    if not (math.isfinite(value) and 0 < value <= most):
        raise PatientRuleError("invalid", f"{name} must be above 0 and at most {most:g} {unit}")
    return float(value)


def _text(name: str, value: str, most: int) -> str:
    if not isinstance(value, str):
        raise PatientRuleError("invalid", f"{name} must be text")
    stripped = value.strip()
    if len(stripped) > most:
        raise PatientRuleError("invalid", f"{name} must be at most {most} characters")
    return stripped


def check_fields(f: PatientFields) -> PatientFields:
    """The fields with text stripped and numbers as floats.

    Raises:
        PatientRuleError: ``invalid``, naming the first field out of its range.
    """
    low, high = LIMITS.age
    if f.age is not None and (
        isinstance(f.age, bool) or not isinstance(f.age, int) or not low <= f.age <= high
    ):
        raise PatientRuleError("invalid", f"age must be a whole number of years, {low} to {high}")
    if f.sex not in SEXES:
        raise PatientRuleError("invalid", f"sex must be one of {', '.join(SEXES)}")
    if f.affected_side not in SIDES:
        raise PatientRuleError("invalid", f"affected side must be one of {', '.join(SIDES)}")
    return replace(
        f,
        height_cm=_positive("height", f.height_cm, LIMITS.max_height_cm, "cm"),
        weight_kg=_positive("weight", f.weight_kg, LIMITS.max_weight_kg, "kg"),
        diagnosis=_text("diagnosis", f.diagnosis, LIMITS.max_diagnosis),
        notes=_text("notes", f.notes, LIMITS.max_notes),
    )


def check_score(s: ScoreFields) -> ScoreFields:
    """The score with its instrument stripped.

    Raises:
        PatientRuleError: ``invalid``: empty or over-long instrument, a value that is not a
            finite number within ±:attr:`Limits.max_score`, or a date that is not a date.
    """
    instrument = _text("instrument", s.instrument, LIMITS.max_instrument)
    if not instrument:
        raise PatientRuleError("invalid", "instrument must not be empty (e.g. FMA-UE)")
    v = s.value
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise PatientRuleError("invalid", "score value must be a finite number")
    if abs(v) > LIMITS.max_score:
        raise PatientRuleError("invalid", f"score value must be within ±{LIMITS.max_score:g}")
    span = INSTRUMENT_RANGES.get(instrument)
    if span is not None and not span[0] <= v <= span[1]:
        raise PatientRuleError(
            "invalid", f"a {instrument} score is {span[0]:g} to {span[1]:g}, got {v:g}"
        )
    if not isinstance(s.date, date):
        raise PatientRuleError("invalid", "score date must be a date")
    return ScoreFields(instrument=instrument, value=float(v), date=s.date)


def patient_or_error(db: Session, patient_id: int) -> Patient:
    """The patient row.

    Raises:
        PatientRuleError: ``not_found``.
    """
    patient = db.get(Patient, patient_id)
    if patient is None:
        raise PatientRuleError("not_found", f"no patient with id {patient_id}")
    return patient


def create_patient(
    db: Session,
    code: str,
    f: PatientFields | None = None,
    *,
    actor: str,
    creator_id: int | None = None,
    scores: Sequence[ScoreFields] = (),
    consent: consents.ConsentFields | None = None,
) -> Patient:
    """Register a patient, with optional clinical scores and the consent recorded at
    registration, audited as ``actor``; the account ``creator_id`` (if given) joins the
    patient's care team. All of it is written together, or nothing.

    Raises:
        PatientRuleError: ``invalid`` (code, a field or a score), ``conflict`` (code taken).
        ConsentRuleError: ``invalid`` consent.
    """
    code = check_code(code)
    v = check_fields(f or PatientFields())
    checked = [check_score(s) for s in scores]
    given = None if consent is None else consents.check_consent(consent)
    patient = Patient(code=code, **{name: getattr(v, name) for name in _FIELD_NAMES})
    patient.scores = [
        ClinicalScore(instrument=s.instrument, value=s.value, date=s.date) for s in checked
    ]
    db.add(patient)
    row = None
    try:
        db.flush()  # the id, for its first care team member and its consent
        if creator_id is not None:
            assign(db, patient.id, creator_id, actor, commit=False)
        if given is not None:
            row = consents.consent_row(patient.id, given, actor)
            db.add(row)
        db.commit()
    except IntegrityError:
        db.rollback()
        raise PatientRuleError("conflict", "a patient with this code already exists") from None
    record_audit(db, actor[:64], "patient_create", f"patient/{patient.id}")
    if row is not None:
        record_audit(db, actor[:64], "consent_record", f"patient/{patient.id}/consent/{row.id}")
    return patient


def update_patient(
    db: Session, patient_id: int, changes: Mapping[str, Any], *, actor: str
) -> Patient:
    """Change the given fields of a patient (the code never changes), audited with the names
    of the changed fields. ``None`` clears age, height or weight; text and choices cannot be
    ``None``.

    Raises:
        PatientRuleError: ``not_found``; ``invalid`` (an unknown field, ``code``, a value out
            of range).
    """
    unknown = sorted(set(changes) - _FIELD_NAMES)
    if unknown:
        raise PatientRuleError("invalid", f"cannot change {', '.join(unknown)} of a patient")
    for key in ("sex", "affected_side", "diagnosis", "notes"):
        if key in changes and changes[key] is None:
            raise PatientRuleError("invalid", f"{key} cannot be empty (null)")
    patient = patient_or_error(db, patient_id)
    current = PatientFields(**{name: getattr(patient, name) for name in _FIELD_NAMES})
    v = check_fields(replace(current, **dict(changes)))
    for key in changes:
        setattr(patient, key, getattr(v, key))
    db.commit()
    record_audit(
        db, actor[:64], "patient_update", f"patient/{patient.id}", {"fields": sorted(changes)}
    )
    return patient


def add_score(db: Session, patient_id: int, s: ScoreFields, *, actor: str) -> ClinicalScore:
    """Record a clinical score of a patient, audited as ``actor``.

    Raises:
        PatientRuleError: ``not_found``, ``invalid``.
    """
    v = check_score(s)
    patient = patient_or_error(db, patient_id)
    score = ClinicalScore(
        patient_id=patient.id, instrument=v.instrument, value=v.value, date=v.date
    )
    db.add(score)
    db.commit()
    record_audit(db, actor[:64], "score_add", f"patient/{patient.id}", {"instrument": v.instrument})
    return score


def refuse_archived(patient: Patient, what: str) -> None:
    """Refuse ``what`` (``"a new session"``, ``"a treatment plan"``) for an archived patient.

    Raises:
        PatientRuleError: ``conflict`` when the patient is archived.
    """
    if patient.archived_at is not None:
        raise PatientRuleError(
            "conflict", f"patient {patient.code} is archived: restore it before {what}"
        )


def archive_patient(db: Session, patient_id: int, *, actor: str) -> Patient:
    """Archive a patient (treatment over, moved away): every record stays, the patient is
    listed only on request and gets no new session or plan until :func:`restore_patient`.
    Audited ``patient_archive``.

    Raises:
        PatientRuleError: ``not_found``; ``conflict`` when already archived or while one of
            its sessions is planned or running (stop it or let it end first).
    """
    patient = patient_or_error(db, patient_id)
    if patient.archived_at is not None:
        raise PatientRuleError("conflict", f"patient {patient.code} is already archived")
    open_ = db.scalars(
        select(TrainingSession.id).where(
            TrainingSession.patient_id == patient_id,
            TrainingSession.status.in_(("planned", "running")),
        )
    ).first()
    if open_ is not None:
        raise PatientRuleError(
            "conflict",
            f"session {open_} of patient {patient.code} has not ended: stop it before archiving",
        )
    patient.archived_at = datetime.now(UTC)
    patient.archived_by = actor[:64]
    db.commit()
    record_audit(db, actor[:64], "patient_archive", f"patient/{patient.id}")
    return patient


def restore_patient(db: Session, patient_id: int, *, actor: str) -> Patient:
    """Make an archived patient active again, audited ``patient_restore``.

    Raises:
        PatientRuleError: ``not_found``; ``conflict`` unless archived.
    """
    patient = patient_or_error(db, patient_id)
    if patient.archived_at is None:
        raise PatientRuleError("conflict", f"patient {patient.code} is not archived")
    patient.archived_at = None
    patient.archived_by = ""
    db.commit()
    record_audit(db, actor[:64], "patient_restore", f"patient/{patient.id}")
    return patient


def station_patient(db: Session, code: str, notes: str) -> Patient:
    """The station's own patient of ``code`` (the virtual patient), registered the first time
    (audited as ``station``, on no care team: admins see it). It is a simulation, not a
    person: the station records its consent to every scope itself (once), so that its
    sessions and their exports follow the same rules as a real patient's.

    Raises:
        PatientRuleError: ``invalid`` code.
    """
    code = check_code(code)
    found = db.scalars(select(Patient).filter_by(code=code)).first()
    if found is None:
        try:
            found = create_patient(db, code, PatientFields(notes=notes), actor="station")
        except PatientRuleError as exc:
            if exc.kind != "conflict":
                raise
            # Another process registered it between the look-up and the insert.
            found = db.scalars(select(Patient).filter_by(code=code)).one()
    if any(consents.in_force(db, found.id, scope) is None for scope in CONSENT_SCOPES):
        consents.record_consent(
            db, found.id, consents.ConsentFields(date(2000, 1, 1), tuple(CONSENT_SCOPES),
            "the station's simulated patient, not a person"), actor="station",
        )  # fmt: skip
    return found
