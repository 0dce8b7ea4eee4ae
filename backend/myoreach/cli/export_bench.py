"""``myoreach bench export``: throughput and peak memory of the session exports.

Builds a synthetic session of the given length in a temporary SQLite file (2 kHz × 11
channels EMG in 0.1-s chunks, robot state at 60 Hz, intents at 20 Hz, 10 trials), then runs
each export twice, directly (the code the endpoint runs) and through the API over a
loopback socket (server and client in this process): once timed, once under
``tracemalloc`` while a thread samples the process RSS. The baseline is loading the
session's EMG into one array, which is what a non-streaming export would hold at least.
"""

from __future__ import annotations

import tempfile
import threading
import time
import tracemalloc
from collections.abc import Callable, Iterator
from contextlib import ExitStack, contextmanager
from datetime import UTC, datetime, timedelta
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

_console = Console(width=120)


def _seed(url: str, seconds: float, progress: Progress) -> tuple[int, int, int]:
    """Create the session; return (session id, EMG samples, robot samples)."""
    from sqlalchemy import insert

    from myoreach.channels import N_CHANNELS
    from myoreach.storage import (
        CONSENT_SCOPES,
        Consent,
        EmgChunk,
        IntentRow,
        Patient,
        RobotSample,
        TrainingSession,
        Trial,
        TrialMetrics,
        encode_chunk,
        make_engine,
        make_session_factory,
        upgrade_database,
    )

    upgrade_database(url)
    engine = make_engine(url)
    fs, chunk = 2000, 200
    n_emg = int(seconds * fs)
    n_robot = int(seconds * 60)
    rng = np.random.default_rng(0)
    start = datetime(2026, 1, 1, 9, 0, tzinfo=UTC)
    with make_session_factory(engine)() as db:
        p = Patient(code="BENCH")
        db.add(p)
        db.flush()
        # a synthetic patient: consent to every scope, so that the API exports it too
        db.add(Consent(patient_id=p.id, given_on=start.date(), scopes=list(CONSENT_SCOPES),
                       recorded_by="bench", note="synthetic benchmark data"))  # fmt: skip
        s = TrainingSession(
            patient_id=p.id,
            mode="closed-loop",
            path="circle",
            status="completed",
            started_at=start,
            ended_at=start + timedelta(seconds=seconds),
        )
        db.add(s)
        db.flush()
        sid = s.id
        task = progress.add_task("seeding EMG chunks", total=n_emg // chunk)
        rows: list[dict[str, Any]] = []
        for k in range(n_emg // chunk):
            data = rng.normal(0.0, 2e-4, (chunk, N_CHANNELS)).astype(np.float32)
            rows.append(
                {
                    "session_id": sid,
                    "seq": k,
                    "t0": k * chunk / fs,
                    "n_samples": chunk,
                    "n_channels": N_CHANNELS,
                    "fs": float(fs),
                    "data": encode_chunk(data),
                }
            )
            if len(rows) == 500:
                db.execute(insert(EmgChunk), rows)
                rows = []
                progress.advance(task, 500)
        if rows:
            db.execute(insert(EmgChunk), rows)
            progress.advance(task, len(rows))
        t = np.arange(n_robot) / 60.0
        db.execute(
            insert(RobotSample),
            [
                {
                    "session_id": sid,
                    "t": float(ti),
                    "x": float(0.1 * np.cos(ti)),
                    "y": float(-0.525 + 0.1 * np.sin(ti)),
                    "vx": 0.01,
                    "vy": 0.01,
                    "fx": 1.0,
                    "fy": 2.0,
                    "intent": int(ti) % 9,
                    "safety_state": "ok",
                }
                for ti in t
            ],
        )
        ti = np.arange(int(seconds * 20)) / 20.0
        db.execute(
            insert(IntentRow),
            [
                {
                    "session_id": sid,
                    "t": float(x),
                    "intent_class": int(x // 2) % 9,
                    "probabilities": None,
                    "intensity": 0.5,
                    "applied": True,
                }
                for x in ti
            ],
        )
        for i in range(10):
            trial = Trial(
                session_id=sid,
                index=i,
                path="circle",
                status="completed",
                started_at=start + timedelta(seconds=i * seconds / 10),
                ended_at=start + timedelta(seconds=(i + 1) * seconds / 10 - 1),
            )
            trial.metrics = TrialMetrics(
                smoothness=0.5,
                range_deviation=0.9,
                normalized_path_length=1.1,
                sparc=-2.0,
                n_speed_peaks=3,
                movement_time=50.0,
                mean_speed=0.05,
                max_speed=0.1,
                classifier_accuracy=0.9,
            )
            db.add(trial)
        db.commit()
    engine.dispose()
    return sid, (n_emg // chunk) * chunk, n_robot


class _RssPeak:
    """Samples the process RSS every 5 ms in a thread; ``peak`` is the largest seen [bytes]."""

    def __init__(self) -> None:
        import psutil

        self._proc = psutil.Process()
        self.base = self._proc.memory_info().rss
        self.peak = self.base
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        while not self._stop.wait(0.005):
            self.peak = max(self.peak, self._proc.memory_info().rss)

    def __enter__(self) -> _RssPeak:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()
        self.peak = max(self.peak, self._proc.memory_info().rss)


def _measure(run: Callable[[], int]) -> tuple[float, int, int, int]:
    """(wall time [s], output bytes, tracemalloc peak [bytes], RSS growth [bytes])."""
    t0 = time.perf_counter()
    out = run()
    wall = time.perf_counter() - t0
    with _RssPeak() as rss:
        tracemalloc.start()
        run()
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
    return wall, out, peak, rss.peak - rss.base


@contextmanager
def _serve(url: str, data_dir: Path) -> Iterator[tuple[str, str]]:
    """Run the API on a free loopback port in a thread; yield (base URL, export token)."""
    import secrets
    import socket

    import uvicorn

    from myoreach.api import ApiSettings, create_app
    from myoreach.api.security import create_access_token
    from myoreach.services.passwords import Passwords
    from myoreach.storage import User, make_engine, make_session_factory

    settings = ApiSettings(
        data_dir=data_dir, database_url=url, jwt_secret=secrets.token_urlsafe(32)
    )
    app = create_app(settings)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    while not server.started:
        if not thread.is_alive():
            raise RuntimeError("API server did not start")
        time.sleep(0.02)
    engine = make_engine(url)
    with make_session_factory(engine)() as db:
        # an admin sees every patient (a clinician only its care teams'; BENCH is on none)
        user = User(username="bench", password_hash=Passwords(1, 1024, 1).hash("x"), role="admin")
        db.add(user)
        db.commit()
        user_id = user.id
    engine.dispose()
    token = create_access_token(user_id, ["read", "export"], app.state.jwt_secret, 3600, version=0)
    try:
        yield f"http://127.0.0.1:{port}", token
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def bench_export(
    minutes: Annotated[float, typer.Option(help="Session length [min]", min=0.1)] = 10.0,
    http: Annotated[
        bool, typer.Option(help="Also export through the API over a loopback socket")
    ] = True,
) -> None:
    """Export throughput (samples/s) and peak memory of CSV, JSON and EDF+ for one session."""
    from myoreach.services.export import edf_temp_file, iter_session_csv, iter_session_json
    from myoreach.services.export.edf_export import write_session_edf
    from myoreach.storage import (
        TrainingSession,
        iter_emg_chunks,
        make_engine,
        make_session_factory,
    )

    with tempfile.TemporaryDirectory() as tmp:
        url = f"sqlite:///{Path(tmp) / 'bench.db'}"
        with Progress(console=_console, transient=True) as progress:
            sid, n_emg, n_robot = _seed(url, minutes * 60.0, progress)
        engine = make_engine(url)
        factory = make_session_factory(engine)
        emg_bytes = n_emg * 11 * 4

        def text(gen: Callable[[Any], Iterator[str]]) -> Callable[[], int]:
            def run() -> int:
                with factory() as db:
                    return sum(len(piece) for piece in gen(db))

            return run

        def edf() -> int:
            path = edf_temp_file(Path(tmp))
            with factory() as db:
                write_session_edf(db, db.get(TrainingSession, sid), path)  # type: ignore[arg-type]
            size = path.stat().st_size
            path.unlink()
            return size

        def over_http(base: str, token: str, fmt: str) -> Callable[[], int]:
            import httpx

            def run() -> int:
                n = 0
                with httpx.stream(
                    "GET",
                    f"{base}/api/v1/sessions/{sid}/export",
                    params={"format": fmt},
                    timeout=600.0,
                    headers={"Authorization": f"Bearer {token}"},
                ) as r:
                    r.raise_for_status()
                    for piece in r.iter_bytes():
                        n += len(piece)
                return n

            return run

        def load_all() -> int:
            with factory() as db:
                arr = np.concatenate([b.data for b in iter_emg_chunks(db, session_id=sid)])
            return int(arr.nbytes)

        cases: list[tuple[str, Callable[[], int], int, str]] = [
            ("csv", text(lambda db: iter_session_csv(db, sid)), n_robot, "robot"),
            (
                "json",
                text(lambda db: iter_session_json(db, db.get(TrainingSession, sid))),
                n_robot,
                "robot",
            ),
            ("edf", edf, n_emg, "EMG"),
            # last: once the process RSS has grown it rarely shrinks back
            ("baseline: load all EMG", load_all, n_emg, "EMG"),
        ]
        table = Table(
            title=f"export of a {minutes:g}-min session "
            f"({n_emg} EMG samples × 11 ch = {emg_bytes / 1e6:.1f} MB float32, "
            f"{n_robot} robot samples)"
        )
        for col in (
            "format",
            "wall [s]",
            "samples/s",
            "output [MB]",
            "py peak [MB]",
            "RSS growth [MB]",
        ):
            table.add_column(col, justify="right")
        with ExitStack() as stack:
            if http:
                base, token = stack.enter_context(_serve(url, Path(tmp)))
                cases[-1:-1] = [
                    (f"http {fmt}", over_http(base, token, fmt), n, kind)
                    for fmt, n, kind in (
                        ("csv", n_robot, "robot"),
                        ("json", n_robot, "robot"),
                        ("edf", n_emg, "EMG"),
                    )
                ]
            with Progress(console=_console, transient=True) as progress:
                task = progress.add_task("exporting", total=len(cases))
                results = []
                for name, run, n, kind in cases:
                    results.append((name, *_measure(run), n, kind))
                    progress.advance(task)
        base_peak = results[-1][3]
        for name, wall, out, peak, rss, n, kind in results:
            table.add_row(
                name,
                f"{wall:.2f}",
                f"{n / wall:,.0f} {kind}",
                f"{out / 1e6:.1f}",
                f"{peak / 1e6:.2f}",
                f"{rss / 1e6:.1f}",
            )
        _console.print(table)
        for name, _w, _o, peak, _r, _n, _k in results[:-1]:
            _console.print(f"{name}: Python peak memory = {peak / base_peak:.3f} × baseline")
        engine.dispose()
