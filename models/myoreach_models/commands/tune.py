"""``myoreach tune``: Optuna over Table 1's ranges, study stored on the project's database."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import numpy as np
import typer

from myoreach_models.commands.common import err_console, fail, parse_subjects, user_errors
from myoreach_models.commands.evaluate import DatasetName, ProtocolName

if TYPE_CHECKING:
    from myoreach_models.datasets.window_set import WindowSet


def _tuning_data(
    dataset: str,
    data: Path,
    protocol: str,
    subjects: list[int] | None,
    region: str | None,
    increment: int | None,
    settle: float | None = None,
    mvc: bool = False,
) -> tuple[WindowSet, WindowSet]:
    """(train, validation) window sets; the test part of a protocol is never touched.
    ``mvc`` (synthetic only): windows divided by their date group's MVC."""
    from myoreach.signal.config import PreprocessConfig
    from myoreach_models.commands.evaluate import MVC_SYNTHETIC_ONLY
    from myoreach_models.datasets import contraction_intensity as ci
    from myoreach_models.datasets.mvc_normalisation import recordings_mvc
    from myoreach_models.datasets.synthetic import (
        PAPER_SETTLE_S,
        load_recordings,
        recordings_windows,
    )
    from myoreach_models.evaluation import split_validation

    if dataset == DatasetName.synthetic.value:
        recs = load_recordings(data)
        if region is not None:
            recs = [r for r in recs if r.region == region]
            if not recs:
                fail(f"no recordings of region {region} in {data}")
        kwargs: dict[str, Any] = {"increment": increment} if increment else {}
        if mvc:
            kwargs["mvc"] = recordings_mvc(data, recs, PreprocessConfig(fs=recs[0].fs).notch_hz)
        ws = recordings_windows(recs, settle=PAPER_SETTLE_S if settle is None else settle, **kwargs)
        return split_validation(ws, 0.2, 0, "recording" if len(recs) >= 5 else None)
    if mvc:
        fail(MVC_SYNTHETIC_ONLY)
    if protocol not in ci.PROTOCOLS:
        fail("contraction-intensity protocols are within and level50")
    subject = (subjects or ci.available_subjects(data) or [1])[0]
    train, _ = ci.protocol_split(
        ci.subject_windows(ci.load_subject(ci.subject_path(data, subject))), protocol
    )
    return split_validation(train, 0.2, 0, "trial")


