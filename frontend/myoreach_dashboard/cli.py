"""``myoreach dashboard ...``: serve the clinician dashboard; ``myoreach bench dashboard-tick``."""

from __future__ import annotations

import time
from typing import Annotated, Any

import typer
from rich.console import Console
from rich.progress import track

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

    overrides: dict[str, Any] = {}
    if port is not None:
        overrides["dashboard_port"] = port
    if patient_port is not None:
        overrides["patient_screen_port"] = patient_port
    if host is not None:
        overrides["dashboard_host"] = host
    from pydantic import ValidationError
    from sqlalchemy.exc import SQLAlchemyError

    from myoreach.storage import current_revision

    try:
        settings = DashboardSettings(**overrides)
    except ValidationError as e:
        _fail("; ".join(f"{'.'.join(map(str, x['loc']))}: {x['msg']}" for x in e.errors()))
    try:
        migrated = current_revision(settings.database_url) is not None
    except SQLAlchemyError as e:
        _fail(f"cannot open the database {settings.database_url}: {e}")
    if not migrated:
        _fail(f"database {settings.database_url} is not migrated: run `myoreach db upgrade`")
    from myoreach_dashboard.relay_station import RelayStation, RelayStationError

    try:
        app = DashboardApp(settings)
        if isinstance(app.station, RelayStation):
            app.station.wait_connected(5.0)
    except RelayStationError as e:
        _fail(f"relay mode: {e}")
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


@bench_app.command("dashboard-tick")
def bench_tick(
    steps: int = 600,
    station: Annotated[str, typer.Option(help="sim or kinematic")] = "sim",
    chain: Annotated[
        bool, typer.Option(help="also time the EMG chain (records and trains region M first)")
    ] = False,
) -> None:
    """Time the session runner's 60 Hz tick (intent, virtual patient's EMG, recording) against
    the bare station step (same process); with ``--chain`` also the be-the-patient chain
    (EMG → host pipeline → wizard model → post-processing)."""
    import tempfile
    from datetime import date
    from pathlib import Path

    from myoreach.services.consents import ConsentFields
    from myoreach.settings import Settings
    from myoreach.storage import make_engine, make_session_factory, upgrade_database
    from myoreach_dashboard.patient_emg import PatientEmg, load_grid
    from myoreach_dashboard.records import PatientInput, PatientRecords
    from myoreach_dashboard.runner import SessionPlan, SessionRunner
    from myoreach_dashboard.sim_station import SimStation
    from myoreach_dashboard.station import LocalStation, StationView

    if station not in ("sim", "kinematic"):
        _fail("station must be sim or kinematic")

    with tempfile.TemporaryDirectory() as d:
        url = f"sqlite:///{Path(d) / 'bench.db'}"
        upgrade_database(url)
        records = PatientRecords(make_session_factory(make_engine(url)))
        simulated = ConsentFields(date.today(), ("treatment",), "benchmark: simulated patient")
        pid = records.create_patient(PatientInput(code="BENCH"), consent=simulated).id
        st: StationView = SimStation() if station == "sim" else LocalStation(speed=0.08)
        st.set_intent(3)
        t0 = time.perf_counter()
        for _ in track(range(steps), description="station.step"):
            st.step(1 / 60)
        bare = (time.perf_counter() - t0) / steps
        st.reset()
        patient = PatientEmg(load_grid(Settings().data_dir))
        runner = SessionRunner(st, records, trial_timeout=1e9, patient=patient)
        runner.start(SessionPlan(pid, None, "open-loop", "circle", n_trials=20))
        t0 = time.perf_counter()
        for _ in track(range(steps), description="runner.tick"):
            runner.tick(1 / 60)
        full = (time.perf_counter() - t0) / steps
        runner.stop()
        chained = _bench_chain(runner, pid, steps) if chain else None
    _console.print(
        f"({station}) station.step {1e3 * bare:.3f} ms, runner.tick {1e3 * full:.3f} ms "
        f"(ratio {full / bare:.2f}); budget at 60 Hz 16.7 ms -> {16.667e-3 / full:.0f}x headroom"
    )
    if chained is not None:
        _console.print(
            f"({station}) runner.tick with the EMG chain {1e3 * chained:.3f} ms "
            f"(ratio {chained / bare:.2f} vs station.step, {chained / full:.2f} vs virtual)"
        )


def _bench_chain(runner: object, pid: int, steps: int) -> float:
    """Mean runner tick [s] with the ``chain`` source, after recording and training region M."""
    from myoreach_dashboard.calibration import ProtocolRun, train_region_models
    from myoreach_dashboard.emg_chain import EmgChain
    from myoreach_dashboard.runner import SessionPlan, SessionRunner

    assert isinstance(runner, SessionRunner) and runner.patient is not None
    run = ProtocolRun("M", 10.0, 50.0, runner.patient.patient.grid, seed=0)
    while not run.done:
        run.step(1.0)
    models = train_region_models({"M": [run.recording()]})
    runner.set_chain(EmgChain({m.region: live for m in models if (live := m.live_model())}))
    runner.start(SessionPlan(pid, None, "open-loop", "co-ptp", n_trials=20, source="chain"))
    runner.set_manual_intent(3)
    t0 = time.perf_counter()
    for _ in track(range(steps), description="runner.tick (chain)"):
        runner.tick(1 / 60)
    return (time.perf_counter() - t0) / steps


def register(app: typer.Typer) -> None:
    """Add ``myoreach dashboard`` to the root command."""
    app.add_typer(dashboard_app, name="dashboard")
