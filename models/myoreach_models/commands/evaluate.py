"""``myoreach evaluate``: one architecture on one protocol, printed as JSON or a table."""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from myoreach_models.commands.common import (
    err_console,
    fail,
    parse_hyperparameters,
    parse_subjects,
    user_errors,
)

if TYPE_CHECKING:
    from myoreach_models.hyperparameters import Hyperparameters


class DatasetName(StrEnum):
    """Data sets ``evaluate`` knows."""

    synthetic = "synthetic"
    contraction_intensity = "contraction-intensity"
    multiday = "multiday"


class ProtocolName(StrEnum):
    """Evaluation protocols."""

    paper = "paper"
    within = "within"
    level50 = "level50"
    cross_day = "cross-day"


#: Why ``--mvc`` is refused on ContractionIntensity.
MVC_SYNTHETIC_ONLY = (
    "--mvc is for the synthetic protocol (the MVC trials of each date group in DATA/mvc); "
    "ContractionIntensity is one session per subject"
)
#: Why ``--train-days`` / ``--test-days`` are refused on other data sets.
DAYS_MULTIDAY_ONLY = (
    "--train-days, --test-days, --calibration-s and --adapt are for --dataset multiday"
)

#: LibEMG LDA + HTD window accuracies on ContractionIntensity (README of the data set).
LIBEMG_REFERENCE: dict[str, dict[str, float]] = {
    "within": {"S1": 0.933, "S2": 0.792, "S3": 0.907},
    "level50": {"S1": 0.673, "S2": 0.655, "S3": 0.782},
}


def run_evaluation(
    dataset: str,
    data: Path,
    protocol: str,
    arch: str,
    subjects: list[int] | None = None,
    region: str | None = None,
    epochs: int | None = None,
    increment: int | None = None,
    threads: int = 2,
    progress: bool = True,
    settle: float | None = None,
    hp: Hyperparameters | None = None,
    patience: int | None = None,
    mvc: bool = False,
    mvc_error: float = 0.0,
    seed: int = 0,
    train_days: list[int] | None = None,
    test_days: list[int] | None = None,
    calibration_s: float = 0.0,
    adapt: bool = False,
) -> dict[str, Any]:
    """Run one evaluation and return its result dict (see :mod:`myoreach_models.evaluation`);
    ``mvc`` (synthetic only) divides each recording by its date group's MVC, each reference
    off by ``exp(N(0, mvc_error))``; ``seed`` seeds the models' training (weights, shuffling,
    augmentation; the splits stay fixed), recorded as ``"seed"``; ``train_days`` and
    ``test_days`` (multiday only) are the days of the ``cross-day`` protocol, ``calibration_s``
    and ``adapt`` its per-day calibration
    (:func:`~myoreach_models.evaluation.evaluate_multiday`)."""
    from myoreach_models.datasets.synthetic import PAPER_SETTLE_S
    from myoreach_models.evaluation import (
        RunResult,
        evaluate_contraction_intensity,
        evaluate_multiday,
        evaluate_synthetic,
        maker,
    )
    from myoreach_models.factory import make_classifier

    make_classifier(arch)  # fail early on a bad name
    make = maker(arch, hp, epochs=epochs, seed=seed, threads=threads, patience=patience)
    console = err_console()

    def report(unit: int, res: RunResult) -> None:
        if progress:
            val = "-" if res.validation_accuracy is None else f"{res.validation_accuracy:.3f}"
            console.print(
                f"{arch} {protocol} {unit}: test {res.accuracy:.3f}, validation {val}, "
                f"{res.seconds:.1f} s",
                highlight=False,
            )

    if (
        train_days or test_days or calibration_s or adapt
    ) and dataset != DatasetName.multiday.value:
        fail(DAYS_MULTIDAY_ONLY)
    if dataset == DatasetName.multiday.value:
        if protocol != ProtocolName.cross_day.value:
            fail("the multiday data set has one protocol: --protocol cross-day")
        if mvc:
            fail("--mvc is for the synthetic protocol; multiday has no MVC trials")
        if not train_days or not test_days:
            fail("--protocol cross-day needs --train-days and --test-days, e.g. 1-30 and 31-60")
        result = evaluate_multiday(
            data,
            make,
            train_days,
            test_days,
            progress=progress,
            on_result=report,
            calibration_s=calibration_s,
            adapt=adapt,
        )
    elif dataset == DatasetName.synthetic.value:
        if protocol != ProtocolName.paper.value:
            fail("the synthetic data set has one protocol: --protocol paper")
        result = evaluate_synthetic(
            data,
            make,
            region=region,
            increment=increment,
            progress=progress,
            on_result=report,
            settle=PAPER_SETTLE_S if settle is None else settle,
            mvc=mvc,
            mvc_error=mvc_error,
        )
    else:
        if mvc:
            fail(MVC_SYNTHETIC_ONLY)
        if protocol not in (ProtocolName.within.value, ProtocolName.level50.value):
            fail("contraction-intensity protocols are within and level50")
        result = evaluate_contraction_intensity(
            data, protocol, make, subjects=subjects, progress=progress, on_result=report
        )
    result["arch"] = arch
    result["seed"] = seed
    if hp is not None:
        result["hyperparameters"] = hp.to_dict()
    return result


