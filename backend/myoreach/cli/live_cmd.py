"""``myoreach relay``, ``myoreach replay`` and ``myoreach bench relay``: the live station."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, NoReturn

import typer
from rich.console import Console
from rich.markup import escape
from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

from myoreach.cli.bench import bench_app
from myoreach_models.model_choice import STATION_ARCH

if TYPE_CHECKING:
    from myoreach.live.settings import LiveSettings as LiveSettingsT

_err = Console(stderr=True)
MODES = ("open-loop", "closed-loop")


def _fail(message: str, code: int = 1) -> NoReturn:
    _err.print(f"[red]error:[/red] {message}")
    raise typer.Exit(code=code)


def _first(exc: BaseException, kind: type[BaseException]) -> BaseException | None:
    """``exc`` itself or the first ``kind`` inside an exception group, else ``None``."""
    if isinstance(exc, kind):
        return exc
    if isinstance(exc, BaseExceptionGroup):
        for sub in exc.exceptions:
            found = _first(sub, kind)
            if found is not None:
                return found
    return None


def relay(
    host: Annotated[str | None, typer.Option(help="Bind address (default 127.0.0.1).")] = None,
    port: Annotated[int | None, typer.Option(help="TCP port (0 = any free port).")] = None,
) -> None:
    """Run the station's relay until Ctrl-C (token from MYOREACH_STATION_TOKEN)."""
    from myoreach.live.relay import Relay, RelayConfigError
    from myoreach.live.settings import LiveSettings

    update: dict[str, object] = {}
    if host is not None:
        update["relay_host"] = host
    if port is not None:
        update["relay_port"] = port
    settings = LiveSettings().model_copy(update=update)
    try:
        server = Relay(settings)
    except RelayConfigError as exc:
        _fail(str(exc), code=2)

    async def main() -> None:
        from myoreach.live.processes import realtime_priority

        realtime_priority(settings)
        async with server.running():
            typer.echo(f"relay listening on {server.url}", err=False)
            await asyncio.Future()

    try:
        asyncio.run(main())
    except KeyboardInterrupt:
        _err.print("relay stopped")
    except (OSError, BaseExceptionGroup) as exc:
        err = _first(exc, OSError)
        if err is None:
            raise
        _fail(f"cannot listen on {settings.relay_host}:{settings.relay_port}: {err}")


def replay(
    file: Annotated[Path, typer.Argument(help="Recording (.npz, myoreach.recording format).")],
    lsl: Annotated[bool, typer.Option("--lsl", help="Publish as an LSL outlet.")] = False,
    name: Annotated[str, typer.Option(help="LSL stream name.")] = "MyoReach-EMG",
    realtime: Annotated[bool, typer.Option(help="Pace to the recording's rate.")] = True,
    wait_consumer: Annotated[
        float, typer.Option(help="Wait this long for an inlet before sending [s].")
    ] = 10.0,
    chunk: Annotated[int, typer.Option(min=1, help="Samples per push.")] = 50,
) -> None:
    """Replay a recording as a live EMG stream (LSL outlet with --lsl, else to the relay)."""
    from myoreach.live.emg_source import ChunkError
    from myoreach.live.replay_source import ReplaySource
    from myoreach.live.settings import LiveSettings
    from myoreach.recording import RecordingError

    settings = LiveSettings()
    try:
        source = ReplaySource(file)
    except (OSError, RecordingError, ChunkError, ValueError) as exc:
        _fail(f"{file}: {exc}", code=2)
    if lsl:
        _replay_lsl(source, settings, name, realtime, wait_consumer, chunk)
    else:
        _replay_relay(source, settings, realtime, chunk)


def _progress() -> Progress:
    return Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TextColumn("{task.completed}/{task.total} samples"),
        TimeRemainingColumn(),
        console=_err,
    )


