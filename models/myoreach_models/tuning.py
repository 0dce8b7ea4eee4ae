"""Optuna over Table 1's ranges for a network, with median pruning on validation accuracy."""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import optuna
from rich.console import Console
from rich.progress import Progress

from myoreach_models.classifier import ClassifierError
from myoreach_models.datasets.window_set import WindowSet
from myoreach_models.evaluation import fit_validated
from myoreach_models.factory import is_tunable, make_classifier
from myoreach_models.hyperparameters import SEARCH_SPACE, Hyperparameters
from myoreach_models.neural import NeuralClassifier, TrainingOptions
from myoreach_models.subclasses import SubclassClassifier


def suggest(trial: optuna.Trial) -> Hyperparameters:
    """Hyperparameters drawn from :data:`SEARCH_SPACE` (Table 1)."""
    values: dict[str, Any] = {}
    for name, (low, high, log) in SEARCH_SPACE.items():
        if isinstance(low, int) and isinstance(high, int):
            values[name] = trial.suggest_int(name, low, high, log=log)
        else:
            values[name] = trial.suggest_float(name, float(low), float(high), log=log)
    return Hyperparameters(**values)


#: User attribute marking the trial of Table 1's defaults (``run_study(include_defaults=True)``).
DEFAULTS_ATTR = "table1_defaults"


def table1_params() -> dict[str, Any]:
    """Table 1's defaults as a trial's parameters; ``l2_reg`` (no penalty by default) becomes the
    lowest value of its range, 1e-7, a negligible penalty."""
    params = Hyperparameters().to_dict()
    if params["l2_reg"] is None:
        params["l2_reg"] = float(SEARCH_SPACE["l2_reg"][0])
    return params


def defaults_trial(study: optuna.Study) -> optuna.trial.FrozenTrial | None:
    """The study's trial of Table 1's defaults, or None."""
    return next((t for t in study.trials if t.user_attrs.get(DEFAULTS_ATTR)), None)


def make_objective(
    arch: str, train: WindowSet, validation: WindowSet, options: TrainingOptions
) -> Callable[[optuna.Trial], float]:
    """Objective: best validation accuracy of ``arch`` trained with the trial's parameters;
    reports every epoch so the pruner can stop bad trials early.

    ``arch`` is a network or ``<network>@region`` (then ``train`` and ``validation`` need the
    ``region`` group; the pruner sees the sub-class accuracy of each epoch, the objective is
    the accuracy of the classes)."""
    if not is_tunable(arch):
        raise ClassifierError(
            f"tune works on networks (mlcnn, cnn, ..., also as <network>@region), not {arch!r}"
        )

    def objective(trial: optuna.Trial) -> float:
        clf = make_classifier(arch, suggest(trial), replace(options, seed=trial.number))
        net = clf.inner if isinstance(clf, SubclassClassifier) else clf
        assert isinstance(net, NeuralClassifier)

        def on_epoch(epoch: int, acc: float) -> None:
            trial.report(acc, epoch)
            if trial.should_prune():
                raise optuna.TrialPruned()

        net.on_epoch = on_epoch
        report = fit_validated(clf, train, validation)
        assert report.validation_accuracy is not None
        return report.validation_accuracy

    return objective


def run_study(
    objective: Callable[[optuna.Trial], float],
    n_trials: int,
    study_name: str,
    storage: str | None,
    seed: int = 0,
    progress: bool = True,
    include_defaults: bool = False,
) -> optuna.Study:
    """Create or resume ``study_name`` on ``storage`` (any SQLAlchemy URL; None = memory) and
    run ``n_trials`` more trials (TPE sampler, median pruner), with a progress bar.

    ``include_defaults``: the first of them is Table 1's defaults (:func:`table1_params`),
    unless the study already has that trial, so the study says whether tuning beats them."""
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(
        study_name=study_name,
        storage=storage,
        direction="maximize",
        sampler=optuna.samplers.TPESampler(seed=seed),
        pruner=optuna.pruners.MedianPruner(n_startup_trials=5, n_warmup_steps=2),
        load_if_exists=True,
    )
    if include_defaults and defaults_trial(study) is None:
        study.enqueue_trial(table1_params(), user_attrs={DEFAULTS_ATTR: True})
    with Progress(console=Console(stderr=True), disable=not progress, transient=True) as bar:
        task = bar.add_task(f"tuning {study_name}", total=n_trials)

        def tick(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
            best = (
                study.best_value
                if any(t.state == optuna.trial.TrialState.COMPLETE for t in study.trials)
                else float("nan")
            )
            bar.update(task, advance=1, description=f"trial {trial.number} best {best:.3f}")

        study.optimize(objective, n_trials=n_trials, callbacks=[tick])
    return study


def importances(study: optuna.Study) -> dict[str, float]:
    """Parameter importances by Optuna's default evaluator (PED-ANOVA in Optuna 5; empty with
    fewer than two completed trials)."""
    done = [t for t in study.trials if t.state == optuna.trial.TrialState.COMPLETE]
    if len(done) < 2:
        return {}
    try:
        return dict(optuna.importance.get_param_importances(study))
    except (RuntimeError, ValueError):
        return {}


def save_plots(study: optuna.Study, out_dir: Path) -> list[Path]:
    """Optimisation history and parameter importances as PNGs in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization import matplotlib as ovm

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    plots: list[tuple[str, Callable[[optuna.Study], Any]]] = [
        ("history", ovm.plot_optimization_history)
    ]
    if importances(study):
        plots.append(("importances", ovm.plot_param_importances))
    for name, fn in plots:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            ax = fn(study)
        fig = ax.figure
        fig.set_size_inches(7, 4)
        fig.tight_layout()
        path = out_dir / f"{study.study_name}_{name}.png"
        fig.savefig(path, dpi=120)
        plt.close(fig)
        written.append(path)
    return written
