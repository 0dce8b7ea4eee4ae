"""The classifiers' commands: ``evaluate``, ``train``, ``tune``, ``results-table``,
``model-choice`` and the ``bench models`` benchmark. Heavy imports (torch, scikit-learn)
happen inside the commands."""

from __future__ import annotations

import typer

from myoreach.cli.bench import bench_app
from myoreach_models.commands import bench, choice, evaluate, results_table, train, tune


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app`` (and ``models`` to ``myoreach bench``)."""
    evaluate.register(app)
    train.register(app)
    tune.register(app)
    results_table.register(app)
    choice.register(app)
    bench.register(bench_app)
