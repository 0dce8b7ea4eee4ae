"""The paper's session table through the live chain: the virtual patient and its trained
model, through the real sensor, relay, host, robot and recorder processes.

For each virtual patient (seed: a simulated person with a model trained for it), one station
is started (as ``myoreach session`` starts it) and runs one session per row of
the table (mode × path), back to back, each with ``passes`` passes that end when the handle
reaches the path's end (or at the pass timeout), the way a clinic runs them. The metrics of
every pass are the stored ones (:class:`~myoreach.protocol.TrialResult`, scored once by
the session service). Next to them: the paper's values with a real subject (Figs. 30-42)
and the controller's ceiling with ideal intents (``myoreach simulate``).

Responsiveness is measured on the stored robot states of each pass: at the pass's start
and at every corner of the path (CO-PTP's turns back to the centre and out again) the
wanted direction changes; the response time is from there to the first state moving the
new way (speed above :data:`MOVING_SPEED`, heading within 45° of the path's direction
after the change). It includes the virtual patient's own reaction time (its physiology,
about 0.3 s), reported beside it. The chain's own response (open loop) runs from each change
of the class the patient pushes toward (its EMG changes from there; the sensor publishes
each as a :class:`~myoreach.protocol.PatientIntent`, stored with the session) to the
handle moving that way (or slowing below :data:`MOVING_SPEED` for rest).
"""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import numpy.typing as npt

from myoreach import protocol as p
from myoreach.metrics.guide import PAPER_METRICS, PAPER_SESSION_RESULTS

#: The paper's values with a real subject, seven trials each (section 5.2, Figs. 30-42):
#: (mode, path) → (λs, λd, λl). It ran sine 2 in open loop and sine 1 in closed loop, and
#: CO-PTP in closed loop only.
PAPER: Final[dict[tuple[str, str], tuple[float, float, float]]] = PAPER_SESSION_RESULTS
#: The rows of the paper's table, in its order.
ROWS: Final[tuple[tuple[str, str], ...]] = tuple(PAPER)
#: Metric names of λs, λd, λl as stored.
LAMBDAS: Final[tuple[str, str, str]] = PAPER_METRICS
#: A state faster than this moves [m/s] (the F/T noise alone stays far below it).
MOVING_SPEED: Final[float] = 0.01
#: Longest running time of one pass before it is stopped as timed out [s].
PASS_TIMEOUT_S: Final[float] = 90.0


class SessionReportError(RuntimeError):
    """The report could not be made (a process did not start, a session was refused)."""


@dataclass
class RowResult:
    """The passes of one row.

    Attributes:
        mode: ``open-loop`` or ``closed-loop``.
        path: path name.
        session_id: the row's session.
        passes: per pass: status and the stored metrics.
        response_s: every response time measured in the row's passes [s].
        chain_response_s: the chain's response times (from the patient's intent changes,
            open loop only: in closed loop the simulated hand moves the arm itself) [s].
        seed: the virtual patient's seed.
    """

    mode: str
    path: str
    session_id: int
    passes: list[dict[str, Any]] = field(default_factory=list)
    response_s: list[float] = field(default_factory=list)
    chain_response_s: list[float] = field(default_factory=list)
    seed: int = 0

    def mean(self, metric: str) -> float | None:
        """Mean of ``metric`` over the completed passes (None if none was scored)."""
        vals = [q["metrics"][metric] for q in self.passes
                if q["status"] == "completed" and metric in q["metrics"]]  # fmt: skip
        return float(np.mean(vals)) if vals else None


