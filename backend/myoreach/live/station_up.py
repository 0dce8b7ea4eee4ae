"""``myoreach up``: the whole station, each piece its own supervised process.

Relay, robot, host, sensor (the virtual patient, or an amplifier's LSL stream with
``--emg lsl:NAME``: checked before anything starts), station recorder, API and dashboard
are started in that order; the supervisor prints where to open the dashboard and how to log
in, then keeps them running: a child that dies is restarted with back-off, within a
restart budget (past it the station reports itself ``failed`` and the other children keep
running). The station's health is written to ``<data_dir>/run/station.json`` for the API's
health endpoint and the dashboard. Sessions a crash left running are closed
(``interrupted``) at start-up. Ctrl-C (or SIGTERM) stops every child cleanly, the station's
peers first.
"""

from __future__ import annotations

import asyncio
import secrets
import shutil
import signal
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from myoreach.api.accounts import FIRST_ADMIN_PASSWORD_FILE
from myoreach.live.credentials import PROCESS_ROLES, role_credential
from myoreach.live.processes import READY_LINE
from myoreach.live.settings import LiveSettings
from myoreach.live.station_health import ChildHealth, write_health
from myoreach.live.supervisor import Supervisor

if TYPE_CHECKING:
    from myoreach.live.lsl import StreamCheck


class UpError(RuntimeError):
    """The station could not be brought up."""


#: How ``myoreach up --emg`` is written.
EMG_CHOICES = (
    "virtual or lsl:NAME (NAME: the amplifier's LSL stream; myoreach lsl-streams lists them)"
)


@dataclass(frozen=True)
class EmgInput:
    """Where the station's EMG comes from.

    Attributes:
        kind: ``virtual`` (the virtual patient) or ``lsl`` (an amplifier's LSL stream).
        stream: the LSL stream's name (``lsl``).
        unit: the unit the operator states for a stream that declares none (``lsl``).
        resolve_timeout: how long ``up`` looks for the stream before starting anything [s].
    """

    kind: Literal["virtual", "lsl"] = "virtual"
    stream: str = ""
    unit: str | None = None
    resolve_timeout: float = 5.0

    @classmethod
    def parse(cls, text: str, unit: str | None = None) -> EmgInput:
        """``virtual`` or ``lsl:NAME``, with ``unit`` (``--emg-unit``) for ``lsl`` only.

        Raises:
            ValueError: anything else, an empty NAME, a unit for the virtual patient or a
                unit that is not V, mV or uV (the message says what is accepted).
        """
        from myoreach.live.lsl import LslUnitError, volts_per_unit

        if text == "virtual":
            if unit is not None:
                raise ValueError("--emg-unit is for an LSL stream (--emg lsl:NAME); the"
                                 " virtual patient's EMG is in volts")  # fmt: skip
            return cls()
        kind, sep, name = text.partition(":")
        if kind != "lsl" or not sep:
            raise ValueError(f"--emg must be {EMG_CHOICES}, got {text!r}")
        if not name.strip():
            raise ValueError(f"--emg lsl:NAME needs the stream's NAME, got {text!r}")
        if unit is not None:
            try:
                volts_per_unit(unit)
            except LslUnitError as exc:
                raise ValueError(f"--emg-unit: {exc}") from None
        return cls("lsl", name, unit)

    def describe(self) -> str:
        """For people: ``virtual patient`` or ``LSL stream 'NAME'``."""
        return "virtual patient" if self.kind == "virtual" else f"LSL stream {self.stream!r}"

    def sensor_args(self, path: str) -> list[str]:
        """The ``sensor`` child's command (``path``: the virtual patient's task path)."""
        if self.kind == "virtual":
            return ["virtual-patient", "--path", path, "--wait-for-trial"]
        args = ["lsl-sensor", "--stream", self.stream]
        return args if self.unit is None else [*args, "--unit", self.unit]


