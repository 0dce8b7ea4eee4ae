"""A real amplifier in the station: ``myoreach up --emg lsl:NAME`` and ``myoreach lsl-streams``.

The amplifier is an independent pylsl outlet written here (not ``myoreach replay``), run as
its own process on the station's machine-local LSL configuration: 11 channels of float32
EMG-like noise at 2000 Hz in microvolts, declared as such, paced by ``pylsl.local_clock``.
Everything else is the station's real processes, sockets and SQLite file.

liblsl reads its configuration once per process: every process here (the test runner's
in-process outlets included) uses the same machine-local configuration content, so they
all see each other's streams.
"""

from __future__ import annotations

import itertools
import json
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import numpy as np
import psutil
import pytest
from sqlalchemy import select

from myoreach.live.emg_source import ChunkError
from myoreach.live.lsl import (
    LslUnitError,
    check_stream,
    inspect_stream,
    use_local_lsl,
    volts_per_unit,
    write_local_lsl_config,
)
from myoreach.live.session_runner import free_port
from myoreach.live.station_health import read_health
from myoreach.storage import (
    EmgChunk,
    SessionEvent,
    TrainingSession,
    Trial,
    decode_chunk,
    make_engine,
    make_session_factory,
)

from .up_output import log_in, read_lines, until, wait_line

MYOREACH = str(Path(sys.executable).parent / "myoreach")
PASSWORD = "a-long-password"
TOKEN = "up-lsl-test-token"
#: Cheap password hashing on a loaded 2-core CI machine.
ENV = {
    "MYOREACH_ARGON2_TIME_COST": "1",
    "MYOREACH_ARGON2_MEMORY_KIB": "1024",
    "MYOREACH_ARGON2_PARALLELISM": "1",
}
#: Per-channel standard deviation of the outlet's noise [µV]: channel k at 5 + 3 k µV.
NOISE_UV = 5.0 + 3.0 * np.arange(11)

#: The amplifier: ``python -c OUTLET NAME N_CHANNELS FS UNIT`` (UNIT "" = none declared).
OUTLET = r"""
import sys, time
import numpy as np
import pylsl

name, n_ch, fs, unit = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
info = pylsl.StreamInfo(name, "EMG", n_ch, fs, pylsl.cf_float32, name + "-amp")
channels = info.desc().append_child("channels")
for k in range(n_ch):
    ch = channels.append_child("channel")
    ch.append_child_value("label", f"EMG{k + 1}")
    ch.append_child_value("type", "EMG")
    if unit:
        ch.append_child_value("unit", unit)
outlet = pylsl.StreamOutlet(info, chunk_size=20, max_buffered=60)
rng = np.random.default_rng(7)
sd = (5.0 + 3.0 * np.arange(n_ch)).astype(np.float32)  # microvolts
block = 20  # 10 ms at 2 kHz
print("outlet open", flush=True)
t0 = pylsl.local_clock()
sent = 0
while True:
    delay = t0 + (sent + block) / fs - pylsl.local_clock()
    if delay > 0:
        time.sleep(delay)
    outlet.push_chunk(rng.standard_normal((block, n_ch)).astype(np.float32) * sd)
    sent += block
"""


def _outlet(cfg: Path, name: str, n_ch: int = 11, fs: float = 2000.0,
            unit: str = "microvolts") -> subprocess.Popen[str]:  # fmt: skip
    """Start the amplifier's outlet process; return once its outlet is open."""
    proc = subprocess.Popen(
        [sys.executable, "-c", OUTLET, name, str(n_ch), str(fs), unit],
        env={**os.environ, "LSLAPICFG": str(cfg)},
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    assert proc.stdout is not None
    line = proc.stdout.readline()  # blocks until the outlet is open (or the process died)
    assert line.strip() == "outlet open", proc.communicate(timeout=10)
    return proc


def _stop(proc: subprocess.Popen[Any]) -> None:
    if proc.poll() is None:
        proc.kill()
    proc.wait(10)


def _station_env(tmp_path: Path) -> dict[str, str]:
    return {
        **os.environ, **ENV,
        "MYOREACH_DATA_DIR": str(tmp_path),
        "MYOREACH_DATABASE_URL": f"sqlite:///{tmp_path / 'myoreach.db'}",
        "MYOREACH_RELAY_PORT": str(free_port()),
        "MYOREACH_PATIENT_SCREEN_PORT": str(free_port()),
        "MYOREACH_STATION_TOKEN": TOKEN,
    }  # fmt: skip


def _clinician(api_port: int, data: Path, env: dict[str, str]) -> tuple[httpx.Client, int]:
    """A clinician on the virtual patient's care team, logged in; and that patient's id."""
    made = subprocess.run(
        [MYOREACH, "user", "create", "--username", "dr.lsl", "--role", "clinician",
         "--password-stdin"],
        input=PASSWORD + "\n", text=True, capture_output=True, env=env, timeout=60,
    )  # fmt: skip
    assert made.returncode == 0, made.stderr
    with httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=30) as admin:
        log_in(admin, "admin", (data / "initial_admin_password").read_text().strip())
        everyone = admin.get("/api/v1/patients").json()["items"]
        (vp,) = [x for x in everyone if x["code"] == "VIRTUAL-1"]
        (me,) = [u for u in admin.get("/api/v1/users").json() if u["username"] == "dr.lsl"]
        r = admin.put(f"/api/v1/patients/{vp['id']}/clinicians/{me['id']}")
        assert r.status_code == 204, r.text
    api = httpx.Client(base_url=f"http://127.0.0.1:{api_port}", timeout=30)
    log_in(api, "dr.lsl", PASSWORD)
    return api, int(vp["id"])


