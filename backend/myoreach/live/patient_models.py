"""A patient's registered models for the host, per session: resolved, loaded, cached.

At each ``session_start`` the host asks :meth:`PatientPipelines.prepare` for a fresh
:class:`~myoreach.live.host_pipeline.IntentPipeline` of the session's patient. The registry
says which active model serves each region (:meth:`ModelRegistry.resolve_regions`: the
region's own, else the patient's all-region model, else the nearest region's); the models are
loaded and checked against the live stream only when that set of model ids (or the patient's
latest MVC calibration) changed, so a model activated in the calibration wizard is used from
the next session on, and an unchanged set costs one registry query. A model trained on
MVC-normalised windows (``myoreach train --mvc``, the dashboard wizard) is fed the live
windows rescaled by the patient's latest MVC calibration (:class:`MvcScaledModel`); without
a calibration it is refused. Blocking (database, artifact files): run it in a worker thread.
"""

from __future__ import annotations

import logging
import threading
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from sqlalchemy import Engine

from myoreach.channels import CHANNEL_NAMES, EMG_FS, N_CHANNELS
from myoreach.live.host_pipeline import HostConfig, IntentModel, IntentPipeline
from myoreach.storage import make_session_factory
from myoreach.storage.calibrations import CurrentMvc, current_mvc
from myoreach.tasks.workspace import REGIONS, Workspace

if TYPE_CHECKING:
    from myoreach_models.registry import ModelRegistry, RegionChoice

log = logging.getLogger(__name__)

#: Model sets kept loaded (patients alternating on one station reuse them).
CACHE_SIZE = 4


def stream_of(config: HostConfig) -> dict[str, Any]:
    """The live stream's properties a registered model must match (keywords of
    :meth:`ModelRegistry.load`)."""
    from myoreach_models.datasets.window_set import preprocessing_dict

    return {
        "channel_names": CHANNEL_NAMES,
        "fs": EMG_FS,
        "window": config.window,
        "preprocessing": preprocessing_dict(config.preprocess, config.representation),
    }


class MvcScaledModel:
    """A model trained on MVC-normalised windows, fed live windows rescaled by the patient's
    MVC (:func:`myoreach_models.datasets.mvc_normalisation.normalise_windows`).

    Args:
        inner: the loaded classifier.
        mvc: (n_channels,) the patient's MVC of each channel [V].

    Raises:
        myoreach.signal.SignalError: a bad MVC vector.
    """

    def __init__(self, inner: IntentModel, mvc: npt.ArrayLike) -> None:
        from myoreach.signal.normalisation import check_mvc

        self.inner = inner
        self.classes_ = inner.classes_
        self.mvc = check_mvc(mvc, N_CHANNELS)

    def predict_proba(self, windows: npt.NDArray[np.float32]) -> npt.NDArray[np.float64]:
        """Class probabilities of ``(n_windows, n_channels, length)`` windows [V]."""
        from myoreach_models.datasets.mvc_normalisation import normalise_windows

        return self.inner.predict_proba(normalise_windows(windows, self.mvc))


@dataclass(frozen=True)
class PatientModels:
    """The loaded models of one patient.

    Attributes:
        patient_id: the patient.
        choices: region → which model serves it and why.
        models: region → loaded classifier (a model serving several regions is shared).
        calibration_id: the MVC calibration the models were loaded with (None: none stored,
            or no model takes MVC-normalised windows).
    """

    patient_id: int
    choices: dict[str, RegionChoice]
    models: dict[str, IntentModel]
    calibration_id: int | None = None

    @property
    def model_ids(self) -> dict[str, int]:
        """Region → model id."""
        return {r: c.model_id for r, c in self.choices.items()}

    @property
    def notes(self) -> list[str]:
        """How each region's model was chosen, one line per region."""
        return [self.choices[r].note for r in REGIONS]


def _calibration_used(choices: dict[str, RegionChoice], mvc: CurrentMvc | None) -> int | None:
    """The id of ``mvc`` if a chosen model takes MVC-normalised windows, else None."""
    uses_mvc = any(c.mvc_normalised for c in choices.values())
    return mvc.id if uses_mvc and mvc is not None else None


def cache_key(
    patient_id: int, choices: dict[str, RegionChoice], mvc: CurrentMvc | None = None
) -> tuple[int, ...]:
    """(patient, model id of L, M, R, MVC calibration id or -1): equal keys mean the same
    loaded models. The calibration counts only when a model takes MVC-normalised windows, so a
    new calibration does not reload models that do not use it."""
    cal = _calibration_used(choices, mvc)
    return (patient_id, *(choices[r].model_id for r in REGIONS), -1 if cal is None else cal)