def check_lsl_input(emg: EmgInput, settings: LiveSettings) -> StreamCheck:
    """Resolve and check the LSL stream of ``emg`` (this process's liblsl is pointed at the
    station's configuration, :func:`~myoreach.live.lsl.station_lsl_config`).

    Raises:
        UpError: the stream is not found within ``emg.resolve_timeout`` or cannot feed the
            station (the message names it and says what to change).
    """
    from myoreach.live.lsl import LslError, inspect_stream, station_lsl_config, use_local_lsl

    config = use_local_lsl(station_lsl_config(settings))
    try:
        check = inspect_stream(emg.stream, timeout=emg.resolve_timeout, unit=emg.unit)
    except LslError as exc:
        raise UpError(f"{exc}: is the amplifier's LSL outlet running on this machine (LSL"
                      f" configuration {config})? myoreach lsl-streams lists the streams"
                      " found; nothing was started") from None  # fmt: skip
    if not check.usable:
        raise UpError(f"LSL stream {emg.stream!r} cannot feed the station: {check.reason};"
                      " nothing was started")  # fmt: skip
    return check


@dataclass(frozen=True)
class UpPlan:
    """What to start.

    Attributes:
        settings: live settings (relay port, token; a random token if empty).
        mode: robot mode.
        path: task path of the virtual patient.
        api_port: REST API port.
        dashboard_port: clinician dashboard port.
        emg: the sensor: the virtual patient (default) or an amplifier's LSL stream.
    """

    settings: LiveSettings
    mode: str = "open-loop"
    path: str = "circle"
    api_port: int = 8000
    dashboard_port: int = 8090
    emg: EmgInput = field(default_factory=EmgInput)


def myoreach_command() -> list[str]:
    """The root ``myoreach`` command of this environment (its console script)."""
    script = Path(sys.executable).parent / "myoreach"
    found = str(script) if script.exists() else shutil.which("myoreach")
    if found is None:
        raise UpError("the myoreach console script is not installed in this environment")
    return [found]


def _first_admin(s: LiveSettings) -> str | None:
    """Create the first admin account on a station without accounts (see
    :func:`myoreach.api.accounts.ensure_first_admin`); its password, or ``None``."""
    from myoreach.api.accounts import ensure_first_admin
    from myoreach.api.settings import ApiSettings
    from myoreach.storage import make_engine, make_session_factory

    engine = make_engine(s.database_url)
    try:
        with make_session_factory(engine)() as db:
            return ensure_first_admin(
                db, ApiSettings(data_dir=s.data_dir, database_url=s.database_url)
            )
    finally:
        engine.dispose()


