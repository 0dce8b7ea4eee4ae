"""The services layer's calibration rules (one set for the API and the dashboard's MVC step),
on a real (migrated) SQLite file."""

from __future__ import annotations

import math

import pytest
from sqlalchemy import func, select

from myoreach.services import calibrations as svc
from myoreach.services.calibrations import CalibrationError
from myoreach.services.patients import create_patient
from myoreach.storage import AuditEntry, Calibration

NAMES = ["biceps_brachii", "triceps_brachii"]


@pytest.fixture
def db(migrated_factory):
    with migrated_factory() as s:
        create_patient(s, "P-CAL", actor="test")
        yield s


@pytest.mark.parametrize(
    ("mvc", "names", "fs", "estimated", "message"),
    [
        ([1e-3], NAMES, 2000.0, (), "same length"),
        ([], [], 2000.0, (), "1 to 64 channels"),
        ([1e-3, 2e-3], ["biceps", "biceps"], 2000.0, (), "distinct"),
        ([1e-3, 2e-3], ["biceps", "tri<script>"], 2000.0, (), "letters"),
        ([1e-3, 0.0], NAMES, 2000.0, (), "above 0"),
        ([1e-3, math.nan], NAMES, 2000.0, (), "above 0"),
        ([1e-3, 11.0], NAMES, 2000.0, (), "10 V"),
        ([1e-3, 2e-3], NAMES, 0.0, (), "fs"),
        ([1e-3, 2e-3], NAMES, math.inf, (), "fs"),
        ([1e-3, 2e-3], NAMES, 2000.0, ("deltoid",), "estimated"),
        ([1e-3, 2e-3], NAMES, 2000.0, (NAMES[0], NAMES[0]), "estimated"),
    ],
)
def test_a_bad_calibration_is_refused(mvc, names, fs, estimated, message) -> None:
    with pytest.raises(CalibrationError, match=message) as info:
        svc.check_calibration(mvc, names, fs, estimated)
    assert info.value.kind == "invalid"


def test_a_calibration_is_stored_and_audited_and_an_unknown_patient_writes_nothing(db) -> None:
    values = svc.check_calibration([1e-3, 2e-3], NAMES, 2000, [NAMES[1]])
    assert values.fs == 2000.0 and values.estimated == (NAMES[1],)
    cal = svc.add_calibration(db, 1, values, actor="dr_ada")
    assert (cal.mvc, cal.channel_names, cal.estimated_channels) == ([1e-3, 2e-3], NAMES, [NAMES[1]])
    with pytest.raises(CalibrationError) as info:
        svc.add_calibration(db, 99, values, actor="dr_ada")
    assert info.value.kind == "not_found"
    assert db.scalar(select(func.count()).select_from(Calibration)) == 1
    entry = db.scalars(select(AuditEntry).where(AuditEntry.action == "calibration_create")).one()
    assert (entry.actor, entry.target, entry.detail) == ("dr_ada", "patient/1", {"id": cal.id})
