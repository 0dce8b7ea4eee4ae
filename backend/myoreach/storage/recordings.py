"""Recordings in the database: a ``recordings`` row pointing to the project's ``.npz`` file.

The file (see :mod:`myoreach.recording`) keeps the per-sample cue labels that EMG chunks do
not hold, so it is the lossless form; the row makes it findable per patient, kind, region,
force level and date group.
"""

from __future__ import annotations

from datetime import date
from pathlib import Path

from sqlalchemy.orm import Session

from myoreach.recording import Recording, load_recording, save_recording
from myoreach.storage.assets import RecordingRow


def store_recording(
    db: Session,
    patient_id: int,
    rec: Recording,
    directory: Path,
    kind: str = "protocol",
    recorded_on: date | None = None,
) -> RecordingRow:
    """Save ``rec`` as ``directory/recording-<id>.npz`` and add its row. Commits.

    The row is inserted first (to get its id); if writing the file fails, the row is
    removed again, so nothing half-stored remains.
    """
    row = RecordingRow(
        patient_id=patient_id,
        kind=kind,
        region=rec.region,
        force_level=rec.force_level,
        date_group=rec.date_group,
        recorded_on=recorded_on,
        fs=rec.fs,
        channel_names=list(rec.channel_names),
        n_samples=rec.n_samples,
    )
    db.add(row)
    db.flush()
    path = Path(directory) / f"recording-{row.id}.npz"
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        save_recording(path, rec)
    except BaseException:
        db.rollback()
        raise
    row.file_path = str(path)
    db.commit()
    return row


def load_stored_recording(db: Session, recording_id: int) -> Recording:
    """Read back the recording of row ``recording_id``.

    Raises:
        LookupError: no such row, or the row has no file.
    """
    row = db.get(RecordingRow, recording_id)
    if row is None or not row.file_path:
        raise LookupError(f"recording {recording_id} has no stored file")
    return load_recording(Path(row.file_path))
