"""Page through a session's time series in order, a bounded number of rows at a time."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

from sqlalchemy import and_, or_, select
from sqlalchemy.orm import Session

from myoreach.services.sessions import SCORED_COLUMNS
from myoreach.storage import IntentRow, RobotSample, SessionEvent, Trial

ROBOT_COLUMNS: tuple[str, ...] = ("t", "x", "y", "vx", "vy", "fx", "fy", "intent", "safety_state")
INTENT_COLUMNS: tuple[str, ...] = ("t", "intent_class", "intensity", "applied", "probabilities")
EVENT_COLUMNS: tuple[str, ...] = ("t", "kind", "payload")
#: Every ``trial_metrics`` column: the scored ones, then the classifier's accuracy.
METRIC_COLUMNS: tuple[str, ...] = (*SCORED_COLUMNS, "classifier_accuracy")


def _iter_by_time(
    db: Session, table: Any, columns: tuple[str, ...], session_id: int, page: int
) -> Iterator[tuple[Any, ...]]:
    """Rows of ``table`` for ``session_id`` ordered by (t, id), ``page`` rows per query
    (keyset pagination: no OFFSET, constant cost per page)."""
    cols = [getattr(table, c) for c in columns]
    last: tuple[float, int] | None = None
    while True:
        q = select(table.id, *cols).where(table.session_id == session_id)
        if last is not None:
            q = q.where(or_(table.t > last[0], and_(table.t == last[0], table.id > last[1])))
        rows = db.execute(q.order_by(table.t, table.id).limit(page)).all()
        if not rows:
            return
        for row in rows:
            yield tuple(row[1:])
        last = (rows[-1][1 + columns.index("t")], rows[-1][0])


def iter_robot_samples(db: Session, session_id: int, page: int) -> Iterator[tuple[Any, ...]]:
    """Robot samples as tuples in :data:`ROBOT_COLUMNS` order, by time."""
    return _iter_by_time(db, RobotSample, ROBOT_COLUMNS, session_id, page)


def iter_intents(db: Session, session_id: int, page: int) -> Iterator[tuple[Any, ...]]:
    """Intents as tuples in :data:`INTENT_COLUMNS` order, by time."""
    return _iter_by_time(db, IntentRow, INTENT_COLUMNS, session_id, page)


def iter_events(db: Session, session_id: int, page: int) -> Iterator[tuple[Any, ...]]:
    """Session events as tuples in :data:`EVENT_COLUMNS` order, by time."""
    return _iter_by_time(db, SessionEvent, EVENT_COLUMNS, session_id, page)


def session_trials(db: Session, session_id: int) -> list[Trial]:
    """The trials of a session with their metrics, by index (a few hundred at most)."""
    return list(
        db.scalars(select(Trial).where(Trial.session_id == session_id).order_by(Trial.index))
    )


def metric_values(trial: Trial) -> tuple[Any, ...]:
    """The trial's metrics in :data:`METRIC_COLUMNS` order (None when not computed)."""
    m = trial.metrics
    return tuple(None if m is None else getattr(m, c) for c in METRIC_COLUMNS)
