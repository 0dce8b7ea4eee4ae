"""``myoreach metrics`` (metrics of a trajectory CSV), ``myoreach paths`` (the test paths) and
``myoreach bench metrics`` (compute_metrics on a 10-minute trajectory)."""

from __future__ import annotations

import json
import statistics
import time
from collections.abc import Callable
from enum import StrEnum
from pathlib import Path
from typing import Annotated, NoReturn

import numpy as np
import typer
from numpy.typing import NDArray
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from myoreach.cli.bench import bench_app
from myoreach.tasks import TaskPath

_out = Console()


class PathChoice(StrEnum):
    """The test paths, as the command line spells them."""

    circle = "circle"
    co_ptp = "co-ptp"
    sine1 = "sine1"
    sine2 = "sine2"


def _fail(message: str) -> NoReturn:
    """One line on stderr, exit code 1."""
    typer.echo(f"error: {' '.join(message.split())}", err=True)
    raise typer.Exit(code=1)


def metrics_cmd(
    file: Annotated[Path, typer.Argument(help="Trajectory CSV with a header t,x,y (s, m).")],
    path: Annotated[
        PathChoice, typer.Option("--path", help="Standard path the trajectory follows.")
    ],
    plot: Annotated[
        Path | None, typer.Option(help="Also draw the trajectory and its speed to this PNG.")
    ] = None,
    lowpass: Annotated[
        float | None,
        typer.Option(help="Low-pass the positions at this cut-off [Hz] for the speed metrics."),
    ] = None,
    per_reach: Annotated[
        bool, typer.Option(help="co-ptp only: add the metrics of each reach (directions 1-8).")
    ] = False,
) -> None:
    """Print the trajectory's metrics (paper Eq. 16-19, SPARC, ...) as one JSON object."""
    from myoreach.metrics import compute_metrics
    from myoreach.metrics.trajectory_csv import TrajectoryFileError, read_trajectory_csv
    from myoreach.tasks import get_path

    try:
        t, xy = read_trajectory_csv(file)
    except TrajectoryFileError as exc:
        _fail(str(exc))
    if per_reach and path is not PathChoice.co_ptp:
        _fail("--per-reach needs --path co-ptp")
    task_path = get_path(path.value)
    try:
        m = compute_metrics(t, xy, task_path, lowpass_hz=lowpass)
    except ValueError as exc:
        _fail(f"{file}: {exc}")
    result: dict[str, object] = dict(m.as_dict())
    if per_reach:
        from myoreach.metrics import reach_metrics

        result["reaches"] = {
            str(k): None if r is None else r.as_dict() for k, r in reach_metrics(t, xy).items()
        }
    if plot is not None:
        from myoreach.metrics.plots import plot_trajectory

        try:
            plot_trajectory(t, xy, task_path, m, plot)
        except OSError as exc:
            _fail(f"{plot}: cannot write figure: {exc.strerror}")
    typer.echo(json.dumps(result))


def paths_cmd(
    plot: Annotated[
        Path | None, typer.Option(help="Draw the four paths and the targets to this PNG.")
    ] = None,
) -> None:
    """List the four test paths (section 4.2); optionally draw them (Fig. 24)."""
    from myoreach.tasks import PATH_NAMES, get_path

    table = Table(title="Test paths (robot base frame)")
    for col in ("path", "length L [m]", "vertices", "closed", "start [m]", "end [m]"):
        table.add_column(col)
    for name in PATH_NAMES:
        p = get_path(name)
        table.add_row(
            name,
            f"{p.length:.6f}",
            str(p.points.shape[0]),
            str(p.closed),
            f"({p.start[0]:+.3f}, {p.start[1]:+.3f})",
            f"({p.end[0]:+.3f}, {p.end[1]:+.3f})",
        )
    _out.print(table)
    if plot is not None:
        from myoreach.metrics.plots import plot_paths

        try:
            plot_paths(plot)
        except OSError as exc:
            _fail(f"{plot}: cannot write figure: {exc.strerror}")
        _out.print(f"figure written to {plot}")


