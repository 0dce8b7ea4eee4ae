"""``myoreach model-choice``: the measured families, the live budget and the station's choice."""

from __future__ import annotations

from typing import Annotated

import typer


def _pct(x: float | None) -> str:
    return "–" if x is None else f"{100 * x:.1f}"


def model_choice_cmd(
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Print every measured family's accuracies, decision time and training time, whether it is
    within the live budget, and the one the station trains (the rule of
    ``myoreach_models.model_choice``)."""
    import json
    from dataclasses import asdict

    from rich.console import Console
    from rich.table import Table

    from myoreach_models.model_choice import (
        LIVE_P99_MS,
        MEASUREMENTS,
        STATION_ARCH,
        TRAIN_BUDGET_S,
    )

    if as_json:
        rows = [
            {**asdict(m), "score": m.score, "within_budget": m.within_budget} for m in MEASUREMENTS
        ]
        typer.echo(json.dumps({"station_arch": STATION_ARCH, "families": rows}))
        return
    table = Table(
        title="Model families (window accuracy %, higher is better)",
        caption=f"budget: decision p99 ≤ {LIVE_P99_MS:g} ms CPU, training ≤ {TRAIN_BUDGET_S:g} s "
        f"per region; the station trains {STATION_ARCH}",
    )
    for col in (
        "family",
        "within",
        "level50",
        "virtual",
        "other day",
        "mean",
        "p99 ms",
        "train s",
        "budget",
    ):
        table.add_column(col, justify="left" if col == "family" else "right", no_wrap=True)
    ranked = sorted(MEASUREMENTS, key=lambda m: -(m.score if m.score is not None else -1.0))
    for m in ranked:
        table.add_row(
            f"[bold]{m.arch}[/bold]" if m.arch == STATION_ARCH else m.arch,
            *(_pct(a) for a in m.accuracies),
            _pct(m.score),
            "–" if m.decision_p99_ms is None else f"{m.decision_p99_ms:.2f}",
            "–" if m.train_s is None else f"{m.train_s:.1f}",
            "yes" if m.within_budget else "no",
        )
    console = Console()
    Console(width=max(console.width, 120)).print(table)


def register(app: typer.Typer) -> None:
    """Add ``model-choice``."""
    app.command("model-choice")(model_choice_cmd)
