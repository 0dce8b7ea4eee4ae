"""Classifier registry queries: activate a model, find the model to use for a patient."""

from __future__ import annotations

from typing import Any

from sqlalchemy import ColumnElement, select, update
from sqlalchemy.orm import InstrumentedAttribute, Session

from myoreach.storage.assets import ClassifierModel


def _same(column: InstrumentedAttribute[Any], value: object) -> ColumnElement[bool]:
    """``column IS NULL`` for None, else ``column = value``."""
    return column.is_(None) if value is None else column == value


def activate_classifier(db: Session, model_id: int) -> ClassifierModel:
    """Make ``model_id`` the active model of its (patient, region); the one active before is
    deactivated. Commits.

    Raises:
        LookupError: no such model.
    """
    model = db.get(ClassifierModel, model_id)
    if model is None:
        raise LookupError(f"classifier model {model_id} not found")
    db.execute(
        update(ClassifierModel)
        .where(
            _same(ClassifierModel.patient_id, model.patient_id),
            _same(ClassifierModel.region, model.region),
        )
        .values(active=False)
    )
    model.active = True
    db.commit()
    db.refresh(model)
    return model


def active_classifier(
    db: Session, patient_id: int | None, region: str | None
) -> ClassifierModel | None:
    """The active model to use for a patient in a workspace region, most specific first:
    (patient, region), (patient, all regions), (population, region), (population, all)."""
    for pid in dict.fromkeys((patient_id, None)):
        for reg in dict.fromkeys((region, None)):
            model = db.scalar(
                select(ClassifierModel)
                .where(
                    ClassifierModel.active.is_(True),
                    _same(ClassifierModel.patient_id, pid),
                    _same(ClassifierModel.region, reg),
                )
                .order_by(ClassifierModel.created_at.desc(), ClassifierModel.id.desc())
                .limit(1)
            )
            if model is not None:
                return model
    return None