def _replay_lsl(
    source: object, settings: object, name: str, realtime: bool, wait: float, chunk: int
) -> None:
    from myoreach.live.lsl import LslOutlet, publish_recording, use_local_lsl
    from myoreach.live.replay_source import ReplaySource
    from myoreach.live.settings import LiveSettings

    assert isinstance(source, ReplaySource) and isinstance(settings, LiveSettings)
    cfg = Path(settings.lsl_config) if settings.lsl_config else settings.data_dir / "lsl_api.cfg"
    use_local_lsl(cfg)
    outlet = LslOutlet(name=name, fs=source.fs, n_channels=source.n_channels)
    typer.echo(f"LSL outlet {name!r} open ({source.n_channels} ch, {source.fs:g} Hz)")
    if wait > 0 and not outlet.wait_for_consumers(wait):
        _err.print(f"[yellow]no inlet connected within {wait} s; sending anyway[/yellow]")
    try:
        with _progress() as prog:
            task = prog.add_task("LSL replay", total=source.n_samples)
            n = publish_recording(
                outlet,
                source.recording,
                chunk_size=chunk,
                realtime=realtime,
                on_chunk=lambda k: prog.advance(task, k),
            )
    except KeyboardInterrupt:
        _err.print("replay interrupted")
        raise typer.Exit(code=130) from None
    # give inlets time to take the tail before the outlet disappears
    import time

    time.sleep(0.5)
    outlet.close()
    typer.echo(f"sent {n} samples")


def _replay_relay(source: object, settings: object, realtime: bool, chunk: int) -> None:
    from myoreach.live.peer import Peer, PeerAuthError
    from myoreach.live.replay_source import ReplaySource
    from myoreach.live.sensor import stream_source
    from myoreach.live.settings import LiveSettings

    assert isinstance(source, ReplaySource) and isinstance(settings, LiveSettings)
    token = settings.station_token.get_secret_value()
    if not token:
        _fail("no station token: set MYOREACH_STATION_TOKEN", code=2)
    peer = Peer(settings.relay_url, "sensor", token, name="replay")

    async def main() -> int:
        async with asyncio.TaskGroup() as tg:
            link = tg.create_task(peer.run())
            await peer.wait_connected(5.0)
            n = await stream_source(source, peer, chunk_samples=chunk, realtime=realtime)
            await peer.drain()
            link.cancel()
        return n

    try:
        n = asyncio.run(main())
    except* PeerAuthError as eg:
        _fail(str(eg.exceptions[0]), code=2)
    except* TimeoutError:
        _fail(f"relay at {settings.relay_url} not reachable")
    typer.echo(f"sent {n} samples")


def bench_relay_cmd(
    n: Annotated[int, typer.Option(min=10, help="Frames per run.")] = 2000,
    rate: Annotated[float, typer.Option(min=1.0, help="Frames per second.")] = 500.0,
    samples: Annotated[int, typer.Option(min=1, help="Samples per 11-channel chunk.")] = 50,
) -> None:
    """One-hop latency of the relay on loopback vs. a bare WebSocket forwarder."""
    from myoreach.live.relay_bench import bench_relay

    results = bench_relay(n=n, rate=rate, samples=samples)
    base = results[0]
    for r in results:
        typer.echo(
            f"{r.name:28s} received {r.received}/{r.sent}  p50 {r.p50_ms:.3f} ms"
            f"  p99 {r.p99_ms:.3f} ms  max {r.max_ms:.3f} ms"
            f"  (p99 x{r.p99_ms / base.p99_ms:.2f} vs baseline)"
        )
    relay_p99 = results[-1].p99_ms
    verdict = "meets" if relay_p99 <= 2.0 else "misses"
    typer.echo(f"relay one-hop p99 {relay_p99:.3f} ms {verdict} the 2 ms target")


def _settings_or_exit() -> LiveSettingsT:
    from pydantic import ValidationError

    from myoreach.live.settings import LiveSettings

    try:
        settings = LiveSettings()
    except ValidationError as exc:
        _fail(f"invalid settings: {exc}", code=2)
    if not settings.station_token.get_secret_value():
        _fail("no station token: set MYOREACH_STATION_TOKEN", code=2)
    return settings


def robot(
    mode: Annotated[str, typer.Option(help="open-loop or closed-loop.")] = "open-loop",
) -> None:
    """Run the robot process (MuJoCo UR5 station) on the relay."""
    from myoreach.live.processes import robot_main, run_until_signal

    if mode not in MODES:
        _fail(f"--mode must be one of {', '.join(MODES)}, got {mode!r}", code=2)
    run_until_signal(robot_main(_settings_or_exit(), mode))


