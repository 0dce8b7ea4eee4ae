"""CSV export of a session: one long table, ``record`` says which kind each row is.

Rows come in four blocks: ``robot`` (trajectory, velocities, forces, intent, safety state),
``intent`` (classifier output; ``probabilities`` space-separated), ``event`` (``payload``
as JSON), ``trial`` (one row per trial with its metrics, path guidance and speed factor).
Units: [s], [m], [m/s], [N].
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Callable, Iterator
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

#: The pass's path guidance (0..1) and speed factor (empty: stored before they were kept).
TRIAL_ASSISTANCE_COLUMNS: tuple[str, ...] = ("guidance", "speed")


def csv_header() -> list[str]:
    """Column names of the CSV export, in order."""
    cols = ["record"]
    for group in (
        ROBOT_COLUMNS,
        INTENT_COLUMNS,
        EVENT_COLUMNS,
        ("trial_index", "trial_status", "trial_path"),
        METRIC_COLUMNS,
        TRIAL_ASSISTANCE_COLUMNS,
    ):
        cols += [c for c in group if c not in cols]
    return cols


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, list):
        return " ".join(repr(float(v)) for v in value)
    if isinstance(value, dict):
        return json.dumps(value, separators=(",", ":"))
    if isinstance(value, float):
        return repr(value)
    return value


def iter_session_csv(db: Session, session_id: int, page: int = 5000) -> Iterator[str]:
    """Yield the CSV text of a session a page of rows at a time."""
    header = csv_header()
    index = {c: i for i, c in enumerate(header)}
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")

    def flush() -> str:
        text = buf.getvalue()
        buf.seek(0)
        buf.truncate()
        return text

    writer.writerow(header)
    yield flush()

    def block(
        record: str, columns: tuple[str, ...], rows: Callable[[], Iterator[tuple[Any, ...]]]
    ) -> Iterator[str]:
        for n, values in enumerate(rows(), start=1):
            line: list[Any] = [""] * len(header)
            line[0] = record
            for c, v in zip(columns, values, strict=True):
                line[index[c]] = _cell(v)
            writer.writerow(line)
            if n % page == 0:
                yield flush()
        yield flush()

    yield from block("robot", ROBOT_COLUMNS, lambda: iter_robot_samples(db, session_id, page))
    yield from block("intent", INTENT_COLUMNS, lambda: iter_intents(db, session_id, page))
    yield from block("event", EVENT_COLUMNS, lambda: iter_events(db, session_id, page))
    trial_cols = ("trial_index", "trial_status", "trial_path", *METRIC_COLUMNS,
                  *TRIAL_ASSISTANCE_COLUMNS)  # fmt: skip
    yield from block(
        "trial",
        trial_cols,
        lambda: (
            (t.index, t.status, t.path, *metric_values(t), t.guidance, t.speed)
            for t in session_trials(db, session_id)
        ),
    )