def _bench_trajectory(
    minutes: float, fs: float, seed: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """A patient-like trajectory around the circle: wobbling radius and speed, sensor noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(minutes * 60.0 * fs)) / fs
    phase = 2 * np.pi * t / 12.0 + 0.1 * np.sin(2 * np.pi * 0.4 * t)  # one lap per ~12 s
    r = 0.1 + 0.01 * np.sin(2 * np.pi * 0.13 * t) + rng.normal(0.0, 5e-5, t.size)
    xy = np.column_stack([r * np.sin(phase), -0.525 + r * np.cos(phase)])
    return t, xy


def _brute_force_distance(q: NDArray[np.float64], pts: NDArray[np.float64]) -> NDArray[np.float64]:
    """Baseline: every point against every segment, in blocks."""
    a, ab = pts[:-1], np.diff(pts, axis=0)
    den = np.einsum("ij,ij->i", ab, ab)
    out = np.empty(q.shape[0])
    for i in range(0, q.shape[0], 1000):
        e = q[i : i + 1000, None, :] - a
        s = np.clip(np.einsum("kij,ij->ki", e, ab) / den, 0.0, 1.0)
        out[i : i + 1000] = np.linalg.norm(e - s[..., None] * ab, axis=-1).min(axis=1)
    return out


def _median_ms(fn: Callable[[], object], repeats: int, advance: Callable[[], None]) -> float:
    """Median wall time of ``repeats`` calls [ms]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        advance()
    return 1e3 * statistics.median(times)


def _bench_rate(
    task_path: TaskPath, minutes: float, fs: float, repeats: int, advance: Callable[[], None]
) -> list[str]:
    """One table row: timings at sampling rate ``fs`` [Hz]."""
    from myoreach.metrics import compute_metrics, sparc, speeds

    t, xy = _bench_trajectory(minutes, fs)
    v = speeds(t, xy)
    full = _median_ms(lambda: compute_metrics(t, xy, task_path), repeats, advance)
    dist = _median_ms(lambda: task_path.distance(xy), repeats, advance)
    sp = _median_ms(lambda: sparc(v, fs), 1, advance)
    brute = _median_ms(lambda: _brute_force_distance(xy, task_path.points), 1, advance)
    err = float(np.abs(_brute_force_distance(xy, task_path.points) - task_path.distance(xy)).max())
    if err > 1e-12:
        _fail(f"distance disagrees with brute force by {err:.3g} m")
    return [
        f"{fs:g}",
        str(t.size),
        f"{full:.1f}",
        f"{dist:.1f}",
        f"{sp:.1f}",
        f"{brute:.1f}",
        f"{brute / dist:.1f}x",
    ]


def bench_metrics_cmd(
    minutes: Annotated[float, typer.Option(help="Trajectory duration [min].")] = 10.0,
    repeats: Annotated[int, typer.Option(help="Timed runs per case (median reported).")] = 5,
    path: Annotated[PathChoice, typer.Option("--path", help="Standard path.")] = PathChoice.circle,
) -> None:
    """Time compute_metrics on a long trajectory at 60 Hz and 125 Hz (median of runs).

    Columns: all = compute_metrics; distance = TaskPath.distance of every sample; brute =
    the same distances by every point against every segment (baseline, same process); gain =
    brute / distance.
    """
    from myoreach.tasks import get_path

    if minutes <= 0 or repeats < 1:
        _fail("--minutes must be > 0 and --repeats >= 1")
    task_path = get_path(path.value)
    table = Table(title=f"compute_metrics, {minutes:g} min trajectory, path {path.value}")
    for col in ("Hz", "samples", "all [ms]", "distance [ms]", "SPARC [ms]", "brute [ms]", "gain"):
        table.add_column(col, justify="right")
    with Progress(transient=True) as progress:
        task = progress.add_task("benchmarking", total=2 * (2 * repeats + 2))
        for fs in (60.0, 125.0):
            row = _bench_rate(task_path, minutes, fs, repeats, lambda: progress.advance(task))
            table.add_row(*row)
    _out.print(table)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app`` and its benchmark to ``bench_app``."""
    app.command("metrics")(metrics_cmd)
    app.command("paths")(paths_cmd)
    bench_app.command("metrics")(bench_metrics_cmd)