def response_times(
    t: npt.ArrayLike, xy: npt.ArrayLike, v: npt.ArrayLike, path_name: str
) -> list[float]:
    """Response times of one pass [s]: from each change of the wanted direction (the pass's
    start, each corner the handle reaches) to the first state moving the new way (faster than
    :data:`MOVING_SPEED`, heading within 45° of the path's direction after the change).

    Args:
        t: ``(n,)`` state times [s].
        xy: ``(n, 2)`` handle positions [m].
        v: ``(n, 2)`` handle velocities [m/s].
        path_name: the pass's path.

    Returns:
        One time per change the handle answered within the pass (a change it never answered
        is left out).
    """
    from myoreach.tasks import PathTracker, get_path
    from myoreach.tasks.tracker import corner_arcs

    path = get_path(path_name)
    tt = np.asarray(t, dtype=np.float64)
    pp = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
    vv = np.asarray(v, dtype=np.float64).reshape(-1, 2)
    if tt.size < 2:
        return []
    arcs = path.arc
    tangent = np.diff(path.points, axis=0)
    corners = corner_arcs(path)[:-1]  # the last entry is the path's end

    def heading_at(s: float) -> npt.NDArray[np.float64]:
        k = int(np.clip(np.searchsorted(arcs, s, side="right") - 1, 0, len(tangent) - 1))
        d = tangent[k]
        return d / max(float(np.hypot(*d)), 1e-12)

    changes = [(float(tt[0]), heading_at(0.0))]
    # the patient's tracker passes a corner once the handle comes within its tolerance of it
    # (1 cm); its progress along the path tells which visit of a point (CO-PTP's centre)
    tracker = PathTracker(path)
    progress = np.array([tracker.update(q).progress for q in pp])
    for s_c in corners:
        reached = np.flatnonzero(progress >= s_c - 1e-9)
        if reached.size:
            changes.append((float(tt[reached[0]]), heading_at(float(s_c) + 1e-6)))
    speed = np.hypot(vv[:, 0], vv[:, 1])
    out = []
    for t0, heading in changes:
        after = tt > t0
        with np.errstate(invalid="ignore", divide="ignore"):
            cos = (vv @ heading) / speed
        ok = np.flatnonzero(after & (speed > MOVING_SPEED) & (cos > math.cos(math.pi / 4)))
        if ok.size:
            out.append(float(tt[ok[0]] - t0))
    return out


def intent_response_times(
    changes: Sequence[Sequence[float]],
    t: npt.ArrayLike,
    v: npt.ArrayLike,
) -> list[float]:
    """The chain's response times [s]: from each change of the class the virtual patient
    pushes toward (its EMG changes from there: the reaction time is before it) to the first
    state moving the new way: faster than :data:`MOVING_SPEED` within 45° of the class's
    direction, or slower than it for rest.

    Args:
        changes: ``[t, class]`` pairs [s, session time], in time order (the sensor's
            :class:`~myoreach.protocol.PatientIntent` messages, as stored).
        t: ``(n,)`` state times [s].
        v: ``(n, 2)`` handle velocities [m/s].

    Returns:
        One time per change inside the states' span whose handle was not already moving the
        new way at the change, and that it answered before the next change.
    """
    from myoreach.tasks import DIRECTIONS

    tt = np.asarray(t, dtype=np.float64)
    vv = np.asarray(v, dtype=np.float64).reshape(-1, 2)
    if tt.size < 2:
        return []
    speed = np.hypot(vv[:, 0], vv[:, 1])
    out = []
    times = [float(c[0]) for c in changes]
    for k, (tc, cls) in enumerate((float(c[0]), int(c[1])) for c in changes):
        if not tt[0] <= tc < tt[-1]:
            continue
        if cls == 0:
            ok = speed < MOVING_SPEED
        else:
            with np.errstate(invalid="ignore", divide="ignore"):
                cos = (vv @ DIRECTIONS[cls]) / speed
            ok = (speed > MOVING_SPEED) & (cos > math.cos(math.pi / 4))
        i0 = int(np.searchsorted(tt, tc))
        if i0 < ok.size and ok[max(i0 - 1, 0)]:
            continue  # already moving that way: nothing to answer
        t_next = times[k + 1] if k + 1 < len(times) else np.inf
        hit = np.flatnonzero(ok & (tt > tc) & (tt < t_next))
        if hit.size:
            out.append(float(tt[hit[0]] - tc))
    return out


def sensor_intent_changes(database_url: str, session_id: int) -> list[list[float]]:
    """The virtual patient's intent changes stored with the session (its sensor's
    ``patient_intent`` events), ``[t, class]`` in time order [s, session time]."""
    from sqlalchemy import select

    from myoreach.storage import SessionEvent, make_engine

    engine = make_engine(database_url)
    try:
        with engine.connect() as c:
            rows = c.execute(select(SessionEvent.payload).where(
                SessionEvent.session_id == session_id, SessionEvent.kind == "patient_intent"
            )).all()  # fmt: skip
    finally:
        engine.dispose()
    changes = [p.stored_message("patient_intent", q) for (q,) in rows]
    return sorted([m.t_session, float(m.cls)] for m in changes if isinstance(m, p.PatientIntent))


