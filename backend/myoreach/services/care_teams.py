"""Care teams: which clinicians may see a patient.

A clinician sees, lists, changes, exports and runs sessions only for the patients on whose
care team they are (the creator of a patient joins it at creation; an admin assigns and
unassigns). Admins see every patient. The same rule serves the REST API, the dashboard and
every export: callers ask :func:`may_see` for one patient and filter lists with
:func:`visible_patients`. A patient that is not visible is answered as if it did not exist.
"""

from __future__ import annotations

from sqlalchemy import ColumnElement, select, true
from sqlalchemy.orm import Session

from myoreach.services.audit import record_audit
from myoreach.storage import Patient, PatientClinician, User


class CareTeamError(ValueError):
    """A care-team change that cannot be made (no such patient or account, not a clinician)."""


def sees_all(role: str) -> bool:
    """Whether accounts of ``role`` see every patient (admins)."""
    return role == "admin"


def visible_patients(user_id: int, role: str) -> ColumnElement[bool]:
    """A filter on :class:`~myoreach.storage.Patient` rows: those ``user_id`` may see."""
    if sees_all(role):
        return true()
    team = select(PatientClinician.patient_id).where(PatientClinician.user_id == user_id)
    return Patient.id.in_(team)


def may_see(db: Session, user_id: int, role: str, patient_id: int) -> bool:
    """Whether account ``user_id`` (of ``role``) may see patient ``patient_id``."""
    if sees_all(role):
        return True
    return db.get(PatientClinician, (patient_id, user_id)) is not None


def team(db: Session, patient_id: int) -> list[User]:
    """The clinicians assigned to the patient, by user name."""
    q = (
        select(User)
        .join(PatientClinician, PatientClinician.user_id == User.id)
        .where(PatientClinician.patient_id == patient_id)
        .order_by(User.username)
    )
    return list(db.scalars(q))


def assign(db: Session, patient_id: int, user_id: int, actor: str, commit: bool = True) -> bool:
    """Put account ``user_id`` on the patient's care team; True if it was not on it.

    ``commit=False`` adds the row to the caller's transaction (a patient and its first team
    member are stored together) and writes no audit entry (the caller's covers it).

    Raises:
        CareTeamError: no such patient or account.
    """
    if db.get(Patient, patient_id) is None:
        raise CareTeamError(f"no patient with id {patient_id}")
    if db.get(User, user_id) is None:
        raise CareTeamError(f"no account with id {user_id}")
    if db.get(PatientClinician, (patient_id, user_id)) is not None:
        return False
    db.add(PatientClinician(patient_id=patient_id, user_id=user_id, assigned_by=actor[:64]))
    if commit:
        db.commit()
        record_audit(db, actor, "care_team_assign", f"patient/{patient_id}", {"user": user_id})
    return True


def unassign(db: Session, patient_id: int, user_id: int, actor: str) -> bool:
    """Take account ``user_id`` off the patient's care team; True if it was on it."""
    row = db.get(PatientClinician, (patient_id, user_id))
    if row is None:
        return False
    db.delete(row)
    db.commit()
    record_audit(db, actor, "care_team_unassign", f"patient/{patient_id}", {"user": user_id})
    return True