def tune_cmd(
    dataset: Annotated[DatasetName, typer.Option(help="Which data set.")],
    data: Annotated[Path, typer.Option(help="Directory of the data set's files.")],
    protocol: Annotated[ProtocolName, typer.Option(help="paper, within, level50.")] = (
        ProtocolName.paper
    ),
    arch: Annotated[
        str, typer.Option(help="Network to tune (mlcnn, cnn, ..., or <network>@region).")
    ] = "mlcnn",
    trials: Annotated[int, typer.Option(help="Number of trials to run.")] = 50,
    epochs: Annotated[int, typer.Option(help="Maximum epochs per trial.")] = 10,
    subjects: Annotated[
        str | None, typer.Option(help="contraction-intensity: subject to tune on (first used).")
    ] = None,
    region: Annotated[str, typer.Option(help="synthetic: L, M, R or all.")] = "all",
    increment: Annotated[int | None, typer.Option(help="synthetic: window step.")] = None,
    settle: Annotated[
        float | None,
        typer.Option(help="synthetic: transition left out after each cue change [s] (1.0)."),
    ] = None,
    subsample: Annotated[
        int,
        typer.Option(help="Keep every K-th training and validation window (cheaper trials)."),
    ] = 1,
    study_name: Annotated[
        str | None, typer.Option(help="Study name (default: derived from the arguments).")
    ] = None,
    storage: Annotated[
        str | None,
        typer.Option(help="Optuna storage URL (default: the project's database URL)."),
    ] = None,
    mvc: Annotated[
        bool,
        typer.Option("--mvc", help="synthetic: divide each channel by its date group's MVC."),
    ] = False,
    include_defaults: Annotated[
        bool,
        typer.Option(
            "--include-defaults", help="Make the first trial Table 1's defaults (a baseline)."
        ),
    ] = False,
    plot_dir: Annotated[Path, typer.Option(help="Where the plots go.")] = Path("plots"),
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    seed: Annotated[int, typer.Option(help="Sampler seed.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="Print the result as JSON.")] = False,
) -> None:
    """Tune a network's Table 1 hyperparameters with Optuna (TPE, median pruning); print the
    best trial and the parameter importances and save their plots. Several machines sharing
    one --storage URL (e.g. PostgreSQL) work on the same study."""
    from myoreach.settings import Settings
    from myoreach_models.factory import NETWORK_ARCHS, is_tunable
    from myoreach_models.neural import TrainingOptions
    from myoreach_models.tuning import (
        defaults_trial,
        importances,
        make_objective,
        run_study,
        save_plots,
    )

    if trials < 1 or epochs < 1:
        fail("--trials and --epochs must be >= 1")
    if settle is not None and not settle >= 0:
        fail("--settle must be >= 0")
    if subsample < 1:
        fail("--subsample must be >= 1")
    if not is_tunable(arch):
        fail(
            f"--arch must be a network ({', '.join(NETWORK_ARCHS)}), also as "
            f"<network>@region, got {arch!r}"
        )
    if not data.is_dir():
        fail(f"--data {data}: no such directory")
    if region not in ("L", "M", "R", "all"):
        fail(f"--region must be L, M, R or all, got {region!r}")
    settings = Settings()
    url = storage or settings.database_url
    if url.startswith("sqlite") and storage is None:
        settings.ensure_data_dir()
    name = study_name or f"{arch}-{dataset.value}-{protocol.value}-{region}" + (
        "-mvc" if mvc else ""
    )
    console = err_console()
    try:
        train, val = _tuning_data(
            dataset.value,
            data,
            protocol.value,
            parse_subjects(subjects),
            None if region == "all" else region,
            increment,
            settle,
            mvc,
        )
        if subsample > 1:
            train = train.subset(np.arange(0, len(train), subsample))
            val = val.subset(np.arange(0, len(val), subsample))
        opts = TrainingOptions(epochs=epochs, patience=0, threads=threads)
        objective = make_objective(arch, train, val, opts)
        study = run_study(objective, trials, name, url, seed, include_defaults=include_defaults)
    except user_errors() as exc:
        fail(str(exc))
    imp = importances(study)
    plots = save_plots(study, plot_dir)
    best = study.best_trial
    baseline = defaults_trial(study)
    result = {
        "study": name,
        "storage": url,
        "n_trials": len(study.trials),
        "n_train_windows": len(train),
        "n_validation_windows": len(val),
        "states": {
            st: sum(t.state.name == st for t in study.trials) for st in ("COMPLETE", "PRUNED")
        },
        "best_value": best.value,
        "best_params": best.params,
        "importances": imp,
        "plots": [str(p) for p in plots],
        "defaults_trial": None if baseline is None else baseline.number,
        "defaults_state": None if baseline is None else baseline.state.name,
        "defaults_value": None if baseline is None else baseline.value,
    }
    if as_json:
        typer.echo(json.dumps(result))
        return
    console.print(f"best trial {best.number}: validation accuracy {best.value:.4f}")
    if baseline is not None:
        done = baseline.state.name == "COMPLETE" and baseline.value is not None
        value = f"{baseline.value:.4f}" if done else baseline.state.name.lower()
        console.print(f"Table 1's defaults (trial {baseline.number}): {value}")
    for k, v in best.params.items():
        console.print(f"  {k} = {v}")
    if imp:
        console.print("parameter importances:")
        for k, v in imp.items():
            console.print(f"  {k}: {v:.3f}")
    console.print(f"plots: {', '.join(str(p) for p in plots)}")


def register(app: typer.Typer) -> None:
    """Add ``tune``."""
    app.command("tune")(tune_cmd)