def strict_json(obj: Any) -> Any:
    """NaN → None so the JSON is strict."""
    if isinstance(obj, float) and math.isnan(obj):
        return None
    if isinstance(obj, dict):
        return {k: strict_json(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return [strict_json(v) for v in obj]
    return obj


def evaluate_cmd(
    dataset: Annotated[DatasetName, typer.Option(help="Which data set.")],
    data: Annotated[Path, typer.Option(help="Directory of the data set's files.")],
    protocol: Annotated[
        ProtocolName,
        typer.Option(
            help="paper (synthetic), within, level50 (contraction-intensity), cross-day (multiday)."
        ),
    ],
    arch: Annotated[
        str, typer.Option(help="mlcnn, cnn, mlcnn-robust, cnn-robust, lda-htd, svm-td7-log, ...")
    ] = "mlcnn",
    subjects: Annotated[
        str | None, typer.Option(help="Subjects, e.g. 1,2,3 or 1-3 (default: all files).")
    ] = None,
    region: Annotated[
        str, typer.Option(help="Synthetic only: L, M, R, or all (one model for all regions).")
    ] = "all",
    epochs: Annotated[int | None, typer.Option(help="Network epochs (default 30).")] = None,
    patience: Annotated[
        int | None, typer.Option(help="Early stopping: epochs without improvement (default 8).")
    ] = None,
    increment: Annotated[
        int | None, typer.Option(help="Synthetic only: window step [samples] (default 450).")
    ] = None,
    settle: Annotated[
        float | None,
        typer.Option(
            help="Synthetic only: leave out windows starting less than this after a cue "
            "change [s] (default 1.0, the paper protocol; 0 keeps the transitions)."
        ),
    ] = None,
    hp: Annotated[
        str | None,
        typer.Option(
            "--hp",
            help="Network hyperparameters: JSON object or file (e.g. the output of tune "
            "--json); default Table 1.",
        ),
    ] = None,
    mvc: Annotated[
        bool,
        typer.Option(
            "--mvc",
            help="Synthetic only: divide each channel by the MVC of its date group (the MVC "
            "trials in DATA/mvc, written by synth-protocol).",
        ),
    ] = False,
    mvc_error: Annotated[
        float,
        typer.Option(
            help="With --mvc: multiply each MVC reference by exp(N(0, SIGMA)) per channel and "
            "date group (seed 0): unreliable MVC trials."
        ),
    ] = 0.0,
    seed: Annotated[
        int, typer.Option(help="Seed of the models' training (the splits stay fixed).")
    ] = 0,
    train_days: Annotated[
        str | None,
        typer.Option(help="Multiday only: the training days, e.g. 1-30 (or 1-10,15)."),
    ] = None,
    test_days: Annotated[
        str | None,
        typer.Option(help="Multiday only: the test days, all after the training days, e.g. 31-60."),
    ] = None,
    calibration_s: Annotated[
        float,
        typer.Option(
            help="Multiday only: S seconds of each recording, after its first second (the "
            "onset), are its day's calibration; every day is normalised by it, test windows "
            "start after it."
        ),
    ] = 0.0,
    adapt: Annotated[
        bool,
        typer.Option(
            "--adapt",
            help="Multiday only, with --calibration-s: one model per test day, trained on the "
            "training days plus that day's calibration.",
        ),
    ] = False,
    threads: Annotated[int, typer.Option(help="torch CPU threads.")] = 2,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
    plot_dir: Annotated[
        Path | None, typer.Option(help="Write the confusion matrix plot into this directory.")
    ] = None,
) -> None:
    """Train and test one architecture under one protocol; print per-subject (or per-group)
    accuracies and their mean."""
    if not data.is_dir():
        fail(f"--data {data}: no such directory")
    if region not in ("L", "M", "R", "all"):
        fail(f"--region must be L, M, R or all, got {region!r}")
    if epochs is not None and epochs < 1:
        fail("--epochs must be >= 1")
    if patience is not None and patience < 0:
        fail("--patience must be >= 0")
    if settle is not None and not settle >= 0:
        fail("--settle must be >= 0")
    if not calibration_s >= 0:
        fail("--calibration-s must be >= 0")
    if not mvc_error >= 0:
        fail("--mvc-error must be >= 0")
    if mvc_error and not mvc:
        fail("--mvc-error needs --mvc")
    hyper = parse_hyperparameters(hp)
    try:
        from myoreach_models.datasets.multiday import parse_days

        train = parse_days(train_days, "--train-days") if train_days is not None else None
        test = parse_days(test_days, "--test-days") if test_days is not None else None
        result = run_evaluation(
            dataset.value,
            data,
            protocol.value,
            arch,
            subjects=parse_subjects(subjects),
            region=None if region == "all" else region,
            epochs=epochs,
            increment=increment,
            threads=threads,
            progress=True,
            settle=settle,
            hp=hyper,
            patience=patience,
            mvc=mvc,
            mvc_error=mvc_error,
            seed=seed,
            train_days=train,
            test_days=test,
            calibration_s=calibration_s,
            adapt=adapt,
        )
        if plot_dir is not None:
            from myoreach_models.plots import plot_confusion

            labels = [str(c) for c in result["classes"]]
            path = plot_confusion(
                result["confusion_matrix"],
                labels,
                f"{arch}, {dataset.value} {protocol.value}",
                plot_dir / f"confusion_{dataset.value}_{protocol.value}_{arch}.png",
            )
            result["confusion_plot"] = str(path)
    except user_errors() as exc:
        fail(str(exc))
    if as_json:
        typer.echo(json.dumps(strict_json(result)))
        return
    from rich.console import Console
    from rich.table import Table

    if "per_day" in result:
        _print_days(result)
        return
    per = result.get("per_subject") or result.get("per_group") or {}
    val = result.get("per_subject_validation") or result.get("per_group_validation") or {}
    ref = LIBEMG_REFERENCE.get(protocol.value, {})
    table = Table(title=f"{arch} on {dataset.value} / {protocol.value}")
    table.add_column("subject" if "per_subject" in result else "date group")
    table.add_column("test accuracy", justify="right")
    table.add_column("validation", justify="right")
    if ref:
        table.add_column("LibEMG LDA+HTD", justify="right")
    for k, v in per.items():
        row = [k, f"{v:.3f}", "-" if val.get(k) is None else f"{val[k]:.3f}"]
        if ref:
            row.append(f"{ref[k]:.3f}" if k in ref else "-")
        table.add_row(*row)
    table.add_row("mean", f"{result['mean_accuracy']:.3f}", "", "" if ref else None)
    Console().print(table)


def _print_days(result: dict[str, Any]) -> None:
    """The ``cross-day`` result as a table: accuracy per test day, then the pooled figure."""
    from rich.console import Console
    from rich.table import Table

    table = Table(
        title=f"{result['arch']} on multiday / cross-day",
        caption=f"trained on days {result['train_days']} ({result['n_train_windows']} windows)"
        + (f", calibration {result['calibration_s']:g} s" if result["calibration_s"] else "")
        + (", adapted per day" if result["adapted"] else ""),
    )
    table.add_column("test day")
    table.add_column("accuracy", justify="right")
    for day, acc in result["per_day"].items():
        table.add_row(day, f"{acc:.3f}")
    table.add_row(f"all ({result['n_test_windows']} windows)", f"{result['mean_accuracy']:.3f}")
    val = result["validation_accuracy"]
    Console().print(table)
    if val is not None:
        Console().print(f"validation (held-out training days): {val:.3f}", highlight=False)


def register(app: typer.Typer) -> None:
    """Add ``evaluate``."""
    app.command("evaluate")(evaluate_cmd)
