"""JSON export of a session, written piece by piece (never built whole in memory).

Document: ``{"format": "myoreach.session", "version": 1, "session": {...}, "trials": [...],
"robot_samples": [...], "intents": [...], "events": [...]}``; each sample an object with the
column names of :mod:`myoreach.services.export.rows`. Units: [s], [m], [m/s], [N].
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from typing import Any

from sqlalchemy.orm import Session

from myoreach.services.export.rows import (
    EVENT_COLUMNS,
    INTENT_COLUMNS,
    METRIC_COLUMNS,
    ROBOT_COLUMNS,
    iter_events,
    iter_intents,
    iter_robot_samples,
    metric_values,
    session_trials,
)
from myoreach.storage import TrainingSession

EXPORT_FORMAT = "myoreach.session"
EXPORT_VERSION = 1


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value


def _dumps(obj: Any) -> str:
    return json.dumps(obj, separators=(",", ":"), default=str)


def _array(rows: Iterator[tuple[Any, ...]], columns: tuple[str, ...], page: int) -> Iterator[str]:
    yield "["
    parts: list[str] = []
    first = True
    for values in rows:
        obj = {c: _clean(v) for c, v in zip(columns, values, strict=True)}
        parts.append(("" if first else ",") + _dumps(obj))
        first = False
        if len(parts) >= page:
            yield "".join(parts)
            parts = []
    yield "".join(parts) + "]"


def session_summary(s: TrainingSession) -> dict[str, Any]:
    """The session row as a JSON-ready dict (timestamps ISO 8601)."""
    return {
        "id": s.id,
        "patient_id": s.patient_id,
        "clinician_id": s.clinician_id,
        "mode": s.mode,
        "path": s.path,
        "status": s.status,
        "started_at": s.started_at.isoformat() if s.started_at else None,
        "ended_at": s.ended_at.isoformat() if s.ended_at else None,
        "station": s.station,
        "assistance": s.assistance,
    }


def iter_session_json(db: Session, session: TrainingSession, page: int = 5000) -> Iterator[str]:
    """Yield the JSON document of ``session`` in pieces."""
    sid = session.id
    yield f'{{"format":"{EXPORT_FORMAT}","version":{EXPORT_VERSION},'
    yield f'"session":{_dumps(session_summary(session))},"trials":'
    trials = [
        {
            "index": t.index,
            "path": t.path,
            "status": t.status,
            "started_at": t.started_at.isoformat() if t.started_at else None,
            "ended_at": t.ended_at.isoformat() if t.ended_at else None,
            "guidance": t.guidance,
            "speed": t.speed,
            "assistance_note": t.assistance_note,
            "metrics": None
            if t.metrics is None
            else {c: _clean(v) for c, v in zip(METRIC_COLUMNS, metric_values(t), strict=True)},
        }
        for t in session_trials(db, sid)
    ]
    yield _dumps(trials)
    yield ',"robot_samples":'
    yield from _array(iter_robot_samples(db, sid, page), ROBOT_COLUMNS, page)
    yield ',"intents":'
    yield from _array(iter_intents(db, sid, page), INTENT_COLUMNS, page)
    yield ',"events":'
    yield from _array(iter_events(db, sid, page), EVENT_COLUMNS, page)
    yield "}"
