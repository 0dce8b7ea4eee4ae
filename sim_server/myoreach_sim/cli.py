"""Robot-side commands: ``myoreach simulate``, ``simulate-report``, ``robot-workspace``,
``bench sim``."""

from __future__ import annotations

import json
import math
import os
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

_err = Console(stderr=True)


class ModeOption(StrEnum):
    """``--mode`` values."""

    OPEN_LOOP = "open-loop"
    CLOSED_LOOP = "closed-loop"


class PathOption(StrEnum):
    """``--path`` values."""

    CIRCLE = "circle"
    CO_PTP = "co-ptp"
    SINE1 = "sine1"
    SINE2 = "sine2"


class IntentOption(StrEnum):
    """``--intents`` values."""

    IDEAL = "ideal"


def _fail(message: str, code: int = 1) -> None:
    _err.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=code)


def _num(value: float | None, digits: int) -> str:
    return "n/a" if value is None else f"{value:.{digits}f}"


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed:.1f}/{task.total:.1f} s simulated"),
        TimeRemainingColumn(),
        console=_err,
    )


def _run(
    mode: str, path_name: str, duration: float, seed: int, stop_at: float | None, label: str
) -> tuple[Any, dict[str, Any]]:
    from myoreach.tasks import get_path
    from myoreach_sim.controller import Mode
    from myoreach_sim.simulate import run_simulation, summarize

    path = get_path(path_name)
    with _progress() as progress:
        task = progress.add_task(label, total=duration)
        log = run_simulation(
            Mode(mode),
            path,
            duration,
            seed=seed,
            stop_intents_at=stop_at,
            progress=lambda t: progress.update(task, completed=t),
        )
        progress.update(task, completed=duration)
    return log, summarize(log, path)


def simulate(
    out: Annotated[Path, typer.Option(help="CSV file to write (t,x,y,vx,vy,fx,fy,intent).")],
    mode: Annotated[ModeOption, typer.Option(help="Training mode.")] = ModeOption.OPEN_LOOP,
    path: Annotated[PathOption, typer.Option(help="Standard path.")] = PathOption.CIRCLE,
    intents: Annotated[IntentOption, typer.Option(help="Intent source.")] = IntentOption.IDEAL,
    duration: Annotated[float, typer.Option(help="Simulated time [s].")] = 20.0,
    stop_intents_at: Annotated[
        float | None, typer.Option(help="Stop the intent stream at this time [s].")
    ] = None,
    seed: Annotated[int, typer.Option(help="Seed of the F/T sensor noise.")] = 0,
    plot: Annotated[
        Path | None, typer.Option(help="Also save a trajectory plot (PNG) here.")
    ] = None,
) -> None:
    """Run the robot station headless with ideal intents; print the metrics as JSON."""
    if not (math.isfinite(duration) and 0.1 <= duration <= 3600.0):
        _fail(f"--duration must be in [0.1, 3600] s, got {duration}")
    if stop_intents_at is not None and not (
        math.isfinite(stop_intents_at) and stop_intents_at >= 0.0
    ):
        _fail(f"--stop-intents-at must be >= 0 s, got {stop_intents_at}")
    if out.exists() and out.is_dir():
        _fail(f"--out {out} is a directory")
    log, summary = _run(
        mode.value, path.value, duration, seed, stop_intents_at, f"{mode.value} {path.value}"
    )
    from myoreach_sim.simulate import write_csv

    try:
        write_csv(log, out)
    except OSError as exc:
        _fail(f"cannot write {out}: {exc}")
    if plot is not None:
        from myoreach.tasks import get_path
        from myoreach_sim.plotting import plot_run

        plot_run(log, get_path(path.value), mode.value, summary, plot)
        _err.print(f"plot saved to {plot}")
    typer.echo(json.dumps(summary))


