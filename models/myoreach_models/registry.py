"""The model registry: trained classifiers as database rows (``classifier_models``) plus one
artifact file each; loading checks the live stream against the stored metadata.

The host asks :meth:`ModelRegistry.resolve_regions` which model serves each region L/M/R of
a patient: the region's own active model, else the patient's all-region model, else the
nearest region's model (:func:`myoreach.tasks.nearest_region`); :class:`RegionModels` loads
them and picks the L/M/R model from the cursor position.
"""

from __future__ import annotations

import hashlib
import os
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from numpy.typing import ArrayLike
from sqlalchemy import ColumnElement, Engine, select, update

from myoreach.storage import ClassifierModel
from myoreach.storage.db import make_session_factory
from myoreach.tasks.workspace import REGIONS, Workspace, nearest_region
from myoreach_models.classifier import ClassifierError, IntentClassifier
from myoreach_models.factory import artifact_suffix, load_classifier
from myoreach_models.stream_spec import StreamMismatchError, StreamSpec


class RegistryError(LookupError):
    """No such model, or its artifact is missing or disagrees with its row."""



RegionSource = Literal["region", "all-region", "nearest"]


@dataclass(frozen=True)
class RegionChoice:
    """Which registered model serves one region of the workspace.

    Attributes:
        region: the region served (``L``, ``M``, ``R``).
        model_id: id of the model row.
        source: ``region`` (its own model), ``all-region`` (the patient's all-region model)
            or ``nearest`` (borrowed from the nearest region that has one).
        model_region: region the model was trained for (``None``: all regions).
        mvc_normalised: the model takes MVC-normalised windows (its preprocessing record).
    """

    region: str
    model_id: int
    source: RegionSource
    model_region: str | None
    mvc_normalised: bool = False

    @property
    def note(self) -> str:
        """One line saying which model serves the region and why."""
        if self.source == "region":
            return f"region {self.region}: its own model {self.model_id}"
        if self.source == "all-region":
            return f"region {self.region}: all-region model {self.model_id}"
        return (
            f"region {self.region}: no own or all-region model, using the nearest region "
            f"{self.model_region}'s model {self.model_id}"
        )


def hash_files(paths: Iterable[Path]) -> str:
    """SHA-256 over the names and contents of ``paths`` (sorted by name): the training data id."""
    h = hashlib.sha256()
    for p in sorted(Path(p) for p in paths):
        h.update(p.name.encode())
        h.update(hashlib.sha256(p.read_bytes()).digest())
    return h.hexdigest()


@dataclass
class LoadedModel:
    """A classifier loaded from the registry with its row's metadata."""

    id: int
    classifier: IntentClassifier
    spec: StreamSpec
    patient_id: int | None
    region: str | None
    architecture: str
    accuracies: dict[str, Any]


def _patient_is(patient_id: int | None) -> ColumnElement[bool]:
    col = ClassifierModel.patient_id
    return col.is_(None) if patient_id is None else col == patient_id


def _region_is(region: str | None) -> ColumnElement[bool]:
    col = ClassifierModel.region
    return col.is_(None) if region is None else col == region


def _spec_of_row(row: ClassifierModel) -> StreamSpec:
    return StreamSpec(
        channel_names=tuple(row.channel_names),
        fs=row.fs,
        window=row.window,
        increment=row.increment,
        classes=tuple(int(c) for c in row.classes),
        preprocessing=dict(row.preprocessing),
    )