async def run_rows(
    url: str,
    token: str,
    database_url: str,
    patient_id: int,
    rows: Sequence[tuple[str, str]],
    passes: int,
    say: Callable[[str], None],
    seed: int = 0,
) -> list[RowResult]:
    """Run one session per row on the station at ``url``, back to back (``seed``: the
    virtual patient's, kept with each row)."""
    from myoreach.live.peer import Peer

    topics = ["presence", "trial.result", "session.event"]
    peer = Peer(url, "api", token, name="session-report", subscribe=topics, timeout_s=5.0)
    results: list[RowResult] = []
    async with asyncio.TaskGroup() as tg:
        link = tg.create_task(peer.run())
        try:
            await peer.wait_connected(10)
            async with asyncio.timeout(120):
                while not all(peer.alive(r) for r in ("robot", "host", "recorder", "sensor")):
                    await asyncio.sleep(0.05)
            for mode, path in rows:
                sid = await asyncio.to_thread(_plan, database_url, patient_id, mode, path, passes)
                say(f"session {sid}: {mode} {path}, {passes} pass(es)")
                row = await _run_one(peer, sid, patient_id, mode, path, passes)
                row.seed = seed
                results.append(row)
        finally:
            link.cancel()
    return results


async def _run_one(peer: Any, sid: int, patient_id: int, mode: str, path: str, passes: int
                   ) -> RowResult:  # fmt: skip
    from myoreach.live.conductor import HOST_READY_S, START_WAIT_S

    peer.publish(p.StartSession(
        session_id=sid, patient_id=patient_id, mode=mode,  # type: ignore[arg-type]
        path=path, passes=passes, pass_duration_s=0.0, pass_timeout_s=PASS_TIMEOUT_S,
        by="myoreach session-report",
    ))  # fmt: skip
    row = RowResult(mode, path, sid)
    limit = HOST_READY_S + passes * (START_WAIT_S + PASS_TIMEOUT_S) + 30.0
    async with asyncio.timeout(limit):
        while True:
            m = await peer.recv()
            if isinstance(m, p.TrialResult) and m.session_id == sid:
                row.passes.append({"index": m.trial, "status": m.status,
                                   "metrics": dict(m.metrics)})  # fmt: skip
            elif isinstance(m, p.CommandRefused) and m.session_id == sid:
                raise SessionReportError(f"session {sid} refused: {m.command}: {m.reason}")
            elif isinstance(m, p.SessionEnd) and m.session_id == sid:
                if m.status != "completed":
                    raise SessionReportError(f"session {sid} ended {m.status}: {m.reason}")
                return row


def _plan(database_url: str, patient_id: int, mode: str, path: str, passes: int) -> int:
    from myoreach.services.sessions import plan_session
    from myoreach.storage import make_engine, make_session_factory

    engine = make_engine(database_url)
    try:
        with make_session_factory(engine)() as db:
            s = plan_session(db, patient_id=patient_id, clinician_id=None, mode=mode, path=path,
                             passes=passes, actor="myoreach session-report")  # fmt: skip
            return int(s.id)
    finally:
        engine.dispose()


def pass_states(database_url: str, session_id: int) -> dict[int, dict[str, np.ndarray]]:
    """The stored robot states of each pass of a session: index → ``t`` (n,) [s], ``xy`` and
    ``v`` (n, 2) [m, m/s]."""
    from sqlalchemy import select

    from myoreach.storage import RobotSample, Trial, make_engine

    engine = make_engine(database_url)
    out: dict[int, dict[str, np.ndarray]] = {}
    try:
        with engine.connect() as c:
            trials = c.execute(select(Trial.index, Trial.t_start, Trial.t_end)
                               .where(Trial.session_id == session_id)).all()  # fmt: skip
            for index, t0, t1 in trials:
                if t0 is None or t1 is None:
                    continue
                rows = c.execute(
                    select(RobotSample.t, RobotSample.x, RobotSample.y, RobotSample.vx,
                           RobotSample.vy)
                    .where(RobotSample.session_id == session_id, RobotSample.t >= t0,
                           RobotSample.t <= t1)
                    .order_by(RobotSample.t)
                ).all()  # fmt: skip
                a = np.asarray(rows, dtype=np.float64).reshape(-1, 5)
                out[int(index)] = {"t": a[:, 0], "xy": a[:, 1:3], "v": a[:, 3:5]}
    finally:
        engine.dispose()
    return out