def _processes_of(data_dir: Path) -> list[psutil.Process]:
    """Live processes started for the station of ``data_dir`` (by their environment)."""
    found = []
    for proc in psutil.process_iter():
        try:
            if proc.environ().get("MYOREACH_DATA_DIR") == str(data_dir):
                found.append(proc)
        except (psutil.AccessDenied, psutil.NoSuchProcess, psutil.ZombieProcess):
            continue
    return found


@pytest.fixture
def lsl_here(tmp_path: Path) -> Path:
    """This process's liblsl on the machine-local configuration (see the module docstring)."""
    return use_local_lsl(tmp_path / "lsl_api.cfg")


def _inlet_outlet(name: str, n_ch: int = 11, fs: float = 2000.0,
                  units: list[str] | None = None, fmt: str = "float32") -> Any:  # fmt: skip
    """An outlet in this process (the refusals need no samples, only the description)."""
    import pylsl

    formats = {"float32": pylsl.cf_float32, "int16": pylsl.cf_int16}
    info = pylsl.StreamInfo(name, "EMG", n_ch, fs, formats[fmt], name + "-id")
    if units is not None:
        channels = info.desc().append_child("channels")
        for unit in units:
            channels.append_child("channel").append_child_value("unit", unit)
    return pylsl.StreamOutlet(info)


# ---------------------------------------------------------------- units and the check


@pytest.mark.parametrize(
    ("unit", "scale"),
    [("V", 1.0), ("volts", 1.0), ("Volt", 1.0), ("mV", 1e-3), ("millivolts", 1e-3),
     ("uV", 1e-6), ("\u00b5V", 1e-6), ("\u03bcV", 1e-6), (" microvolts ", 1e-6)],
)  # fmt: skip
def test_volts_per_unit(unit: str, scale: float) -> None:
    assert volts_per_unit(unit) == scale


@pytest.mark.parametrize("unit", ["N", "MV", "nV", "", "mv ", "counts", "uV/m"])
def test_volts_per_unit_refuses(unit: str) -> None:
    with pytest.raises(LslUnitError, match="not one the station converts"):
        volts_per_unit(unit)


@pytest.mark.slow
def test_check_refuses_unfit_streams_with_the_reason(lsl_here: Path) -> None:
    tag = time.monotonic_ns()
    uv = ["uV"] * 11
    outlets = {
        "good": _inlet_outlet(f"good-{tag}", units=["microvolts"] * 11),
        "eight": _inlet_outlet(f"eight-{tag}", n_ch=8, units=["uV"] * 8),
        "slow": _inlet_outlet(f"slow-{tag}", fs=1000.0, units=uv),
        "newton": _inlet_outlet(f"newton-{tag}", units=["N"] * 11),
        "bare": _inlet_outlet(f"bare-{tag}"),
        "mixed": _inlet_outlet(f"mixed-{tag}", units=["uV"] * 10 + ["mV"]),
        "partial": _inlet_outlet(f"partial-{tag}", units=["uV"] * 5 + [""] * 6),
        "ints": _inlet_outlet(f"ints-{tag}", units=uv, fmt="int16"),
    }
    try:

        def check(key: str, unit: str | None = None) -> Any:
            return inspect_stream(f"{key}-{tag}", timeout=20.0, unit=unit)

        good = check("good")
        assert good.usable and good.unit == "microvolts" and good.scale == 1e-6, good
        cases = {
            "eight": f"'eight-{tag}' has 8 channels, expected 11: set the amplifier",
            "slow": "runs at 1000.0 Hz, expected 2000.0 Hz: set the amplifier's sampling rate",
            "newton": f"'newton-{tag}' declares unit 'N', not a voltage",
            "bare": f"'bare-{tag}' declares no channel unit: state the unit",
            "mixed": "channels disagree on the unit ('uV', 'mV')",
            "partial": "declares a unit for 5 of its 11 channels",
            "ints": "is not a floating-point stream (int16): set its channel format to float32",
        }
        for key, reason in cases.items():
            c = check(key)
            assert not c.usable and reason in c.reason, (key, c.reason)
            assert c.problems and len(c.problems) == 1, c.problems  # only what is wrong
        # a stream without a unit takes the operator's; a contradicting one is refused
        stated = check("bare", unit="mV")
        assert stated.usable and stated.unit == "mV" and stated.unit_stated
        assert stated.scale == 1e-3
        assert check("good", unit="uV").usable  # the same unit, said twice
        wrong = check("good", unit="mV")
        assert "declares unit 'microvolts' but --emg-unit 'mV' was given" in wrong.reason
        with pytest.raises(LslUnitError):
            check("bare", unit="furlong")
    finally:
        outlets.clear()