def load_models(registry: ModelRegistry, patient_id: int, config: HostConfig) -> PatientModels:
    """Resolve and load the patient's models, checked against the stream of ``config``.

    A region served by a neighbour's model is logged (warning).

    Raises:
        myoreach_models.registry.RegistryError: the patient has no active model, an
            artifact is missing, or a model takes MVC-normalised windows and the patient has
            no MVC calibration.
        myoreach_models.stream_spec.StreamMismatchError: a model does not fit the stream.
    """
    choices = registry.resolve_regions(patient_id)
    return _load(
        registry,
        patient_id,
        choices,
        config,
        current_mvc(make_session_factory(registry.engine), patient_id),
    )


def _load(
    registry: ModelRegistry,
    patient_id: int,
    choices: dict[str, RegionChoice],
    config: HostConfig,
    mvc: CurrentMvc | None,
) -> PatientModels:
    from myoreach_models.datasets.mvc_normalisation import MVC_KEY
    from myoreach_models.registry import RegistryError

    stream = stream_of(config)
    loaded: dict[int, IntentModel] = {}
    for region, c in choices.items():
        if c.model_id not in loaded:
            if not c.mvc_normalised:  # load() checks the row's preprocessing record again
                loaded[c.model_id] = registry.load(c.model_id, **stream).classifier
            elif mvc is None:
                raise RegistryError(
                    f"model {c.model_id} (region {region}) takes MVC-normalised windows, but "
                    f"patient {patient_id} has no MVC calibration: record one in the "
                    "calibration wizard"
                )
            else:
                pre = {**stream["preprocessing"], MVC_KEY: True}
                clf = registry.load(c.model_id, **{**stream, "preprocessing": pre}).classifier
                loaded[c.model_id] = MvcScaledModel(clf, mvc.mvc)
        if c.source == "nearest":
            log.warning("patient %d: %s", patient_id, c.note)
    return PatientModels(
        patient_id,
        dict(choices),
        {r: loaded[c.model_id] for r, c in choices.items()},
        _calibration_used(choices, mvc),
    )


@dataclass
class PreparedSession:
    """What :meth:`PatientPipelines.prepare` hands the host for one session.

    Attributes:
        models: the patient's models.
        pipeline: a fresh pipeline on them (filter state from rest).
        reused: the models came from the cache (no artifact was read).
    """

    models: PatientModels
    pipeline: IntentPipeline
    reused: bool


class PatientPipelines:
    """Fresh pipelines on each patient's active models, the loaded models cached by
    (patient, model ids). Thread-safe (one preparation at a time).

    Args:
        engine: engine of the migrated station database.
        artifact_dir: the registry's artifact directory.
        config: pipeline settings (the stream every model must fit).
        workspace: workspace whose thirds are the regions.
        cache_size: model sets kept loaded.
    """

    def __init__(
        self,
        engine: Engine,
        artifact_dir: Path,
        config: HostConfig,
        workspace: Workspace | None = None,
        cache_size: int = CACHE_SIZE,
    ) -> None:
        from myoreach_models.registry import ModelRegistry

        self.registry = ModelRegistry(engine, artifact_dir)
        self._sessions = make_session_factory(engine)
        self.config = config
        self.workspace = workspace
        self.cache_size = cache_size
        self._cache: OrderedDict[tuple[int, ...], PatientModels] = OrderedDict()
        self._lock = threading.Lock()
        self.loads = 0
        """Model sets read from artifacts so far (cache misses)."""

    def prepare(self, patient_id: int) -> PreparedSession:
        """A fresh pipeline on the patient's active models (blocking: run in a thread).

        Raises:
            myoreach_models.registry.RegistryError: no active model, missing artifact, or a
                model taking MVC-normalised windows and no MVC calibration of the patient.
            myoreach_models.stream_spec.StreamMismatchError: a model does not fit the stream.
            HostConfigError: a model without classes.
        """
        with self._lock:
            choices = self.registry.resolve_regions(patient_id)
            mvc = current_mvc(self._sessions, patient_id)
            key = cache_key(patient_id, choices, mvc)
            models = self._cache.get(key)
            reused = models is not None
            if models is None:
                models = _load(self.registry, patient_id, choices, self.config, mvc)
                # the first prediction of a new model pays lazy imports: pay it here
                warm = IntentPipeline(models.models, self.config, self.workspace)
                warm.process(np.zeros((self.config.window, N_CHANNELS), np.float32), 0.0)
                self.loads += 1
                self._cache[key] = models
                while len(self._cache) > self.cache_size:
                    self._cache.popitem(last=False)
            self._cache.move_to_end(key)
        pipeline = IntentPipeline(models.models, self.config, self.workspace)
        return PreparedSession(models, pipeline, reused)
