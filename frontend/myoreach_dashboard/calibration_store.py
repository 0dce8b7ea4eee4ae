"""Storing the wizard's MVC step: the per-channel MVC and its trials, all or nothing.

:func:`save_mvc_calibration` writes each muscle's MVC trial in the project's recording format
(``mvc_<muscle>.npz``, label 0, force level 0, as ``synth-protocol`` writes MVC trials) into a
fresh folder, registers each in the ``recordings`` table (kind ``mvc``) and the MVC vector in
the ``calibrations`` table (what the REST API's ``/patients/{id}/calibrations`` lists; the
skipped muscles' channels as ``estimated_channels``), in one database transaction. A failure
anywhere removes the folder and writes no row. Stopping the wizard midway never calls it:
nothing half-done is stored.
"""

from __future__ import annotations

import shutil
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from myoreach.channels import CHANNEL_NAMES
from myoreach.recording import Recording, save_recording
from myoreach.services.audit import record_audit
from myoreach.storage import Calibration, Patient, RecordingRow
from myoreach.storage.calibrations import current_mvc
from myoreach_dashboard.calibration_mvc import MvcResult, check_muscle


class CalibrationStoreError(ValueError):
    """The MVC calibration could not be stored; nothing was written."""


@dataclass(frozen=True)
class StoredCalibration:
    """A stored MVC calibration: its id, (11,) MVC [V], the trial files, when, and the
    channels whose MVC was estimated (skipped muscles)."""

    id: int
    mvc: NDArray[np.float64]
    files: tuple[Path, ...]
    created_at: datetime
    estimated: tuple[str, ...] = ()


def save_mvc_calibration(
    factory: sessionmaker[Session],
    patient_id: int,
    trials: dict[str, Recording],
    result: MvcResult,
    directory: Path,
) -> StoredCalibration:
    """Store ``result`` and ``trials`` (muscle → MVC trial) for ``patient_id`` under
    ``directory / patient_<id> / mvc_<UTC stamp>/`` (see module docstring).

    Raises:
        CalibrationStoreError: unknown patient, no trial, an unknown muscle, a bad MVC vector,
            or a file/database error (then nothing is left behind).
    """
    if not trials:
        raise CalibrationStoreError("no MVC trial to store")
    mvc = np.asarray(result.mvc, dtype=np.float64)
    if mvc.shape != (len(CHANNEL_NAMES),) or not np.all(np.isfinite(mvc) & (mvc > 0)):
        raise CalibrationStoreError(f"MVC must be 11 positive values [V], got {mvc.tolist()}")
    try:
        for m in trials:
            check_muscle(m)
    except ValueError as e:
        raise CalibrationStoreError(str(e)) from e
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
    final = Path(directory) / f"patient_{patient_id}" / f"mvc_{stamp}"
    tmp = final.with_name(final.name + ".partial")
    with factory() as db:
        if db.get(Patient, patient_id) is None:
            raise CalibrationStoreError(f"no patient with id {patient_id}")
        try:
            tmp.mkdir(parents=True)
            for m in CHANNEL_NAMES:
                if m in trials:
                    save_recording(tmp / f"mvc_{m}.npz", trials[m])
            tmp.rename(final)
            files = tuple(final / f"mvc_{m}.npz" for m in CHANNEL_NAMES if m in trials)
            today = datetime.now(UTC).date()
            for path in files:
                rec = trials[path.stem.removeprefix("mvc_")]
                db.add(
                    RecordingRow(
                        patient_id=patient_id,
                        kind="mvc",
                        region=rec.region,
                        force_level=0.0,
                        recorded_on=today,
                        fs=rec.fs,
                        channel_names=list(rec.channel_names),
                        n_samples=rec.n_samples,
                        file_path=str(path),
                    )
                )
            fs = next(iter(trials.values())).fs
            estimated = tuple(m for m, ok in zip(CHANNEL_NAMES, result.measured, strict=True)
                              if not ok)  # fmt: skip
            cal = Calibration(
                patient_id=patient_id,
                mvc=[float(v) for v in mvc],
                channel_names=list(CHANNEL_NAMES),
                fs=float(fs),
                estimated_channels=list(estimated),
            )
            db.add(cal)
            db.commit()
        except (OSError, SQLAlchemyError, ValueError) as e:
            db.rollback()
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.rmtree(final, ignore_errors=True)
            raise CalibrationStoreError(f"MVC calibration not stored: {e}") from e
        return StoredCalibration(cal.id, mvc.copy(), files, cal.created_at, estimated)


def latest_mvc(
    factory: sessionmaker[Session], patient_id: int, reader: str | None = None
) -> StoredCalibration | None:
    """The patient's newest MVC calibration over the 11 channels (``files`` empty), or None
    (:func:`myoreach.storage.calibrations.current_mvc`); the read is in the audit log as
    ``calibration_read`` by ``reader`` when one is named (a clinician's screen)."""
    if reader is not None:
        with factory() as db:
            record_audit(db, reader[:64], "calibration_read", f"patient/{patient_id}",
                         {"via": "dashboard"})  # fmt: skip
    cur = current_mvc(factory, patient_id)
    if cur is None:
        return None
    return StoredCalibration(cur.id, cur.mvc, (), cur.created_at, cur.estimated)


__all__ = [
    "CalibrationStoreError",
    "StoredCalibration",
    "latest_mvc",
    "save_mvc_calibration",
]