def test_check_stream_needs_the_description(lsl_here: Path) -> None:
    """A resolved stream info carries no description: ``check_stream`` then sees no unit."""
    import pylsl

    info = pylsl.StreamInfo("x", "EMG", 11, 2000.0, pylsl.cf_float32, "x")
    assert "declares no channel unit" in check_stream(info).reason
    assert check_stream(info, unit="V").usable
    assert issubclass(LslUnitError, ChunkError)


# ---------------------------------------------------------------- lsl-streams


@pytest.mark.slow
def test_lsl_streams_json_lists_usable_and_unfit(tmp_path: Path, lsl_here: Path) -> None:
    tag = time.monotonic_ns()
    good = _inlet_outlet(f"amp-{tag}", units=["uV"] * 11)
    eight = _inlet_outlet(f"amp8-{tag}", n_ch=8, units=["uV"] * 8)
    try:
        env = {**os.environ, "MYOREACH_DATA_DIR": str(tmp_path)}  # its lsl_api.cfg: lsl_here
        env.pop("MYOREACH_LSL_CONFIG", None)
        r = subprocess.run([MYOREACH, "lsl-streams", "--json", "--wait", "3"], env=env,
                           capture_output=True, text=True, timeout=120)  # fmt: skip
        assert r.returncode == 0, r.stderr
        streams = {s["name"]: s for s in json.loads(r.stdout)}
        ok = streams[f"amp-{tag}"]
        assert ok["usable"] is True and ok["reason"] == "", ok
        assert (ok["n_channels"], ok["fs"], ok["unit"], ok["channel_format"]) == (
            11, 2000.0, "uV", "float32")  # fmt: skip
        assert ok["source_id"] == f"amp-{tag}-id" and ok["type"] == "EMG"
        bad = streams[f"amp8-{tag}"]
        assert bad["usable"] is False and "8 channels, expected 11" in bad["reason"], bad
        # the table says the same for people
        r = subprocess.run([MYOREACH, "lsl-streams", "--wait", "3"], env={**env,
                           "COLUMNS": "400"}, capture_output=True, text=True,
                           timeout=120)  # fmt: skip
        assert r.returncode == 0, r.stderr
        assert f"amp8-{tag}" in r.stdout and "8 channels, expected 11" in r.stdout, r.stdout
    finally:
        del good, eight


# ---------------------------------------------------------------- up refuses


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--emg", "lsl:"], "needs the stream's NAME"),
        (["--emg", "foo"], "--emg must be virtual or lsl:NAME"),
        (["--emg", "lsl"], "--emg must be virtual or lsl:NAME"),
        (["--emg", "virtual", "--emg-unit", "uV"], "--emg-unit is for an LSL stream"),
        (["--emg", "lsl:Amp", "--emg-unit", "furlong"], "'furlong' is not one the station"),
    ],
)
def test_up_refuses_bad_emg_values(tmp_path: Path, args: list[str], message: str) -> None:
    r = subprocess.run([MYOREACH, "up", *args], env=_station_env(tmp_path),
                       capture_output=True, text=True, timeout=120)  # fmt: skip
    assert r.returncode == 2, r.stderr
    assert message in " ".join(r.stderr.split()), r.stderr
    assert "Traceback" not in r.stderr
    assert not (tmp_path / "logs").exists()  # nothing was started


