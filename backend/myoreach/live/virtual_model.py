"""The virtual patient's registered classifier: trained once on its synthetic isometric
protocol recordings, registered in the model registry, loaded by the host like any patient's.
"""

from __future__ import annotations

from pathlib import Path
from typing import Final

from sqlalchemy import Engine

from myoreach.live.host_pipeline import HostConfig, IntentModel
from myoreach.patient.activation_grid import ActivationGrid
from myoreach.tasks.workspace import REGIONS
from myoreach_models.model_choice import STATION_ARCH

#: Classifier trained for the virtual patient: the station's, chosen by measurement.
VIRTUAL_ARCH: Final[str] = STATION_ARCH
VIRTUAL_LEVEL: Final[float] = 10.0
VIRTUAL_PATIENT_CODE: Final[str] = "VIRTUAL-1"


def virtual_patient_code(seed: int) -> str:
    """Patient code of the virtual patient of ``seed`` (0: :data:`VIRTUAL_PATIENT_CODE`)."""
    return VIRTUAL_PATIENT_CODE if seed == 0 else f"{VIRTUAL_PATIENT_CODE}-S{seed}"


def preprocessing_of(config: HostConfig) -> dict[str, object]:
    """The preprocessing record a model must have been trained with to serve ``config``."""
    from myoreach_models.datasets.window_set import preprocessing_dict

    return preprocessing_dict(config.preprocess, config.representation)


def ensure_virtual_model(
    engine: Engine,
    artifact_dir: Path,
    patient_id: int,
    grid: ActivationGrid,
    config: HostConfig,
    *,
    subject: int = 1,
    seed: int = 0,
    date_group: int = 1,
) -> int:
    """Id of the patient's active all-region model; trains and registers one if missing."""
    from myoreach_models.datasets.synthetic import recordings_windows, training_settle
    from myoreach_models.evaluation import spec_of
    from myoreach_models.factory import make_classifier
    from myoreach_models.registry import ModelRegistry

    registry = ModelRegistry(engine, artifact_dir)
    row = registry.active_row(patient_id, None)
    if (
        row is not None
        and Path(row.artifact_path).is_file()
        and Path(row.artifact_path).suffix != ".pkl"
    ):
        return int(row.id)
    # else train a new one (the artifact is gone, or a pickle of an earlier version, which is
    # never loaded): it becomes the active one
    from myoreach.patient.protocol import ProtocolSynthesizer

    synth = ProtocolSynthesizer(subject=subject, seed=seed, grid=grid)
    recs = [synth.isometric(VIRTUAL_LEVEL, r, date_group) for r in REGIONS]
    data = recordings_windows(
        recs,
        config.preprocess,
        window=config.window,
        increment=config.window,
        representation=config.representation,
        settle=training_settle(recs),  # the cue transitions carry labels not yet answered
    )
    clf = make_classifier(VIRTUAL_ARCH)
    report = clf.fit(data.windows, data.labels)
    assert clf.classes_ is not None
    clf.spec = spec_of(data, clf.classes_)
    return registry.register(
        clf, patient_id=patient_id, accuracies={"train": report.train_accuracy}
    )


def load_patient_models(
    engine: Engine, artifact_dir: Path, patient_id: int, config: HostConfig
) -> dict[str, IntentModel]:
    """The patient's active L/M/R models from the registry, checked against the stream.

    Per region: the region's own model, else the patient's all-region model, else the
    nearest region's (logged; see :func:`myoreach.live.patient_models.load_models`).

    Raises:
        myoreach_models.registry.RegistryError: no active model at all.
        myoreach_models.stream_spec.StreamMismatchError: a model does not fit the stream.
    """
    from myoreach.live.patient_models import load_models
    from myoreach_models.registry import ModelRegistry

    return load_models(ModelRegistry(engine, artifact_dir), patient_id, config).models