def ideal_ceiling(rows: Sequence[tuple[str, str]]) -> dict[tuple[str, str], dict[str, float]]:
    """λs, λd, λl of each row with ideal intents (the simulated station alone, 40 s)."""
    from myoreach.tasks import get_path
    from myoreach_sim.controller import Mode
    from myoreach_sim.simulate import run_simulation, summarize

    out = {}
    for mode, name in rows:
        path = get_path(name)
        log = run_simulation(Mode(mode), path, 40.0)
        s = summarize(log, path)
        out[(mode, name)] = {"smoothness": s["smoothness"],
                             "range_deviation": s["range_deviation"],
                             "normalized_path_length": s["normalized_path_length"]}  # fmt: skip
    return out


@dataclass(frozen=True)
class SessionReportRequest:
    """What to run.

    Attributes:
        data_dir: station data directory (models, caches, logs).
        database_url: SQLAlchemy URL of the station database.
        out_dir: where the table (Markdown), the JSON and the trajectory plots go.
        rows: (mode, path) rows (default: the paper's table).
        passes: passes per row (each its own repetition, back to back).
        seeds: the virtual patients (simulated persons, each with its own trained model,
            :attr:`~myoreach.live.settings.LiveSettings.virtual_seed`), one station run each.
    """

    data_dir: Path
    database_url: str
    out_dir: Path
    rows: tuple[tuple[str, str], ...] = ROWS
    passes: int = 3
    seeds: tuple[int, ...] = (0,)


async def run_session_report(req: SessionReportRequest, say: Callable[[str], None]
                             ) -> dict[str, Any]:  # fmt: skip
    """For each seed, start the station with that virtual patient and run every row; write
    ``metrics.json``, ``table.md`` and one trajectory plot per row to ``req.out_dir``;
    return the report.

    Raises:
        SessionReportError: a process did not start, a session was refused or did not end
            completed, ``passes`` < 1, or no seed (or one twice).
    """
    if req.passes < 1:
        raise SessionReportError(f"passes must be >= 1, got {req.passes}")
    if not req.seeds or len(set(req.seeds)) != len(req.seeds) or min(req.seeds) < 0:
        raise SessionReportError(f"seeds must be distinct numbers >= 0, got {req.seeds}")
    req.out_dir.mkdir(parents=True, exist_ok=True)
    results: list[RowResult] = []
    for seed in req.seeds:
        say(f"virtual patient of seed {seed}")
        results += await _run_seed(req, seed, say)
    say("ideal-intent ceiling (the simulated station alone)")
    ceiling = await asyncio.to_thread(ideal_ceiling, req.rows)
    report = await asyncio.to_thread(_finish, req, results, ceiling)
    return report


async def _run_seed(req: SessionReportRequest, seed: int, say: Callable[[str], None]
                    ) -> list[RowResult]:  # fmt: skip
    """The rows with the virtual patient of ``seed`` on a station of its own."""
    from myoreach.live.processes import READY_LINE
    from myoreach.live.session_runner import prepare_station, private_station
    from myoreach.live.supervisor import ChildStartError

    patient_id = await asyncio.to_thread(prepare_station, req.data_dir, req.database_url, say,
                                         seed=seed)  # fmt: skip
    sup, url, token = private_station(req.data_dir, req.database_url, "session-report",
                                      f"session_report_seed{seed}",
                                      virtual_seed=seed)  # fmt: skip
    first_mode = req.rows[0][0]
    try:
        say("starting relay, robot, host, recorder, virtual patient")
        await sup.start("relay", ["relay"], ready_line="relay listening")
        for name, args in (
            ("robot", ["robot-process", "--mode", first_mode]),
            ("host", ["host-process", "--patient-id", str(patient_id)]),
            ("recorder", ["recorder-process"]),
            ("sensor", ["virtual-patient", "--path", req.rows[0][1], "--wait-for-trial"]),
        ):
            await sup.start(name, args, ready_line=READY_LINE, timeout=120.0)
        results = await run_rows(url, token, req.database_url, patient_id,
                                 req.rows, req.passes, say, seed=seed)  # fmt: skip
    except ChildStartError as exc:
        raise SessionReportError(str(exc)) from exc
    except BaseExceptionGroup as group:
        match, _ = group.split((SessionReportError, TimeoutError))
        if match is None:
            raise
        first = match.exceptions[0]
        raise SessionReportError(str(first) or type(first).__name__) from first
    finally:
        await sup.stop_all(order=("sensor", "host", "robot", "recorder", "relay"))
    return results


