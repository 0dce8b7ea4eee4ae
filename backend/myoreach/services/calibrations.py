"""MVC calibrations: the one set of rules for storing a patient's per-channel MVC, from the
REST API (:func:`add_calibration`: the values only) or from the dashboard's MVC step
(:func:`save_mvc_calibration`: the values and their trials).

A calibration has one MVC per channel [V] (finite, above 0, at most :data:`MAX_MVC_V`), in
the order of its distinct channel names (:data:`CHANNEL_PATTERN`, 1 to :data:`MAX_CHANNELS`),
a sampling rate [Hz] and the channels whose MVC was estimated rather than measured (distinct
names among its channels). A calibration that breaks a rule raises :class:`CalibrationError`
and writes nothing; every stored one is in the audit log (``calibration_create``).

:func:`save_mvc_calibration` writes each muscle's MVC trial in the project's recording format
(``mvc_<muscle>.npz``, label 0, force level 0, as ``synth-protocol`` writes MVC trials) into a
fresh folder, registers each in the ``recordings`` table (kind ``mvc``) and the MVC vector in
the ``calibrations`` table (what the REST API's ``/patients/{id}/calibrations`` lists; the
skipped muscles' channels as ``estimated_channels``), in one database transaction. A failure
anywhere removes the folder and writes no row. Stopping the wizard midway never calls it:
nothing half-done is stored.
"""

from __future__ import annotations

import math
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Final

import numpy as np
from numpy.typing import NDArray
from sqlalchemy.exc import SQLAlchemyError
from sqlalchemy.orm import Session, sessionmaker

from myoreach.channels import CHANNEL_NAMES
from myoreach.recording import Recording, save_recording
from myoreach.services.audit import record_audit
from myoreach.services.errors import RuleError
from myoreach.signal.mvc_reference import MvcResult, check_muscle
from myoreach.storage import Calibration, Patient, RecordingRow
from myoreach.storage.calibrations import current_mvc

#: A channel (muscle) name.
CHANNEL_PATTERN: Final[str] = r"^[A-Za-z0-9_. -]{1,64}$"
_CHANNEL = re.compile(CHANNEL_PATTERN)
#: Most channels of one calibration.
MAX_CHANNELS: Final[int] = 64
#: Largest MVC accepted [V] (sEMG amplitudes are µV to mV).
MAX_MVC_V: Final[float] = 10.0
#: Highest sampling rate accepted [Hz].
MAX_FS_HZ: Final[float] = 1e6


class CalibrationError(RuleError):
    """A calibration that breaks a rule; nothing was written."""


class CalibrationStoreError(RuntimeError):
    """The MVC calibration could not be written (a file or database error); nothing was
    left behind."""


@dataclass(frozen=True)
class CalibrationValues:
    """A checked calibration: (n,) MVC [V], the n channel names, rate [Hz], the estimated
    channels."""

    mvc: tuple[float, ...]
    channel_names: tuple[str, ...]
    fs: float
    estimated: tuple[str, ...]


def check_calibration(
    mvc: Sequence[float], channel_names: Sequence[str], fs: float, estimated: Sequence[str] = ()
) -> CalibrationValues:
    """The calibration's values, checked.

    Raises:
        CalibrationError: ``invalid``, naming the broken rule.
    """
    names = tuple(channel_names)
    if not 1 <= len(names) <= MAX_CHANNELS:
        raise CalibrationError("invalid", f"a calibration has 1 to {MAX_CHANNELS} channels")
    if len(mvc) != len(names):
        raise CalibrationError("invalid", "mvc and channel_names must have the same length")
    bad = [n for n in names if not isinstance(n, str) or not _CHANNEL.fullmatch(n)]
    if bad or len(set(names)) != len(names):
        raise CalibrationError(
            "invalid", "channel names must be distinct, 1 to 64 letters, digits, '_', '.', '-'"
        )
    values = np.asarray(mvc, dtype=np.float64)
    if not np.all(np.isfinite(values) & (values > 0) & (values <= MAX_MVC_V)):
        raise CalibrationError("invalid", f"each MVC must be above 0 and at most {MAX_MVC_V:g} V")
    if isinstance(fs, bool) or not (math.isfinite(fs) and 0 < fs <= MAX_FS_HZ):
        raise CalibrationError("invalid", f"fs must be above 0 and at most {MAX_FS_HZ:g} Hz")
    est = tuple(estimated)
    if not set(est) <= set(names) or len(set(est)) != len(est):
        raise CalibrationError(
            "invalid", f"estimated_channels must be distinct channel names, got {list(est)}"
        )
    return CalibrationValues(tuple(float(v) for v in values), names, float(fs), est)


