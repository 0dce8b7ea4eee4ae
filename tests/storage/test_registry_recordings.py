"""Classifier registry queries and recordings stored as rows + .npz files."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from sqlalchemy.orm import Session

from myoreach.recording import Recording
from myoreach.storage import (
    ClassifierModel,
    Patient,
    RecordingRow,
    activate_classifier,
    active_classifier,
    load_stored_recording,
    store_recording,
)


def _model(
    db: Session, patient_id: int | None, region: str | None, arch: str, active: bool = False
) -> int:
    m = ClassifierModel(
        patient_id=patient_id,
        region=region,
        architecture=arch,
        channel_names=["a"],
        fs=2000.0,
        window=450,
        increment=50,
        classes=list(range(9)),
        artifact_path=f"/{arch}",
        active=active,
    )
    db.add(m)
    db.commit()
    return m.id


def test_activate_and_lookup_most_specific(db: Session) -> None:
    p = Patient(code="R1")
    db.add(p)
    db.commit()
    pop_all = _model(db, None, None, "pop-all", active=True)
    pat_m_old = _model(db, p.id, "M", "old", active=True)
    pat_m_new = _model(db, p.id, "M", "new")
    assert active_classifier(db, p.id, "M").id == pat_m_old  # type: ignore[union-attr]
    activate_classifier(db, pat_m_new)
    db.expire_all()
    assert db.get(ClassifierModel, pat_m_old).active is False  # type: ignore[union-attr]
    assert active_classifier(db, p.id, "M").id == pat_m_new  # type: ignore[union-attr]
    # no patient model for L: falls back to the population model for all regions
    assert active_classifier(db, p.id, "L").id == pop_all  # type: ignore[union-attr]
    pop_l = _model(db, None, "L", "pop-L", active=True)
    assert active_classifier(db, p.id, "L").id == pop_l  # type: ignore[union-attr]
    assert active_classifier(db, None, "R").id == pop_all  # type: ignore[union-attr]
    with pytest.raises(LookupError):
        activate_classifier(db, 12345)


def test_store_and_load_recording(db: Session, tmp_path: Path) -> None:
    p = Patient(code="R2")
    db.add(p)
    db.commit()
    rng = np.random.default_rng(0)
    rec = Recording(
        emg=rng.standard_normal((500, 11)).astype(np.float32),
        label=np.repeat(np.arange(5, dtype=np.int8), 100),
        force_level=15.0,
        region="L",
        date_group=3,
    )
    row = store_recording(db, p.id, rec, tmp_path / "recs", kind="protocol")
    assert row.file_path and Path(row.file_path).exists()
    assert (row.region, row.force_level, row.date_group, row.n_samples) == ("L", 15.0, 3, 500)
    back = load_stored_recording(db, row.id)
    assert np.array_equal(back.emg, rec.emg) and np.array_equal(back.label, rec.label)
    assert back.channel_names == rec.channel_names
    db.add(RecordingRow(patient_id=p.id, kind="mvc", fs=2000.0, channel_names=[], n_samples=0))
    db.commit()
    with pytest.raises(LookupError):
        load_stored_recording(db, row.id + 1)
