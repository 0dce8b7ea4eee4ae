"""Who may take a session's data out of the station: the one rule every export follows (the
API's ``GET /sessions/{id}/export`` and the dashboard's export panel alike)."""

from __future__ import annotations

from sqlalchemy.orm import Session

from myoreach.services.audit import record_audit
from myoreach.services.consents import DATA_EXPORT, ConsentRuleError, require_consent
from myoreach.storage import Patient, TrainingSession


def authorize_export(db: Session, session: TrainingSession, *, actor: str, fmt: str) -> None:
    """Allow an export of ``session`` in format ``fmt`` by ``actor``, or refuse it.

    The patient's consent to the export of their data (scope ``data_export``) must be in
    force today: a treatment consent alone lets the station record the sessions, not hand
    them out. Every attempt is audited: ``export`` (with the format) when allowed,
    ``export_refused`` (with the format and the reason) when not.

    Raises:
        ConsentRuleError: ``conflict``: no data-export consent in force; nothing was
            exported.
    """
    patient = db.get(Patient, session.patient_id)
    target = f"session/{session.id}"
    try:
        if patient is None:
            raise ConsentRuleError("conflict", f"session {session.id} has no patient")
        require_consent(db, patient, DATA_EXPORT)
    except ConsentRuleError as exc:
        record_audit(db, actor[:64], "export_refused", target,
                     {"format": fmt, "reason": str(exc)[:255]})  # fmt: skip
        raise
    record_audit(db, actor[:64], "export", target, {"format": fmt})