def add_calibration(
    db: Session, patient_id: int, values: CalibrationValues, *, actor: str
) -> Calibration:
    """Store a checked calibration (:func:`check_calibration`) of a patient, audited as
    ``actor``.

    Raises:
        CalibrationError: ``not_found`` (patient).
    """
    if db.get(Patient, patient_id) is None:
        raise CalibrationError("not_found", f"no patient with id {patient_id}")
    cal = _row(patient_id, values)
    db.add(cal)
    db.commit()
    _audit(db, actor, cal)
    return cal


def _row(patient_id: int, v: CalibrationValues) -> Calibration:
    return Calibration(
        patient_id=patient_id,
        mvc=list(v.mvc),
        channel_names=list(v.channel_names),
        fs=v.fs,
        estimated_channels=list(v.estimated),
    )


def _audit(db: Session, actor: str, cal: Calibration) -> None:
    record_audit(db, actor[:64], "calibration_create", f"patient/{cal.patient_id}", {"id": cal.id})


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
    actor: str = "dashboard",
) -> StoredCalibration:
    """Store ``result`` and ``trials`` (muscle → MVC trial) for ``patient_id`` under
    ``directory / patient_<id> / mvc_<UTC stamp>/`` (see module docstring).

    Raises:
        CalibrationError: ``not_found`` (patient); ``invalid``: no trial, an unknown muscle,
            an MVC vector that is not 11 values of :func:`check_calibration`.
        CalibrationStoreError: a file or database error (then nothing is left behind).
    """
    if not trials:
        raise CalibrationError("invalid", "no MVC trial to store")
    mvc = np.asarray(result.mvc, dtype=np.float64)
    if mvc.shape != (len(CHANNEL_NAMES),):
        raise CalibrationError("invalid", f"MVC must be 11 values [V], got {mvc.tolist()}")
    try:
        for m in trials:
            check_muscle(m)
    except ValueError as e:
        raise CalibrationError("invalid", str(e)) from e
    fs = next(iter(trials.values())).fs
    estimated = tuple(m for m, ok in zip(CHANNEL_NAMES, result.measured, strict=True) if not ok)
    values = check_calibration(mvc.tolist(), CHANNEL_NAMES, fs, estimated)
    stamp = datetime.now(UTC).strftime("%Y%m%dT%H%M%S%f")
    final = Path(directory) / f"patient_{patient_id}" / f"mvc_{stamp}"
    tmp = final.with_name(final.name + ".partial")
    with factory() as db:
        if db.get(Patient, patient_id) is None:
            raise CalibrationError("not_found", f"no patient with id {patient_id}")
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
            cal = _row(patient_id, values)
            db.add(cal)
            db.commit()
        except (OSError, SQLAlchemyError, ValueError) as e:
            db.rollback()
            shutil.rmtree(tmp, ignore_errors=True)
            shutil.rmtree(final, ignore_errors=True)
            raise CalibrationStoreError(f"MVC calibration not stored: {e}") from e
        _audit(db, actor, cal)
        return StoredCalibration(cal.id, mvc.copy(), files, cal.created_at, values.estimated)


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
    "CalibrationError",
    "CalibrationStoreError",
    "CalibrationValues",
    "StoredCalibration",
    "add_calibration",
    "check_calibration",
    "latest_mvc",
    "save_mvc_calibration",
]