async def run_up(plan: UpPlan, say: Callable[[str], None]) -> str:
    """Bring the station up and supervise it until cancelled.

    Returns:
        Why it stopped (``"interrupted"``).

    Raises:
        UpError: the LSL stream of ``plan.emg`` is missing or unfit (before any child).
    """
    from myoreach.live.session_runner import prepare_station

    s = plan.settings
    s.ensure_data_dir()
    if plan.emg.kind == "lsl":
        say(f"checking {plan.emg.describe()}")
        check = await asyncio.to_thread(check_lsl_input, plan.emg, s)
        stated = " (stated with --emg-unit)" if check.unit_stated else ""
        say(f"{plan.emg.describe()}: {check.n_channels} channels at {check.fs:g} Hz in"
            f" {check.unit!r}{stated}, source id {check.source_id!r}: usable")  # fmt: skip
    patient_id = await asyncio.to_thread(
        prepare_station, s.data_dir, s.database_url, say, close_running=True
    )
    first_password = await asyncio.to_thread(_first_admin, s)
    secret = s.station_token.get_secret_value() or secrets.token_urlsafe(32)

    def credential(process: str) -> dict[str, str]:
        """The environment that gives ``process`` its own relay credential (the station
        secret itself only to the relay)."""
        if process == "relay":
            return {"MYOREACH_STATION_TOKEN": secret}
        return {"MYOREACH_STATION_TOKEN": role_credential(secret, PROCESS_ROLES[process])}

    env = {
        "MYOREACH_DATA_DIR": str(s.data_dir),
        "MYOREACH_DATABASE_URL": s.database_url,
        "MYOREACH_RELAY_PORT": str(s.relay_port),
        "MYOREACH_STATION_ID": s.station_id,
        "MYOREACH_API_PORT": str(plan.api_port),
        "MYOREACH_DASHBOARD_PORT": str(plan.dashboard_port),
        "MYOREACH_STATION": "relay",  # the dashboard drives this station, not one in-process
    }

    def health(children: dict[str, ChildHealth]) -> None:
        write_health(s.data_dir, children)

    sup = Supervisor(s.data_dir / "logs" / "station", env, on_change=health, say=say)
    root = myoreach_command()
    try:
        say("starting relay")
        await sup.start("relay", ["relay"], ready_line="relay listening", env=credential("relay"))
        say(f"starting robot, host, sensor ({plan.emg.describe()}), recorder")
        # each is "running" once it is on the relay (also after a restart), not before
        children = (
            ("robot", ["robot-process", "--mode", plan.mode]),
            # each session's patient comes with its session_start; the virtual patient's
            # models are preloaded (first session without a wait, lazy imports warmed)
            ("host", ["host-process", "--patient-id", str(patient_id)]),
            ("sensor", plan.emg.sensor_args(plan.path)),
            ("recorder", ["recorder-process"]),
        )
        for name, args in children:
            await sup.start(name, args, ready_line=READY_LINE, timeout=120.0,
                            env=credential(name))  # fmt: skip
        say("starting API and dashboard")
        await sup.start("api", ["api"], command=root, env=credential("api"))
        dash = await sup.start(
            "dashboard", ["dashboard", "serve"], command=root,
            ready_line="Clinician dashboard:", timeout=120, env=credential("dashboard"),
        )  # fmt: skip
        say(dash.ready)
        say(f"REST API: http://127.0.0.1:{plan.api_port}/docs")
        if first_password is not None:
            where = s.data_dir / FIRST_ADMIN_PASSWORD_FILE
            if sys.stderr.isatty():  # a person reads it, not a service log
                say(f"first start: created the account 'admin' with password {first_password}\n"
                    f"  (shown once; also in {where}, mode 0600)")  # fmt: skip
            else:
                say(f"first start: created the account 'admin'; its password is in {where} "
                    "(mode 0600; not printed, this output is not a terminal)")  # fmt: skip
        say(
            "log in with a clinician account; create one with\n"
            "  myoreach user create --username NAME --role clinician --password-stdin"
        )
        say(f"logs: {sup.log_dir}; health: {s.data_dir / 'run' / 'station.json'}")
        say("Ctrl-C stops everything")
        await sup.supervise()
    finally:
        # the recorder first: it closes a running session as stopped with the station
        await sup.stop_all(
            order=("recorder", "sensor", "host", "robot", "dashboard", "api", "relay")
        )
        health(sup.health())
    return "interrupted"


async def run_up_until_signal(plan: UpPlan, say: Callable[[str], None]) -> str | None:
    """:func:`run_up`, stopped cleanly by SIGINT (Ctrl-C) or SIGTERM (``docker stop``).

    The handlers are installed explicitly: a process started in the background by a
    non-interactive shell inherits SIGINT *ignored*, and Python then never raises
    KeyboardInterrupt. Only the first signal counts: a second one (an impatient Ctrl-C, or
    ``timeout`` forwarding its own SIGTERM) must not cancel the shutdown itself, which
    would leave children running.

    Returns:
        Why the station stopped, or ``None`` when a signal stopped it.
    """
    loop = asyncio.get_running_loop()
    task = asyncio.ensure_future(run_up(plan, say))
    signals = (signal.SIGINT, signal.SIGTERM)
    stopping = False

    def stop() -> None:
        nonlocal stopping
        if stopping:
            say("already stopping the station's processes")
            return
        stopping = True
        task.cancel()

    for sig in signals:
        loop.add_signal_handler(sig, stop)
    try:
        return await task
    except asyncio.CancelledError:
        if task.cancelled():
            return None  # a signal: run_up has stopped every child on its way out
        raise
    finally:
        for sig in signals:
            loop.remove_signal_handler(sig)
