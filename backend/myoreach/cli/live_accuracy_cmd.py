"""``myoreach bench live-accuracy``: the live chain's decisions against the offline ones."""

from __future__ import annotations

import asyncio
import json
from pathlib import Path
from typing import Annotated

import typer
from rich.console import Console

from myoreach.cli.bench import bench_app

_err = Console(stderr=True)


def bench_live_accuracy_cmd(
    speed: Annotated[
        float, typer.Option(min=0.1, max=50.0, help="Replay speed (1 = real time).")
    ] = 1.0,
    region: Annotated[str, typer.Option(help="Region of the held-out recording: L, M or R.")] = "M",
    day: Annotated[
        int, typer.Option(min=2, max=7, help="Day (date group) of the held-out recording.")
    ] = 2,
    plot_dir: Annotated[
        Path | None, typer.Option(help="Write the confusion matrix and decision timeline here.")
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Online = offline: stream a held-out protocol recording of the virtual patient through
    a real relay and host, and compare the host's decisions with the same model's offline
    decisions on the same windows (agreement, accuracy of both, per class)."""
    from myoreach.live.live_accuracy import (
        LiveAccuracyError,
        LiveAccuracyRequest,
        run_live_accuracy,
    )
    from myoreach.settings import Settings

    if region not in ("L", "M", "R"):
        _err.print(f"--region must be L, M or R, got {region!r}")
        raise typer.Exit(2)
    base = Settings()
    req = LiveAccuracyRequest(base.ensure_data_dir(), base.database_url, speed=speed,
                              region=region, date_group=day, plot_dir=plot_dir)  # fmt: skip
    try:
        r = asyncio.run(run_live_accuracy(req, lambda m: _err.print(f"[dim]{m}[/dim]")))
    except LiveAccuracyError as exc:
        _err.print(f"live-accuracy: {exc}")
        raise typer.Exit(1) from exc
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(f"held-out recording: day {r['date_group']}, region {r['region']}, "
               f"{r['recording_s']:.0f} s streamed at {r['speed']:g}x real time "
               f"(model {r['model_id']})")  # fmt: skip
    typer.echo(f"windows: {r['windows']} matched, {r['missing_live']} without a live intent, "
               f"{r['extra_live']} live only")  # fmt: skip
    typer.echo(f"agreement live = offline: {r['agreement']:.4f} ({r['disagreements']} "
               f"different, {r['disagreements_not_ties']} of them not ties); max |dp| "
               f"{r['max_abs_proba_diff']:.2e}")  # fmt: skip
    typer.echo(
        f"accuracy on {r['scored']} scored windows (settled {r['settle_s']:g} s after "
        f"each cue): live {r['live_accuracy']:.4f}, offline {r['offline_accuracy']:.4f}"
    )
    typer.echo("per cued class (windows: live / offline):")
    for c, v in r["per_class"].items():
        name = "rest" if c == "0" else f"dir {c}"
        typer.echo(f"  {name:6s} {v['windows']:5d}: {v['live']:.3f} / {v['offline']:.3f}")
    for f in r.get("plots", []):
        typer.echo(f"plot: {f}")


def register(app: typer.Typer) -> None:
    """Add ``myoreach bench live-accuracy``."""
    bench_app.command("live-accuracy")(bench_live_accuracy_cmd)