def _finish(req: SessionReportRequest, results: list[RowResult],
            ceiling: dict[tuple[str, str], dict[str, float]]) -> dict[str, Any]:  # fmt: skip
    """The report: per row, every seed's passes pooled (``ours``: the mean over all the
    completed passes), each seed's own means (``by_seed``) and their range (``spread``)."""
    from myoreach.patient.profiles import SubjectProfile

    metrics = (*LAMBDAS, "n_speed_peaks", "sparc")
    rows = []
    for mode, path_name in req.rows:
        runs = [r for r in results if (r.mode, r.path) == (mode, path_name)]
        response: list[float] = []
        chain: list[float] = []
        for r in runs:
            _measure(req, r, plot=r is runs[0])
            response += r.response_s
            chain += r.chain_response_s
        pooled = RowResult(mode, path_name, runs[0].session_id,
                           passes=[{**q, "seed": r.seed} for r in runs for q in r.passes])
        by_seed = {str(r.seed): {m: r.mean(m) for m in LAMBDAS} for r in runs}
        paper: tuple[float | None, ...] = PAPER.get((mode, path_name), (None, None, None))
        rows.append({
            "mode": mode, "path": path_name, "session_id": runs[0].session_id,
            "session_ids": [r.session_id for r in runs],
            "passes": pooled.passes,
            "completed": sum(q["status"] == "completed" for q in pooled.passes),
            "ours": {m: pooled.mean(m) for m in metrics},
            "by_seed": by_seed,
            "spread": {m: _range([v[m] for v in by_seed.values()]) for m in LAMBDAS},
            "paper": dict(zip(LAMBDAS, paper, strict=True)),
            "ideal": ceiling.get((mode, path_name)),
            "response_s": _percentiles(np.asarray(response)),
            "chain_response_s": _percentiles(np.asarray(chain)),
        })  # fmt: skip
    each_seed = {
        str(seed): beats_paper([{"ours": r["by_seed"][str(seed)], "paper": r["paper"]}
                                for r in rows if str(seed) in r["by_seed"]])
        for seed in req.seeds
    }  # fmt: skip
    report = {
        "rows": rows,
        "passes_per_row": req.passes,
        "seeds": list(req.seeds),
        "patient_reaction_time_s": SubjectProfile.from_seed(1, req.seeds[0]).onset_rt,
        "patient_reaction_time_s_by_seed": {
            str(seed): SubjectProfile.from_seed(1, seed).onset_rt for seed in req.seeds
        },
        "beats_paper": beats_paper(rows),
        "beats_paper_each_seed": each_seed,
    }
    (req.out_dir / "metrics.json").write_text(json.dumps(report, indent=1) + "\n")
    (req.out_dir / "table.md").write_text(markdown_table(report) + "\n")
    return report


