"""``myoreach dashboard ...``: serve the clinician dashboard; ``myoreach bench dashboard-tick``."""

from __future__ import annotations

import time
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import track
from sqlalchemy.exc import IntegrityError, OperationalError

from myoreach.cli.bench import bench_app

dashboard_app = typer.Typer(help="Clinician dashboard and patient screen (viser).")
_console = Console()


def _fail(message: str) -> None:
    _console.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=1)


@dashboard_app.command("serve")
def serve(
    port: Annotated[int | None, typer.Option(help="Clinician dashboard port")] = None,
    patient_port: Annotated[int | None, typer.Option(help="Patient screen port")] = None,
    host: Annotated[str | None, typer.Option(help="Interface to bind")] = None,
) -> None:
    """Run the dashboard until Ctrl-C (database: MYOREACH_DATABASE_URL, migrated)."""
    from myoreach_dashboard.app import DashboardApp
    from myoreach_dashboard.settings import DashboardSettings

    overrides: dict[str, object] = {}
    if port is not None:
        overrides["dashboard_port"] = port
    if patient_port is not None:
        overrides["patient_screen_port"] = patient_port
    if host is not None:
        overrides["dashboard_host"] = host
    try:
        settings = DashboardSettings(**overrides)
    except ValueError as e:
        _fail(str(e))
    app = DashboardApp(settings)
    try:
        app.start()
    except OSError as e:
        _fail(f"cannot listen: {e}")
    _console.print(f"Clinician dashboard: {app.url}\nPatient screen:      {app.patient_screen_url}")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        pass
    finally:
        app.stop()


@dashboard_app.command("create-clinician")
def create_clinician(
    username: str,
    password: Annotated[str, typer.Option(prompt=True, hide_input=True, confirmation_prompt=True)],
    role: Annotated[str, typer.Option(help="clinician or admin")] = "clinician",
) -> None:
    """Add a clinician account (argon2-hashed password) to the database."""
    from myoreach.settings import Settings
    from myoreach.storage import USER_ROLES, User, make_engine, make_session_factory
    from myoreach_dashboard.auth import hash_password

    if role not in USER_ROLES:
        _fail(f"role must be one of {', '.join(USER_ROLES)}")
    if not username.strip() or not password:
        _fail("username and password must not be empty")
    factory = make_session_factory(make_engine(Settings().database_url))
    try:
        with factory() as db:
            db.add(
                User(username=username.strip(), password_hash=hash_password(password), role=role)
            )
            db.commit()
    except IntegrityError:
        _fail(f"user {username!r} already exists")
    except OperationalError as e:
        _fail(f"database not ready (run `myoreach db upgrade`): {e.orig}")
    _console.print(f"created {role} {username!r}")


@bench_app.command("dashboard-tick")
def bench_tick(steps: int = 600) -> None:
    """Time the session runner's 60 Hz tick against the bare station step (same process)."""
    import tempfile
    from pathlib import Path

    from myoreach.storage import make_engine, make_session_factory, upgrade_database
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_dashboard.runner import SessionPlan, SessionRunner
    from myoreach_dashboard.station import LocalStation

    with tempfile.TemporaryDirectory() as d:
        url = f"sqlite:///{Path(d) / 'bench.db'}"
        upgrade_database(url)
        records = PatientRecords(make_session_factory(make_engine(url)))
        pid = records.create_patient(PatientInput(code="BENCH")).id
        station = LocalStation(speed=0.08)
        station.set_intent(3)
        t0 = time.perf_counter()
        for _ in track(range(steps), description="station.step"):
            station.step(1 / 60)
        bare = (time.perf_counter() - t0) / steps
        station.reset()
        runner = SessionRunner(station, records, trial_timeout=1e9)
        runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=20))
        t0 = time.perf_counter()
        for _ in track(range(steps), description="runner.tick"):
            runner.tick(1 / 60)
        full = (time.perf_counter() - t0) / steps
    _console.print(
        f"station.step {1e3 * bare:.3f} ms, runner.tick {1e3 * full:.3f} ms "
        f"(ratio {full / bare:.2f}); budget at 60 Hz 16.7 ms -> {16.667e-3 / full:.0f}x headroom"
    )


def register(app: typer.Typer) -> None:
    """Add ``myoreach dashboard`` to the root command."""
    app.add_typer(dashboard_app, name="dashboard")
