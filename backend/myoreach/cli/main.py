"""Root of the ``myoreach`` command: assembles the command modules."""

from __future__ import annotations

import importlib

import typer

from myoreach.cli.bench import bench_app

app = typer.Typer(
    help="MyoReach: sEMG-driven upper-limb rehabilitation.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)
app.add_typer(bench_app, name="bench")

# Each module defines ``register(app)`` and adds its commands (and benchmarks to ``bench_app``).
_COMMAND_MODULES = (
    "myoreach.cli.signal_cmd",
    "myoreach.cli.metrics_cmd",
    "myoreach.cli.db_cmd",
    "myoreach.cli.patient_cmd",
    "myoreach.cli.live_cmd",
    "myoreach.cli.live_reports_cmd",
    "myoreach_sim.cli",
    "myoreach_models.cli",
    "myoreach.cli.api_cmd",
    "myoreach.cli.user_cmd",
    "myoreach.cli.report_cmd",
    "myoreach_dashboard.cli",
)

for _name in _COMMAND_MODULES:
    importlib.import_module(_name).register(app)


def main() -> None:
    """Entry point of the ``myoreach`` console script."""
    app()
