"""``myoreach train``: train a classifier for a patient (and region) from protocol recordings
and register it (database row + artifact file)."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import typer

from myoreach.signal.windows import DEFAULT_WINDOW_INCREMENT, DEFAULT_WINDOW_LENGTH
from myoreach_models.commands.common import err_console, fail, user_errors
from myoreach_models.model_choice import STATION_ARCH


def train_cmd(
    data: Annotated[Path, typer.Option(help="Directory of protocol recordings (.npz).")],
    arch: Annotated[
        str,
        typer.Option(
            help="Architecture, e.g. mlcnn, cnn, lda-htd (default: the station's, chosen by "
            "measurement: myoreach model-choice)."
        ),
    ] = STATION_ARCH,
    patient: Annotated[
        int | None, typer.Option(help="Patient id in the database (default: none).")
    ] = None,
    region: Annotated[
        str, typer.Option(help="L, M, R: train on that region's recordings; all: every region.")
    ] = "all",
    epochs: Annotated[int | None, typer.Option(help="Network epochs (default 30).")] = None,
    window: Annotated[
        int, typer.Option(help="Window length [samples] (default: the host's).")
    ] = DEFAULT_WINDOW_LENGTH,
    increment: Annotated[
        int | None,
        typer.Option(help="Window step for training [samples] (default: the window length)."),
    ] = None,
    live_increment: Annotated[
        int, typer.Option(help="Window step the host will use live [samples] (the host's).")
    ] = DEFAULT_WINDOW_INCREMENT,
    activate: Annotated[
        bool, typer.Option(help="Make it the active model of (patient, region).")
    ] = True,
    settle: Annotated[
        float,
        typer.Option(help="Leave out windows starting less than this after a cue change [s]."),
    ] = 1.0,
    mvc: Annotated[
        bool,
        typer.Option(
            "--mvc",
            help="Divide each channel by its date group's MVC (the MVC trials in DATA/mvc); "
            "live, the host then divides by the patient's latest MVC calibration.",
        ),
    ] = False,
    mvc_trials: Annotated[
        Path | None,
        typer.Option(
            help="Divide every recording by the MVC of this folder of mvc_<muscle>.npz trials "
            "(a calibration the dashboard stored: recordings/patient_<id>/mvc_<stamp>/); for "
            "recordings made with that calibration's sensor placement.",
        ),
    ] = None,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Train on the recordings in DATA (80 % train, 20 % validation by recording) and register
    the model with its metadata in the project's database."""
    from myoreach.settings import Settings
    from myoreach.signal import PreprocessConfig
    from myoreach.storage import Patient, make_engine, make_session_factory, upgrade_database
    from myoreach_models.datasets.mvc_normalisation import folder_mvc, recordings_mvc
    from myoreach_models.datasets.synthetic import load_recordings, recordings_windows
    from myoreach_models.evaluation import fit_validated, maker, spec_of, split_validation
    from myoreach_models.registry import ModelRegistry, hash_files

    if region not in ("L", "M", "R", "all"):
        fail(f"--region must be L, M, R or all, got {region!r}")
    if min(window, live_increment, window if increment is None else increment) < 1:
        fail("--window, --increment and --live-increment must be >= 1 sample")
    if not data.is_dir():
        fail(f"--data {data}: no such directory")
    if mvc and mvc_trials is not None:
        fail("give --mvc (the protocol's DATA/mvc trials) or --mvc-trials DIR, not both")
    settings = Settings()
    console = err_console()
    try:
        make = maker(arch, epochs=epochs, threads=threads)
        clf = make()
        recs = load_recordings(data)
        paths = sorted(data.glob("*.npz"))
        if region != "all":
            keep = [i for i, r in enumerate(recs) if r.region == region]
            if not keep:
                fail(f"no recordings of region {region} in {data}")
            recs = [recs[i] for i in keep]
            paths = [paths[i] for i in keep]
        cfg = PreprocessConfig(fs=recs[0].fs, notch_hz=settings.mains_hz)
        refs = None
        if mvc:
            refs = recordings_mvc(data, recs, cfg.notch_hz)
            paths += sorted((data / "mvc").glob("*.npz"))  # the trials are training data too
        elif mvc_trials is not None:
            ref = folder_mvc(mvc_trials, cfg.notch_hz)
            refs = {(r.subject, r.date_group): ref for r in recs}
            paths += sorted(mvc_trials.glob("mvc_*.npz"))
        ws = recordings_windows(
            recs, cfg, window=window, increment=increment or window, settle=settle, mvc=refs
        )
        by = "recording" if len(recs) >= 5 else None
        fit_set, val_set = split_validation(ws, 0.2, 0, by)
        console.print(
            f"training {arch} on {len(fit_set)} windows ({len(recs)} recordings), "
            f"validating on {len(val_set)}",
            highlight=False,
        )
        report = fit_validated(clf, fit_set, val_set, progress=True)
        assert clf.classes_ is not None
        clf.spec = replace(spec_of(ws, clf.classes_), increment=live_increment)
        if settings.database_url.startswith("sqlite"):
            settings.ensure_data_dir()
        upgrade_database(settings.database_url)
        engine = make_engine(settings.database_url)
        try:
            if patient is not None:
                with make_session_factory(engine)() as s:
                    if s.get(Patient, patient) is None:
                        fail(f"no patient with id {patient}")
            registry = ModelRegistry(engine, settings.data_dir / "models")
            model_id = registry.register(
                clf,
                patient_id=patient,
                region=None if region == "all" else region,
                training_data_hash=hash_files(paths),
                accuracies={
                    "train": report.train_accuracy,
                    "validation": report.validation_accuracy,
                },
                activate=activate,
            )
            row = registry.rows()[0]
        finally:
            engine.dispose()
    except user_errors() as exc:
        fail(str(exc))
    result = {
        "id": model_id,
        "architecture": arch,
        "patient": patient,
        "region": region,
        "mvc_normalised": refs is not None,
        "train_accuracy": report.train_accuracy,
        "validation_accuracy": report.validation_accuracy,
        "artifact_path": row.artifact_path,
        "seconds": report.seconds,
    }
    if as_json:
        typer.echo(json.dumps(result))
    else:
        console.print(
            f"registered model {model_id} ({arch}, patient {patient}, region {region}): "
            f"validation accuracy {report.validation_accuracy:.3f}, artifact {row.artifact_path}",
            highlight=False,
        )


def register(app: typer.Typer) -> None:
    """Add ``train``."""
    app.command("train")(train_cmd)