def simulate_report(
    out_dir: Annotated[Path, typer.Option(help="Folder for plots, CSVs and metrics.json.")],
    duration: Annotated[float, typer.Option(help="Simulated time per run [s].")] = 40.0,
    seed: Annotated[int, typer.Option(help="Seed of the F/T sensor noise.")] = 0,
    write_csvs: Annotated[bool, typer.Option("--csv/--no-csv", help="Also write CSVs.")] = False,
) -> None:
    """Every path in both modes: trajectory plots, metrics.json, a Markdown table (+ CSVs)."""
    if not (math.isfinite(duration) and 0.1 <= duration <= 3600.0):
        _fail(f"--duration must be in [0.1, 3600] s, got {duration}")
    from myoreach.tasks import get_path
    from myoreach_sim.plotting import plot_run
    from myoreach_sim.simulate import write_csv

    out_dir.mkdir(parents=True, exist_ok=True)
    results: dict[str, dict[str, Any]] = {}
    for mode in ModeOption:
        for path in PathOption:
            key = f"{mode.value}/{path.value}"
            log, summary = _run(mode.value, path.value, duration, seed, None, key)
            stem = f"{mode.value}_{path.value}"
            if write_csvs:
                write_csv(log, out_dir / f"{stem}.csv")
            plot_run(log, get_path(path.value), mode.value, summary, out_dir / f"{stem}.png")
            results[key] = summary
    (out_dir / "metrics.json").write_text(json.dumps(results, indent=2) + "\n")
    lines = [
        "| mode | path | λs | λd | λl | max speed [m/s] | rms dev [mm] | outside | stops |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for key, s in results.items():
        mode_name, path_name = key.split("/")
        lines.append(
            f"| {mode_name} | {path_name} | {_num(s['smoothness'], 3)} "
            f"| {_num(s['range_deviation'], 4)} | {_num(s['normalized_path_length'], 3)} "
            f"| {s['max_tcp_speed']:.3f} | {1e3 * s['rms_distance']:.1f} "
            f"| {s['workspace_violations']} | {s['protective_stops']} |"
        )
    table = "\n".join(lines)
    (out_dir / "metrics.md").write_text(table + "\n")
    typer.echo(table)


def robot_workspace(
    step: Annotated[float, typer.Option(help="Grid spacing [m].")] = 0.01,
    height: Annotated[
        float | None, typer.Option(help="Grip height [m] (default: model's).")
    ] = None,
    plot: Annotated[Path | None, typer.Option(help="Save a conditioning map (PNG) here.")] = None,
) -> None:
    """Check the workspace is reachable with the handle upright; print the worst cond(J)."""
    from myoreach_sim.kinematics import IKError
    from myoreach_sim.ur5_model import HANDLE_HEIGHT
    from myoreach_sim.workspace_check import check_workspace

    if not (math.isfinite(step) and 0.001 <= step <= 0.3):
        _fail(f"--step must be in [0.001, 0.3] m, got {step}")
    if height is not None and not (math.isfinite(height) and -0.5 <= height <= 0.6):
        _fail(f"--height must be in [-0.5, 0.6] m, got {height}")
    try:
        report = check_workspace(step, HANDLE_HEIGHT if height is None else height)
    except IKError as exc:
        _fail(f"workspace not reachable with the handle upright: {exc}")
        return
    if plot is not None:
        from myoreach_sim.plotting import plot_workspace

        plot_workspace(report, plot)
        _err.print(f"plot saved to {plot}")
    typer.echo(
        json.dumps(
            {
                "grid_points": int(report.condition.size),
                "grip_height": report.height,
                "worst_condition": report.worst_condition,
                "worst_xy": [float(v) for v in report.worst_xy],
                "best_condition": float(report.condition.min()),
                "max_ik_error": report.max_position_error,
                "table_contacts": report.table_contacts,
            }
        )
    )


def bench_sim(
    seconds: Annotated[float, typer.Option(help="Simulated seconds per mode.")] = 10.0,
) -> None:
    """Real-time factor of the station with the controller running, and its step time."""
    from myoreach_sim.benchmark import bench_station
    from myoreach_sim.controller import Mode

    if not (math.isfinite(seconds) and 0.1 <= seconds <= 600.0):
        _fail(f"--seconds must be in [0.1, 600], got {seconds}")
    load = os.getloadavg()[0]
    typer.echo(f"1-min load average before the run: {load:.2f} on {os.cpu_count()} CPUs")
    for mode in Mode:
        b = bench_station(mode, seconds)
        typer.echo(
            f"{b.mode:12s} simulated {b.simulated:.1f} s:"
            f" real-time factor {b.real_time_factor:.1f}x wall-clock,"
            f" {b.cpu_time_factor:.1f}x per CPU second of this process"
            f" (physics only {b.physics_only_factor:.0f}x, i.e. the loop costs"
            f" {b.physics_only_factor / b.real_time_factor:.1f}x the bare mj_step);"
            f" controller step median {b.control_median_us:.1f} us, p99 {b.control_p99_us:.1f} us"
            f" (budget 2000 us at 500 Hz); full step median {b.step_median_us:.1f} us,"
            f" i.e. {2000.0 / b.step_median_us:.1f}x real time at the median step"
        )


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app`` and ``bench sim`` to ``myoreach bench``."""
    from myoreach.cli.bench import bench_app

    app.command("simulate")(simulate)
    app.command("simulate-report")(simulate_report)
    app.command("robot-workspace")(robot_workspace)
    bench_app.command("sim")(bench_sim)