@pytest.mark.slow
def test_up_refuses_a_missing_stream_before_any_child(tmp_path: Path) -> None:
    name = f"Missing-{time.monotonic_ns()}"
    env = _station_env(tmp_path)
    t0 = time.monotonic()
    r = subprocess.run([MYOREACH, "up", "--emg", f"lsl:{name}"], env=env,
                       capture_output=True, text=True, timeout=180)  # fmt: skip
    elapsed = time.monotonic() - t0
    text = " ".join(r.stderr.split())
    assert r.returncode == 1, r.stderr
    assert f"no LSL stream named '{name}' found" in text, r.stderr
    assert "nothing was started" in text and "Traceback" not in text, r.stderr
    assert elapsed < 90, elapsed  # the 5 s look-up plus start-up, not a station's start
    assert not (tmp_path / "logs" / "station").exists()  # the supervisor never started
    assert _processes_of(tmp_path) == []


@pytest.mark.slow
def test_up_refuses_an_unfit_stream(tmp_path: Path) -> None:
    cfg = write_local_lsl_config(tmp_path / "lsl_api.cfg")
    name = f"Forces-{time.monotonic_ns()}"
    amp = _outlet(cfg, name, unit="N")
    try:
        r = subprocess.run([MYOREACH, "up", "--emg", f"lsl:{name}"], env=_station_env(tmp_path),
                           capture_output=True, text=True, timeout=180)  # fmt: skip
    finally:
        _stop(amp)
    text = " ".join(r.stderr.split())
    assert r.returncode == 1, r.stderr
    assert f"LSL stream '{name}' cannot feed the station" in text, r.stderr
    assert "declares unit 'N', not a voltage" in text, r.stderr
    assert not (tmp_path / "logs" / "station").exists()
    assert _processes_of(tmp_path) == []


# ---------------------------------------------------------------- the station on an amplifier


@pytest.fixture
def amplifier(tmp_path: Path) -> Iterator[tuple[Path, str, list[subprocess.Popen[str]]]]:
    """The amplifier's outlet process (a list: the test restarts it)."""
    cfg = write_local_lsl_config(tmp_path / "lsl_api.cfg")  # the station's own file
    name = f"Amp-{time.monotonic_ns()}"
    procs = [_outlet(cfg, name)]
    yield cfg, name, procs
    for proc in procs:
        _stop(proc)