class ModelRegistry:
    """Register, list and load trained classifiers.

    Args:
        engine: SQLAlchemy engine of a migrated database (``upgrade_database`` run).
        artifact_dir: directory for artifact files (created if needed).
    """

    def __init__(self, engine: Engine, artifact_dir: Path) -> None:
        self.engine = engine
        self.artifact_dir = Path(artifact_dir)
        self._sessions = make_session_factory(engine)

    def register(
        self,
        clf: IntentClassifier,
        *,
        patient_id: int | None = None,
        region: str | None = None,
        training_data_hash: str = "",
        accuracies: dict[str, Any] | None = None,
        activate: bool = True,
    ) -> int:
        """Store a fitted classifier (its ``spec`` must be set); returns the row id.

        With ``activate`` the model becomes the active one of (patient, region), and any
        previously active model of that pair is deactivated.
        """
        if clf.spec is None or clf.classes_ is None:
            raise ClassifierError("register needs a fitted classifier with its stream spec set")
        if region is not None and region not in REGIONS:
            raise RegistryError(f"region must be one of {REGIONS} or None, got {region!r}")
        self.artifact_dir.mkdir(parents=True, exist_ok=True)
        spec = clf.spec
        with self._sessions.begin() as s:
            row = ClassifierModel(
                patient_id=patient_id,
                region=region,
                architecture=clf.architecture,
                hyperparameters=clf.hyperparameters(),
                channel_names=list(spec.channel_names),
                fs=spec.fs,
                window=spec.window,
                increment=spec.increment,
                preprocessing=spec.preprocessing,
                classes=list(spec.classes),
                training_data_hash=training_data_hash,
                accuracies=accuracies or {},
                artifact_path="",
                active=False,
            )
            s.add(row)
            s.flush()
            name = f"model_{row.id:06d}_{clf.architecture}{artifact_suffix(clf)}"
            path = self.artifact_dir / name
            tmp = path.with_name(path.name + ".tmp")
            clf.save(tmp)
            os.replace(tmp, path)
            row.artifact_path = str(path)
            if activate:
                self._deactivate(s, patient_id, region)
                row.active = True
            return int(row.id)

    @staticmethod
    def _deactivate(s: Any, patient_id: int | None, region: str | None) -> None:
        s.execute(
            update(ClassifierModel)
            .where(_patient_is(patient_id), _region_is(region))
            .values(active=False)
        )

    def rows(self, patient_id: int | None = None) -> list[ClassifierModel]:
        """Registered models (of one patient when given), newest first."""
        q = select(ClassifierModel).order_by(ClassifierModel.id.desc())
        if patient_id is not None:
            q = q.where(ClassifierModel.patient_id == patient_id)
        with self._sessions() as s:
            return list(s.scalars(q))

    def active_row(self, patient_id: int | None, region: str | None) -> ClassifierModel | None:
        """The active model of (patient, region), else the patient's active all-region one."""
        with self._sessions() as s:
            for reg in (region, None) if region is not None else (None,):
                q = select(ClassifierModel).where(
                    ClassifierModel.active.is_(True), _patient_is(patient_id), _region_is(reg)
                )
                row = s.scalars(q.order_by(ClassifierModel.id.desc())).first()
                if row is not None:
                    return row
        return None

    def resolve_regions(self, patient_id: int | None) -> dict[str, RegionChoice]:
        """The model serving each region L/M/R of the patient (one read of its active rows).

        Per region: its own active model, else the patient's active all-region model, else
        the active model of the nearest region that has one
        (:func:`myoreach.tasks.nearest_region`).

        Raises:
            RegistryError: the patient has no active model at all.
        """
        from myoreach_models.datasets.mvc_normalisation import needs_mvc

        q = select(ClassifierModel.id, ClassifierModel.region, ClassifierModel.preprocessing)
        q = q.where(ClassifierModel.active.is_(True), _patient_is(patient_id))
        newest: dict[str | None, tuple[int, bool]] = {}
        with self._sessions() as s:
            for model_id, region, pre in s.execute(q.order_by(ClassifierModel.id.asc())):
                # ascending ids: the newest wins
                newest[region] = (int(model_id), needs_mvc(pre or {}))
        if not newest:
            raise RegistryError(
                f"no active model for patient {patient_id} in any region (L, M, R or "
                "all-region); train the patient's models in the calibration wizard"
            )
        out: dict[str, RegionChoice] = {}
        for r in REGIONS:
            if r in newest:
                out[r] = RegionChoice(r, newest[r][0], "region", r, newest[r][1])
            elif None in newest:
                out[r] = RegionChoice(r, newest[None][0], "all-region", None, newest[None][1])
            else:
                near = nearest_region(r, (n for n in newest if n is not None))
                assert near is not None  # newest holds a region model (no all-region one)
                out[r] = RegionChoice(r, newest[near][0], "nearest", near, newest[near][1])
        return out

    def spec(self, model_id: int) -> StreamSpec:
        """The stream model ``model_id`` was trained on (its row; no artifact is read).

        Raises:
            RegistryError: unknown id.
        """
        with self._sessions() as s:
            row = s.get(ClassifierModel, model_id)
        if row is None:
            raise RegistryError(f"no classifier model with id {model_id}")
        return _spec_of_row(row)

    def load(
        self,
        model_id: int,
        *,
        channel_names: tuple[str, ...] | list[str] | None = None,
        fs: float | None = None,
        window: int | None = None,
        increment: int | None = None,
        preprocessing: dict[str, Any] | None = None,
    ) -> LoadedModel:
        """Load model ``model_id``; the given live-stream properties must match its row.

        Raises:
            RegistryError: unknown id, missing artifact, or artifact disagreeing with its row.
            StreamMismatchError: the live stream differs from what the model was trained on.
        """
        with self._sessions() as s:
            row = s.get(ClassifierModel, model_id)
        if row is None:
            raise RegistryError(f"no classifier model with id {model_id}")
        spec = _spec_of_row(row)
        spec.check(
            channel_names=channel_names,
            fs=fs,
            window=window,
            increment=increment,
            preprocessing=preprocessing,
        )
        try:
            clf = load_classifier(Path(row.artifact_path))
        except ClassifierError as exc:
            raise RegistryError(f"model {model_id}: {exc}") from exc
        if clf.spec is not None and clf.spec != spec:
            raise RegistryError(f"model {model_id}: artifact metadata disagrees with its row")
        if clf.input_shape != (spec.n_channels, spec.window):
            raise StreamMismatchError(
                f"model {model_id}: artifact input {clf.input_shape} != row "
                f"({spec.n_channels}, {spec.window})"
            )
        return LoadedModel(
            id=int(row.id),
            classifier=clf,
            spec=spec,
            patient_id=row.patient_id,
            region=row.region,
            architecture=row.architecture,
            accuracies=dict(row.accuracies),
        )

    def load_active(self, patient_id: int | None, region: str | None, **stream: Any) -> LoadedModel:
        """Load the active model of (patient, region) (see :meth:`active_row`), checking the
        live stream properties ``stream`` (keywords of :meth:`load`)."""
        row = self.active_row(patient_id, region)
        if row is None:
            raise RegistryError(f"no active model for patient {patient_id}, region {region}")
        return self.load(int(row.id), **stream)


class RegionModels:
    """A patient's L/M/R models, picked by the cursor's region of the workspace.

    Regions without their own model use the patient's all-region model, else the nearest
    region's (as :meth:`ModelRegistry.resolve_regions` resolves them; :attr:`choices`).
    A model serving several regions is loaded once.

    Raises:
        RegistryError: the patient has no active model.
        StreamMismatchError: a model does not fit the stream properties ``stream``.
    """

    def __init__(
        self,
        registry: ModelRegistry,
        patient_id: int | None,
        workspace: Workspace | None = None,
        **stream: Any,
    ) -> None:
        self.workspace = workspace or Workspace()
        self.choices = registry.resolve_regions(patient_id)
        loaded: dict[int, LoadedModel] = {}
        for c in self.choices.values():
            if c.model_id not in loaded:
                loaded[c.model_id] = registry.load(c.model_id, **stream)
        self.models: dict[str, LoadedModel] = {
            r: loaded[c.model_id] for r, c in self.choices.items()
        }

    def for_cursor(self, xy: ArrayLike) -> LoadedModel:
        """Model of the region containing the cursor ``xy`` ((x, y) [m], robot base frame)."""
        return self.models[self.workspace.region_of(xy)]