def _measure(req: SessionReportRequest, r: RowResult, plot: bool) -> None:
    """Response times of the row's passes from its stored robot states (and, with ``plot``,
    the trajectory plot of its first pass)."""
    from myoreach.metrics import compute_metrics
    from myoreach.metrics.plots import plot_trajectory
    from myoreach.tasks import get_path

    states = pass_states(req.database_url, r.session_id)
    changes = sensor_intent_changes(req.database_url, r.session_id)
    durations = {q["index"]: q["metrics"].get("duration") for q in r.passes}
    for index, st in sorted(states.items()):
        # the pass as scored: its last `duration` seconds (before them, the robot brought
        # the handle to the path's start)
        d = durations.get(index)
        if d is not None and st["t"].size:
            keep = st["t"] >= st["t"][-1] - d - 1e-9
            st = {k: v[keep] for k, v in st.items()}
        r.response_s += response_times(st["t"], st["xy"], st["v"], r.path)
        if r.mode == "open-loop":
            r.chain_response_s += intent_response_times(changes, st["t"], st["v"])
        if plot and index == 0 and st["t"].size >= 3:
            path = get_path(r.path)
            plot_trajectory(st["t"], st["xy"], path, compute_metrics(st["t"], st["xy"], path),
                            req.out_dir / f"{r.mode}_{r.path}.png")  # fmt: skip


def _range(values: Sequence[float | None]) -> list[float] | None:
    """[lowest, highest] of the known values (None: none known)."""
    known = [v for v in values if v is not None]
    return [float(min(known)), float(max(known))] if known else None


def _percentiles(x: npt.NDArray[np.float64]) -> dict[str, Any]:
    """``n``, ``p50``, ``p95`` of ``x`` (None when empty)."""
    return {"n": int(x.size),
            "p50": float(np.percentile(x, 50)) if x.size else None,
            "p95": float(np.percentile(x, 95)) if x.size else None}  # fmt: skip


def _better(metric: str, ours: float | None, paper: float | None) -> bool | None:
    """Ours better than the paper's: λs and λd higher, λl nearer 1 (None: nothing to compare)."""
    if ours is None or paper is None:
        return None
    if metric == "normalized_path_length":
        return abs(ours - 1.0) < abs(paper - 1.0)
    return ours > paper


def beats_paper(rows: Sequence[dict[str, Any]]) -> dict[str, bool | None]:
    """Per metric: ours better than the paper in every row that has both (None: no row)."""
    out: dict[str, bool | None] = {}
    for m in LAMBDAS:
        verdicts = [_better(m, r["ours"][m], r["paper"][m]) for r in rows]
        known = [v for v in verdicts if v is not None]
        out[m] = all(known) if known else None
    return out


def _f(v: float | None, nd: int = 3) -> str:
    return "—" if v is None else f"{v:.{nd}f}"


def markdown_table(report: dict[str, Any]) -> str:
    """The report as a Markdown table: ours (live chain), the paper, the ideal ceiling."""
    lines = [
        "| mode | path | passes | λs ours | λs paper | λs ideal | λd ours | λd paper | λd ideal "
        "| λl ours | λl paper | λl ideal | speed peaks | response p50 / p95 [s] "
        "| chain p50 / p95 [s] |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    several = len(report.get("seeds", [0])) > 1
    for r in report["rows"]:
        o, pp, i = r["ours"], r["paper"], r["ideal"] or {}
        resp, chain = r["response_s"], r["chain_response_s"]

        def ours(m: str, row: dict[str, Any] = r, o: dict[str, Any] = o) -> str:
            spread = row.get("spread", {}).get(m)
            if not several or spread is None:
                return _f(o[m])
            return f"{_f(o[m])} ({_f(spread[0])}–{_f(spread[1])})"

        lines.append(
            f"| {r['mode']} | {r['path']} | {r['completed']}/{len(r['passes'])} "
            f"| {ours('smoothness')} | {_f(pp['smoothness'])} | {_f(i.get('smoothness'))} "
            f"| {ours('range_deviation')} | {_f(pp['range_deviation'])} "
            f"| {_f(i.get('range_deviation'))} "
            f"| {ours('normalized_path_length')} | {_f(pp['normalized_path_length'])} "
            f"| {_f(i.get('normalized_path_length'))} | {_f(o['n_speed_peaks'], 0)} "
            f"| {_f(resp['p50'], 2)} / {_f(resp['p95'], 2)} "
            f"| {_f(chain['p50'], 2)} / {_f(chain['p95'], 2)} (n {chain['n']}) |"
        )
    if several:
        seeds = ", ".join(str(x) for x in report["seeds"])
        lines.append(f"\nVirtual patients (seeds) {seeds}: ours is the mean over every "
                     "completed pass of all of them, in brackets the lowest and highest "
                     "patient's own mean.")  # fmt: skip
    return "\n".join(lines)
