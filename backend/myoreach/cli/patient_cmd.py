"""Virtual-patient commands: ``musculo``, ``musculo-polar``, ``synth-protocol``, ``bench synth``."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Annotated, NoReturn

import numpy as np
import typer
from rich.console import Console
from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn
from rich.table import Table

from myoreach.cli.bench import bench_app


def _fail(message: str) -> NoReturn:
    Console(stderr=True, soft_wrap=True).print(
        f"[red]error:[/red] {message}", markup=True, highlight=False
    )
    raise typer.Exit(code=1)


def _int_list(text: str | None, what: str) -> list[int] | None:
    if text is None:
        return None
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        _fail(f"--{what} must be comma-separated integers, got {text!r}")


def _float_list(text: str | None, what: str) -> list[float] | None:
    if text is None:
        return None
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        _fail(f"--{what} must be comma-separated numbers, got {text!r}")


def musculo_cmd(
    movement: Annotated[
        str, typer.Option(help="shoulder-abduction, shoulder-flexion or elbow-flexion.")
    ] = "shoulder-abduction",
    load_kg: Annotated[float, typer.Option(help="Dumbbell mass in the hand [kg].")] = 5.0,
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON instead of a table.")] = False,
    out: Annotated[Path, typer.Option(help="Directory for the figure.")] = Path("."),
    dt: Annotated[float, typer.Option(help="Time step [s].")] = 0.02,
) -> None:
    """Static optimisation over one of the paper's validation movements (section 3.1): mean
    activation of each muscle, and a plot of joint angles and activations over time."""
    from myoreach.patient.arm_model import ArmModelError, load_arm_model
    from myoreach.patient.movements import MOVEMENTS, simulate_movement
    from myoreach.patient.plots import plot_movement

    if movement not in MOVEMENTS:
        _fail(f"--movement must be one of {', '.join(MOVEMENTS)}, got {movement!r}")
    if not 0 <= load_kg <= 50 or not np.isfinite(load_kg):
        _fail(f"--load-kg must be in [0, 50], got {load_kg}")
    if not 0 < dt <= 0.5:
        _fail(f"--dt must be in (0, 0.5] s, got {dt}")
    try:
        res = simulate_movement(load_arm_model(), movement, load_kg, dt)
    except ArmModelError as exc:
        _fail(str(exc))
    out.mkdir(parents=True, exist_ok=True)
    fig = plot_movement(
        res, f"{movement}, {load_kg:g} kg in the hand", out / f"musculo_{movement}.png"
    )
    means = res.mean_activation()
    if as_json:
        typer.echo(
            json.dumps(
                {
                    "movement": movement,
                    "load_kg": load_kg,
                    "mean_activation": means,
                    "peak_activation": dict(
                        zip(means, res.activation.max(axis=0).tolist(), strict=True)
                    ),
                    "max_reserve_torque_nm": float(np.abs(res.reserve).max()),
                    "plot": str(fig),
                }
            )
        )
        return
    table = Table(title=f"{movement}, {load_kg:g} kg")
    table.add_column("muscle")
    table.add_column("mean activation", justify="right")
    table.add_column("peak", justify="right")
    for (name, v), p in zip(means.items(), res.activation.max(axis=0), strict=True):
        table.add_row(name, f"{v:.3f}", f"{p:.3f}")
    Console().print(table)
    Console().print(f"plot: {fig}")


def musculo_polar_cmd(
    out: Annotated[Path, typer.Option(help="Directory for the figures.")] = Path("."),
    force: Annotated[float, typer.Option(help="Hand force magnitude [N].")] = 15.0,
    n_angles: Annotated[int, typer.Option(help="Force directions over 360 deg.")] = 48,
) -> None:
    """Per region (L, M, R): each muscle's isometric activation against the direction of a
    horizontal hand force (polar plots, forward up)."""
    from myoreach.patient.activation_grid import ActivationGrid
    from myoreach.patient.plots import plot_polar
    from myoreach.patient.protocol import REGION_HAND_XY

    if not 0 < force <= 40:
        _fail(f"--force must be in (0, 40] N, got {force}")
    if not 4 <= n_angles <= 720:
        _fail(f"--n-angles must be in [4, 720], got {n_angles}")
    out.mkdir(parents=True, exist_ok=True)
    grid = ActivationGrid.build()
    ang = np.arange(n_angles) * 2 * np.pi / n_angles
    f = force * np.column_stack([np.sin(ang), np.cos(ang)])
    for region, xy in REGION_HAND_XY.items():
        act = grid.activations(np.tile(xy, (n_angles, 1)), f)
        path = plot_polar(
            ang,
            act,
            f"region {region}: activation vs. force direction, {force:g} N",
            out / f"musculo_polar_{region}.png",
        )
        Console().print(f"{region}: {path}")


def synth_protocol_cmd(
    subject: Annotated[int, typer.Option(help="Subject number (its own seed).")],
    out: Annotated[Path, typer.Option(help="Output directory.")],
    dates: Annotated[
        str | None, typer.Option(help="Date groups, e.g. 1,2,3 (default 1..7).")
    ] = None,
    levels: Annotated[
        str | None, typer.Option(help="Force levels [N], e.g. 5,25 (default 5,10,15,20,25).")
    ] = None,
    regions: Annotated[str | None, typer.Option(help="Regions, e.g. L,M (default L,M,R).")] = None,
    seed: Annotated[int, typer.Option(help="Master seed.")] = 0,
    mvc: Annotated[bool, typer.Option(help="Also write the MVC trials (out/mvc/).")] = True,
    mains_hz: Annotated[
        float | None, typer.Option(help="Power-line frequency [Hz] (default: settings).")
    ] = None,
    side: Annotated[str, typer.Option(help="Affected (working) arm: right or left.")] = "right",
) -> None:
    """Synthesise the paper's isometric protocol for one subject: one .npz per 85 s sequence
    (S<subject>_D<date>_<region>_<level>N.npz) and one per muscle MVC trial (mvc/)."""
    from myoreach.patient.activation_grid import ActivationGrid
    from myoreach.patient.emg_synth import SynthesisError
    from myoreach.patient.protocol import (
        DATE_GROUPS,
        FORCE_LEVELS,
        REGION_NAMES,
        synth_protocol,
    )
    from myoreach.settings import Settings

    d = _int_list(dates, "dates") or list(DATE_GROUPS)
    lv = _float_list(levels, "levels") or list(FORCE_LEVELS)
    rg = [r.strip() for r in regions.split(",") if r.strip()] if regions else list(REGION_NAMES)
    bad = [r for r in rg if r not in REGION_NAMES]
    if bad:
        _fail(f"--regions must be among L, M, R, got {', '.join(bad)}")
    if any(not 0 < v <= 40 for v in lv):
        _fail(f"--levels must be in (0, 40] N, got {levels}")
    if any(v < 1 for v in d):
        _fail(f"--dates are numbered from 1, got {dates}")
    if subject < 0:
        _fail(f"--subject must be >= 0, got {subject}")
    if side not in ("right", "left"):
        _fail(f"--side must be right or left, got {side!r}")
    hz = mains_hz if mains_hz is not None else Settings().mains_hz
    total = len(d) * (len(lv) * len(rg) + (11 if mvc else 0))
    with Progress(
        TextColumn("[bold]synth[/bold] {task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
    ) as progress:
        task = progress.add_task("activation grid", total=total)
        grid = ActivationGrid.build().for_side("left" if side == "left" else "right")

        def _done(path: Path) -> None:
            progress.update(task, advance=1, description=path.name)

        try:
            written = synth_protocol(
                out, subject, d, lv, rg, seed, hz, grid=grid, mvc=mvc, on_file=_done
            )
        except (SynthesisError, OSError) as exc:
            _fail(str(exc))
    Console().print(f"wrote {len(written)} recordings to {out}")


def bench_synth_cmd(
    seconds: Annotated[float, typer.Option(help="Signal length per measurement [s].")] = 60.0,
) -> None:
    """sEMG synthesis speed as a multiple of real time (offline blocks and live 50 ms chunks)."""
    from myoreach.patient.emg_synth import EmgSynthesizer
    from myoreach.patient.profiles import SessionProfile, SubjectProfile

    if not 1 <= seconds <= 3600:
        _fail(f"--seconds must be in [1, 3600], got {seconds}")
    fs = 2000.0
    n = int(seconds * fs)
    a = np.random.default_rng(0).uniform(0.0, 0.5, (n, 11))
    table = Table(title=f"sEMG synthesis, {seconds:g} s of 11 channels at 2000 Hz")
    table.add_column("mode")
    table.add_column("wall [s]", justify="right")
    table.add_column("x real time (wall)", justify="right")
    table.add_column("x real time (CPU)", justify="right")
    for mode, chunk in (
        ("offline (one block)", n),
        ("live (100 ms chunks)", 200),
        ("live (50 ms chunks)", 100),
    ):
        syn = EmgSynthesizer(SubjectProfile.from_seed(1), SessionProfile.from_seed(1, 1))
        t0, c0 = time.perf_counter(), time.process_time()
        for k in range(0, n, chunk):
            syn.generate(a[k : k + chunk])
        dt, dc = time.perf_counter() - t0, time.process_time() - c0
        table.add_row(mode, f"{dt:.3f}", f"{seconds / dt:.0f}", f"{seconds / max(dc, 1e-9):.0f}")
    from myoreach.patient.virtual_patient import VirtualPatient
    from myoreach.tasks import get_path

    vp = VirtualPatient(seed=1, path=get_path("circle"))
    xy = np.array([0.1, -0.525])
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(0, n, 100):
        vp.set_robot_state(xy, (0.0, 0.0), vp.time)
        vp.generate(100)
        xy = xy + 0.004 * vp.intent.force_xy * 0.05
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    table.add_row(
        "virtual patient, closed loop (50 ms)",
        f"{dt:.3f}",
        f"{seconds / dt:.0f}",
        f"{seconds / max(dc, 1e-9):.0f}",
    )
    Console().print(table)
    Console().print("CPU-time figures are less disturbed by other load on the machine.")


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app``."""
    app.command("musculo")(musculo_cmd)
    app.command("musculo-polar")(musculo_polar_cmd)
    app.command("synth-protocol")(synth_protocol_cmd)
    bench_app.command("synth")(bench_synth_cmd)