@pytest.mark.slow
@pytest.mark.timeout(900)
def test_up_runs_a_session_on_an_lsl_amplifier(
    tmp_path: Path, amplifier: tuple[Path, str, list[subprocess.Popen[str]]]
) -> None:
    cfg, name, outlets = amplifier
    env = _station_env(tmp_path)
    api_port, dash_port = free_port(), free_port()
    up = subprocess.Popen(
        [MYOREACH, "up", "--emg", f"lsl:{name}", "--api-port", str(api_port),
         "--dashboard-port", str(dash_port)],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN),
    )  # fmt: skip
    lines: queue.Queue[str] = queue.Queue()
    threading.Thread(target=read_lines, args=(up.stderr, lines), daemon=True).start()
    seen: list[str] = []
    children: list[psutil.Process] = []
    engine = make_engine(env["MYOREACH_DATABASE_URL"])
    factory = make_session_factory(engine)
    try:
        line = wait_line(lines, f"LSL stream '{name}': 11 channels", 120, seen)
        assert "2000 Hz in 'microvolts'" in line and "usable" in line, line
        wait_line(lines, "Ctrl-C stops everything", 400, seen)
        children = psutil.Process(up.pid).children(recursive=True)
        sensor_cmds = [" ".join(c.cmdline()) for c in children if "lsl-sensor" in c.cmdline()]
        assert len(sensor_cmds) == 1 and f"--stream {name}" in sensor_cmds[0], sensor_cmds
        assert not [c for c in children if "virtual-patient" in c.cmdline()]

        api, patient_id = _clinician(api_port, tmp_path, env)
        # a timed pass of 10 s (the noise steers no path to its end)
        body = {"patient_id": patient_id, "mode": "open-loop", "path": "circle",
                "options": {"pass_duration_s": 10}}  # fmt: skip
        r = api.post("/api/v1/sessions", json=body)
        assert r.status_code == 201, r.text
        sid = int(r.json()["id"])
        r = api.post(f"/api/v1/sessions/{sid}/start")
        assert r.status_code == 200, r.text
        ended = until(lambda: (s := api.get(f"/api/v1/sessions/{sid}").json())["status"]
                       not in ("planned", "running") and s, 400, poll=1.0)  # fmt: skip
        assert ended and ended["status"] == "completed", (ended, "\n".join(seen))
        api.close()

        with factory() as db:
            row = db.get(TrainingSession, sid)
            assert row is not None and row.status == "completed"
            (trial,) = db.scalars(select(Trial).where(Trial.session_id == sid)).all()
            events = db.scalars(select(SessionEvent).where(SessionEvent.session_id == sid)
                                .order_by(SessionEvent.t)).all()  # fmt: skip
            chunks = db.scalars(select(EmgChunk).where(EmgChunk.session_id == sid)
                                .order_by(EmgChunk.seq)).all()  # fmt: skip
            blocks = [
                (
                    c.seq,
                    c.t0,
                    c.fs,
                    c.n_samples,
                    c.n_channels,
                    decode_chunk(c.data, c.n_samples, c.n_channels),
                )
                for c in chunks
            ]
        assert trial.status == "completed", trial.status  # a timed pass completes
        assert trial.t_end is not None and trial.t_start is not None
        assert 10.0 <= trial.t_end - trial.t_start < 60.0  # 10 s after the move to the start
        kinds = [e.kind for e in events]
        assert "data_gap" not in kinds, [e.payload for e in events if e.kind == "data_gap"]
        (end,) = [e for e in events if e.kind == "session_end"]

        # EMG: every sample of the session, at the outlet's rate, without a gap
        assert blocks, "no EMG stored"
        assert [b[0] for b in blocks] == list(range(len(blocks)))
        assert {(b[2], b[4]) for b in blocks} == {(2000.0, 11)}
        for a, b in itertools.pairwise(blocks):
            assert abs(b[1] - (a[1] + a[3] / 2000.0)) < 1e-6, (a[:4], b[:4])
        n = sum(b[3] for b in blocks)
        span = blocks[-1][1] + blocks[-1][3] / 2000.0 - blocks[0][1]
        assert n > 0 and n == pytest.approx(span * 2000.0, abs=1.0)
        # the stored span is the session's time: samples came at the outlet's 2 kHz
        assert abs(span - end.t) < 3.0 + 0.03 * end.t, (span, end.t, n)
        # in volts: the outlet's microvolts scaled by 1e-6, channel by channel
        emg = np.concatenate([b[5] for b in blocks])
        print(f"session {end.t:.1f} s: {n} EMG samples in {len(blocks)} chunks spanning"
              f" {span:.1f} s, std {emg.std() * 1e6:.1f} uV")  # fmt: skip
        assert np.abs(emg).max() < 1e-3
        np.testing.assert_allclose(emg.std(axis=0), NOISE_UV * 1e-6, rtol=0.1)

        # which amplifier recorded it, stored with the session
        stats = [e.payload for e in events
                 if e.kind == "peer_stats" and e.payload.get("role") == "sensor"]  # fmt: skip
        assert stats, kinds
        counters = stats[0]["counters"]
        assert counters["source"] == "lsl" and counters["stream"] == name, counters
        assert counters["unit"] == "microvolts" and counters["volts_per_unit"] == 1e-6
        assert counters["source_id"] == f"{name}-amp" and counters["fs"] == 2000.0

        # the amplifier goes away: the sensor says so and exits non-zero, the supervisor
        # restarts it; once the outlet is back the sensor takes it again
        outlets[0].kill()
        outlets[0].wait(10)
        wait_line(lines, "sensor exited (code 3): restarting", 120, seen)
        sensor_log = (tmp_path / "logs" / "station" / "sensor.log").read_text()
        assert f"LSL stream '{name}' lost after" in " ".join(sensor_log.split()), sensor_log
        outlets.append(_outlet(cfg, name))

        def back() -> bool:
            h = read_health(tmp_path).children.get("sensor")
            return h is not None and h.state == "running" and h.restarts >= 1 and h.pid > 0

        assert until(back, 120, poll=0.2), (read_health(tmp_path), "\n".join(seen))
        sensor = psutil.Process(read_health(tmp_path).children["sensor"].pid)
        assert "lsl-sensor" in sensor.cmdline()
        children = psutil.Process(up.pid).children(recursive=True)

        up.send_signal(signal.SIGINT)
        code = up.wait(90)
        assert code == 0, "\n".join(seen)
        _, alive = psutil.wait_procs(children, timeout=15)
        assert not alive, [c.pid for c in alive]
    finally:
        engine.dispose()
        if up.poll() is None:
            up.kill()
            up.wait(10)
        for c in children:
            if c.is_running():
                c.kill()