def host(
    patient_id: Annotated[
        int | None,
        typer.Option(
            help="Patient whose models to preload; each session's patient comes with its "
            "session_start."
        ),
    ] = None,
) -> None:
    """Run the host intent service: each session is classified with its patient's models."""
    from myoreach.live.processes import host_main, run_until_signal
    from myoreach_models.registry import RegistryError
    from myoreach_models.stream_spec import StreamMismatchError

    try:
        run_until_signal(host_main(_settings_or_exit(), patient_id))
    except (RegistryError, StreamMismatchError) as exc:
        _fail(f"patient {patient_id}: {exc}" if patient_id is not None else str(exc))


def recorder() -> None:
    """Run the station recorder: it runs and records every session the API or the dashboard
    starts (one at a time)."""
    from myoreach.live.processes import recorder_main, run_until_signal

    run_until_signal(recorder_main(_settings_or_exit()))


def virtual_patient(
    path: Annotated[str, typer.Option(help="Task path the patient follows.")] = "circle",
    duration: Annotated[
        float | None, typer.Option(min=0.0, help="Seconds of EMG, then stop (default: endless).")
    ] = None,
    wait_for_trial: Annotated[bool, typer.Option(help="Start at the trial_start event.")] = False,
) -> None:
    """Stream the virtual patient's sEMG (reacting to the robot state) to the relay."""
    from myoreach.live.processes import run_until_signal, virtual_sensor_main
    from myoreach.tasks import PATH_NAMES

    if path not in PATH_NAMES:
        _fail(f"--path must be one of {', '.join(PATH_NAMES)}, got {path!r}", code=2)
    run_until_signal(virtual_sensor_main(_settings_or_exit(), path, duration, wait_for_trial))


