"""The live chain measured: ``myoreach bench live-accuracy`` (its decisions against the
offline ones) and ``myoreach session-report`` (the paper's session table through it)."""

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


def session_report_cmd(
    out_dir: Annotated[Path, typer.Option(help="Folder for table.md, metrics.json, plots.")],
    passes: Annotated[int, typer.Option(min=1, max=20, help="Passes per row.")] = 3,
    rows: Annotated[
        str | None,
        typer.Option(help="Rows as MODE/PATH,... (default: the paper's table).", metavar="ROWS"),
    ] = None,
    seeds: Annotated[
        str,
        typer.Option(help="Virtual patients as SEED,... (each a simulated person with its own "
                     "trained model; 0 is the station's VIRTUAL-1).", metavar="SEEDS"),
    ] = "0",
    as_json: Annotated[bool, typer.Option("--json", help="Print the report as JSON.")] = False,
) -> None:
    """The paper's session table (λs, λd, λl per mode and path, Figs. 30-42) through the live
    chain: the virtual patient and its model through the real sensor, relay, host, robot and
    recorder, one session per row back to back, passes ending at the path's end, for each
    virtual patient; next to the paper's values and the ideal-intent ceiling, with response
    times and trajectory plots."""
    from myoreach.live.session_report import (
        ROWS,
        SessionReportError,
        SessionReportRequest,
        markdown_table,
        run_session_report,
    )
    from myoreach.settings import Settings
    from myoreach.tasks import PATH_NAMES

    chosen = ROWS
    if rows is not None:
        parsed = []
        for item in rows.split(","):
            mode, _, path = item.strip().partition("/")
            if mode not in ("open-loop", "closed-loop") or path not in PATH_NAMES:
                _err.print(f"--rows: {item!r} is not MODE/PATH (MODE open-loop or closed-loop,"
                           f" PATH one of {', '.join(PATH_NAMES)})")  # fmt: skip
                raise typer.Exit(2)
            parsed.append((mode, path))
        chosen = tuple(parsed)
    try:
        seed_list = tuple(int(x) for x in seeds.split(","))
    except ValueError:
        seed_list = ()
    if not seed_list or min(seed_list) < 0 or len(set(seed_list)) != len(seed_list):
        _err.print(f"--seeds: {seeds!r} is not distinct whole numbers >= 0, e.g. 0,1,2")
        raise typer.Exit(2)
    base = Settings()
    req = SessionReportRequest(base.ensure_data_dir(), base.database_url, out_dir,
                               rows=chosen, passes=passes, seeds=seed_list)  # fmt: skip
    try:
        r = asyncio.run(run_session_report(req, lambda m: _err.print(f"[dim]{m}[/dim]")))
    except SessionReportError as exc:
        _err.print(f"session-report: {exc}")
        raise typer.Exit(1) from exc
    if as_json:
        typer.echo(json.dumps(r))
        return
    typer.echo(markdown_table(r))
    typer.echo(f"(response times include the virtual patient's reaction time, "
               f"{r['patient_reaction_time_s']:.2f} s; better than the paper in every row: "
               + ", ".join(f"{k} {v}" for k, v in r["beats_paper"].items()) + ")")
    if len(seed_list) > 1:
        for seed, verdict in r["beats_paper_each_seed"].items():
            typer.echo(f"virtual patient {seed}: better in every row: "
                       + ", ".join(f"{k} {v}" for k, v in verdict.items()))  # fmt: skip
    typer.echo(f"written: {out_dir / 'table.md'}, {out_dir / 'metrics.json'}, plots")


def register(app: typer.Typer) -> None:
    """Add ``myoreach session-report`` and ``myoreach bench live-accuracy``."""
    app.command("session-report")(session_report_cmd)
    bench_app.command("live-accuracy")(bench_live_accuracy_cmd)