def session(
    virtual_patient: Annotated[
        bool, typer.Option("--virtual-patient", help="Drive the session with the virtual patient.")
    ] = False,
    mode: Annotated[str, typer.Option(help="open-loop or closed-loop.")] = "open-loop",
    path: Annotated[str, typer.Option(help="circle, co-ptp, sine1 or sine2.")] = "circle",
    duration: Annotated[float, typer.Option(help="Trial duration [s].")] = 20.0,
    db: Annotated[str | None, typer.Option("--db", help="SQLAlchemy URL of the database.")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """Run one complete session through the real processes and sockets; print its report."""
    import json

    from myoreach.live.session_runner import SessionError, SessionRequest, run_session
    from myoreach.settings import Settings
    from myoreach.tasks import PATH_NAMES

    if not virtual_patient:
        _fail("only --virtual-patient sessions can run unattended", code=2)
    if mode not in MODES:
        _fail(f"--mode must be one of {', '.join(MODES)}, got {mode!r}", code=2)
    if path not in PATH_NAMES:
        _fail(f"--path must be one of {', '.join(PATH_NAMES)}, got {path!r}", code=2)
    if not 0.5 <= duration <= 3600:
        _fail(f"--duration must be in [0.5, 3600] s, got {duration}", code=2)
    base = Settings()
    url = db or base.database_url
    req = SessionRequest(mode=mode, path=path, duration=duration, database_url=url,
                         data_dir=base.ensure_data_dir())  # fmt: skip
    try:
        report = asyncio.run(run_session(req, lambda m: _err.print(f"[dim]{m}[/dim]")))
    except SessionError as exc:
        _fail(str(exc))
    except KeyboardInterrupt:
        _fail("session interrupted (processes stopped, session marked interrupted)", code=130)
    except Exception as exc:  # database URL problems and the like: a message, no traceback
        from sqlalchemy.exc import ArgumentError, SQLAlchemyError

        if isinstance(exc, SQLAlchemyError | ArgumentError | OSError):
            _fail(f"{type(exc).__name__}: {exc}")
        raise
    if as_json:
        typer.echo(json.dumps(report))
    else:
        for key, value in report.items():
            typer.echo(f"{key}: {value}")


def up(
    mode: Annotated[str, typer.Option(help="Robot mode: open-loop or closed-loop.")] = "open-loop",
    path: Annotated[str, typer.Option(help="Path the virtual patient follows.")] = "circle",
    api_port: Annotated[int, typer.Option(help="REST API port.")] = 8000,
    dashboard_port: Annotated[int, typer.Option(help="Clinician dashboard port.")] = 8090,
    emg: Annotated[
        str,
        typer.Option(
            help="EMG source: virtual (the virtual patient) or lsl:NAME (an amplifier's LSL "
            "stream on this machine, checked before anything starts)."
        ),
    ] = "virtual",
    emg_unit: Annotated[
        str | None,
        typer.Option(help="Unit of the LSL stream's samples when it declares none: V, mV or uV."),
    ] = None,
) -> None:
    """Start relay, robot, host, sensor (virtual patient or LSL amplifier), recorder, API and
    dashboard; Ctrl-C stops all."""
    from myoreach.live.station_up import EmgInput, UpError, UpPlan, run_up_until_signal
    from myoreach.live.supervisor import ChildStartError
    from myoreach.tasks import PATH_NAMES

    if mode not in MODES:
        _fail(f"--mode must be one of {', '.join(MODES)}, got {mode!r}", code=2)
    if path not in PATH_NAMES:
        _fail(f"--path must be one of {', '.join(PATH_NAMES)}, got {path!r}", code=2)
    try:
        emg_input = EmgInput.parse(emg, emg_unit)
    except ValueError as exc:
        _fail(str(exc), code=2)
    from myoreach.live.settings import LiveSettings

    plan = UpPlan(LiveSettings(), mode, path, api_port, dashboard_port, emg=emg_input)
    try:
        # whole lines (no wrapping at the terminal's width): they are read by people and logs
        reason = asyncio.run(run_up_until_signal(plan, lambda m: _err.print(m, soft_wrap=True)))
    except KeyboardInterrupt:
        reason = None
    except (UpError, ChildStartError) as exc:
        _fail(str(exc))
    if reason is None:
        _err.print("station stopped")
        return
    _fail(f"station stopped: {reason}")


def _check_unit(option: str, unit: str | None) -> None:
    """Exit 2 with the reason unless ``unit`` (given with ``option``) is one the station
    converts to volts, or not given."""
    from myoreach.live.lsl import LslUnitError, volts_per_unit

    if unit is None:
        return
    try:
        volts_per_unit(unit)
    except LslUnitError as exc:
        _fail(f"{option}: {exc}", code=2)


def lsl_sensor(
    stream: Annotated[str, typer.Option(help="LSL stream name of the amplifier.")],
    unit: Annotated[
        str | None,
        typer.Option(help="Unit of the samples, for a stream that declares none: V, mV or uV."),
    ] = None,
    resolve_timeout: Annotated[
        float, typer.Option(min=0.1, help="How long to look for the stream [s].")
    ] = 10.0,
) -> None:
    """Stream an amplifier's LSL EMG (11 channels, 2000 Hz, V/mV/uV) to the relay, in volts;
    exits non-zero when the stream is missing, unfit or lost."""
    from myoreach.live.emg_source import ChunkError
    from myoreach.live.lsl import LslError
    from myoreach.live.processes import LSL_SENSOR_EXIT, lsl_sensor_main, run_until_signal

    if not stream.strip():
        _fail("--stream must name the LSL stream", code=2)
    _check_unit("--unit", unit)
    settings = _settings_or_exit()
    try:
        run_until_signal(lsl_sensor_main(settings, stream, unit, resolve_timeout))
    except (LslError, ChunkError) as exc:
        _fail(escape(str(exc)), code=LSL_SENSOR_EXIT)


def lsl_streams(
    wait: Annotated[
        float, typer.Option(min=0.1, max=60.0, help="How long to listen for streams [s].")
    ] = 2.0,
    emg_unit: Annotated[
        str | None,
        typer.Option(help="The unit you would state with up --emg-unit (streams declaring none)."),
    ] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON array.")] = False,
) -> None:
    """List the LSL streams on this machine and whether the station can use each (if not,
    why: the same check as up --emg lsl:NAME)."""
    import json

    from rich.table import Table

    from myoreach.live.lsl import find_streams, station_lsl_config, use_local_lsl
    from myoreach.live.settings import LiveSettings

    _check_unit("--emg-unit", emg_unit)
    settings = LiveSettings()
    settings.ensure_data_dir()
    config = use_local_lsl(station_lsl_config(settings))
    checks = find_streams(wait, unit=emg_unit)
    if as_json:
        typer.echo(json.dumps([c.as_dict() for c in checks]))
        return
    if not checks:
        typer.echo(f"no LSL stream found on this machine in {wait:g} s (LSL configuration "
                   f"{config})")  # fmt: skip
        return
    table = Table("name", "type", "ch", "rate [Hz]", "format", "unit", "source id", "usable")
    for c in checks:
        unit = f"{c.unit} (stated)" if c.unit_stated else c.unit or "-"
        verdict = "[green]yes[/green]" if c.usable else f"[red]no[/red]: {escape(c.reason)}"
        table.add_row(escape(c.name), escape(c.type), str(c.n_channels), f"{c.fs:g}",
                      c.channel_format, escape(unit), escape(c.source_id), verdict)  # fmt: skip
    Console(soft_wrap=False).print(table)


def bench_host_cmd(
    seconds: Annotated[float, typer.Option(min=1.0, help="Seconds of EMG per stream.")] = 10.0,
    streams: Annotated[int, typer.Option(min=1, help="Concurrent streams.")] = 20,
    arch: Annotated[
        str, typer.Option(help="Classifier architecture (default: the station's).")
    ] = STATION_ARCH,
) -> None:
    """Host pipeline: per-stage latency and concurrent 11-channel 2 kHz streams per process."""
    import numpy as np

    from myoreach.live.host_bench import run_streams
    from myoreach.signal import preprocess, sliding_windows
    from myoreach_models.factory import make_classifier

    rng = np.random.default_rng(0)
    n = round(seconds * 2000)
    emg = (rng.normal(0, 1e-4, (n, 11)) * (1 + np.sin(np.arange(n) / 700)[:, None])).astype(
        np.float32
    )
    labels = (np.arange(n) // 1000) % 9
    w = sliding_windows(preprocess(emg).filtered, 450, 450).astype(np.float32)
    clf = make_classifier(arch)
    clf.fit(w, labels[449::450][: w.shape[0]])
    with _progress() as prog:
        one_task = prog.add_task("1 stream", total=n // 50)
        one = run_streams(clf, emg, 1, on_chunk=lambda: prog.advance(one_task))
        many_task = prog.add_task(f"{streams} streams", total=n // 50)
        many = run_streams(clf, emg, streams, on_chunk=lambda: prog.advance(many_task))
    for r in (one, many):
        typer.echo(
            f"{r.streams:3d} stream(s) x {r.seconds:g} s: wall {r.wall_s:.2f} s, CPU "
            f"{r.cpu_s:.2f} s, real-time factor {r.realtime_factor:.1f}"
        )
    typer.echo("per-stage latency (p50 / p99) [ms], 1 stream:")
    for k, (p50, p99) in one.stage_ms.items():
        typer.echo(f"  {k:28s} {p50:7.3f} / {p99:7.3f}")
    cpu_rtf = many.streams * many.seconds / many.cpu_s
    verdict = "meets" if many.realtime_factor >= 1.0 else "misses"
    typer.echo(
        f"{streams} concurrent streams: {verdict} real time (factor {many.realtime_factor:.1f},"
        f" CPU-time factor {cpu_rtf:.1f}); one process keeps up with about"
        f" {int(many.realtime_factor * streams)} streams on this machine (target >= 20)"
    )


def bench_soak_cmd(
    minutes: Annotated[
        float, typer.Option(min=0.1, max=600.0, help="Session length [min].")
    ] = 10.0,
    load: Annotated[
        int | None, typer.Option(min=0, help="Busy-loop processes (default: 5 per core).")
    ] = None,
    mode: Annotated[str, typer.Option(help="open-loop or closed-loop.")] = "closed-loop",
    path: Annotated[str, typer.Option(help="circle, co-ptp, sine1 or sine2.")] = "circle",
    as_json: Annotated[bool, typer.Option("--json", help="Print one JSON object.")] = False,
) -> None:
    """One long session through the real processes on a machine kept busy: link losses,
    latency p50/p99, EMG sent vs stored, memory growth, CPU use and priority of each process."""
    import json
    import os

    from myoreach.live.soak import run_soak
    from myoreach.settings import Settings
    from myoreach.tasks import PATH_NAMES

    if mode not in MODES:
        _fail(f"--mode must be one of {', '.join(MODES)}, got {mode!r}", code=2)
    if path not in PATH_NAMES:
        _fail(f"--path must be one of {', '.join(PATH_NAMES)}, got {path!r}", code=2)
    n = 5 * (os.cpu_count() or 1) if load is None else load
    base = Settings()

    def say(m: str) -> None:
        _err.print(f"[dim]{m}[/dim]")

    say(f"soak: {minutes:g} min of {mode} {path}, {n} busy-loop processes on "
        f"{os.cpu_count()} cores")  # fmt: skip
    r = asyncio.run(run_soak(minutes, n, mode, path, base.ensure_data_dir(),
                             base.database_url, say))  # fmt: skip
    if as_json:
        typer.echo(json.dumps(r))
        return
    lat = r["latency_ms"]
    typer.echo(f"session {r['session_id']}: {r['status']} (pass {r['pass_status']}), "
               f"{r['minutes']:g} min under {r['load_processes']} busy processes")
    typer.echo(f"peer link losses: {r['peer_link_losses']}  relay peer timeouts: "
               f"{r['relay_peers_timed_out']}  journal frames lost: {r['journal_lost']}")
    typer.echo(f"latency sensor -> robot: p50 {lat['p50']:.1f} ms, p99 {lat['p99']:.1f} ms "
               "(intent deadline 200 ms)")
    typer.echo(f"EMG samples: sent {r['emg_samples_sent']}, stored {r['emg_samples_stored']} "
               f"= source samples {r['emg_first_index']}..{r['emg_next_index']} (spanning "
               f"{r['emg_samples_spanned']}), gaps {r['data_gaps']}, host gaps "
               f"{r['host_gaps']}; sent after the session ended: "
               f"{(r['emg_samples_sent'] or 0) - (r['emg_next_index'] or 0)}")
    typer.echo(f"intents: sent {r['intents_sent']}, applied {r['intents_applied']}")
    for role, m in sorted(r["memory"].items()):
        typer.echo(f"{role:9s} memory {m['start_mib']:7.1f} -> {m['end_mib']:7.1f} MiB "
                   f"({m['growth_mib']:+.1f}), CPU {r['cpu_percent'].get(role, float('nan')):5.1f} "
                   f"% of a core, nice {r['nice'].get(role, '?')}")  # fmt: skip
    typer.echo(f"(the relay, robot, host and sensor ask for nice {r['realtime_nice']}: "
               "see myoreach.live.priority)")


def station_credentials(
    process: Annotated[
        str | None, typer.Option("--process", help="Only this process's credential")
    ] = None,
) -> None:
    """Print each station process's relay credential, derived from the station secret
    (MYOREACH_STATION_TOKEN), as ``.env`` lines for docker-compose (``myoreach up`` hands
    them out by itself). The secret itself belongs to the relay only."""
    from myoreach.live.credentials import PROCESS_ROLES, CredentialError, role_credential
    from myoreach.live.settings import LiveSettings

    secret = LiveSettings().station_token.get_secret_value()
    names = list(PROCESS_ROLES) if process is None else [process]
    if process is not None and process not in PROCESS_ROLES:
        _fail(f"--process must be one of {', '.join(PROCESS_ROLES)}, got {process!r}", code=2)
    try:
        lines = [(n, role_credential(secret, PROCESS_ROLES[n])) for n in names]
    except CredentialError as exc:
        _fail(str(exc), code=2)
    for name, credential in lines:
        typer.echo(credential if process else f"MYOREACH_{name.upper()}_CREDENTIAL={credential}")


def add_live_commands(app: typer.Typer) -> None:
    """Add the live station's commands (not the benchmarks) to ``app``."""
    app.command("relay")(relay)
    app.command("replay")(replay)
    app.command("session")(session)
    app.command("up")(up)
    app.command("station-credentials")(station_credentials)
    app.command("robot-process")(robot)
    app.command("host-process")(host)
    app.command("recorder-process")(recorder)
    app.command("virtual-patient")(virtual_patient)
    app.command("lsl-sensor")(lsl_sensor)
    app.command("lsl-streams")(lsl_streams)


def register(app: typer.Typer) -> None:
    """Add this module's commands to ``app`` and its benchmarks to ``myoreach bench``."""
    add_live_commands(app)
    bench_app.command("relay")(bench_relay_cmd)
    bench_app.command("host")(bench_host_cmd)
    bench_app.command("soak")(bench_soak_cmd)
    from myoreach.live.patient_models_bench import bench_host_switch_cmd

    bench_app.command("host-switch")(bench_host_switch_cmd)
