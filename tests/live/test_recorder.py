"""The station recorder and its session service over a real relay and a real SQLite file.

Scripted peers play the robot (it follows each pass's start and reports the pass), the host
and the sensor; the recorder under test is the real one. Tried as a clinic uses it: several
passes, a Stop in pass 2, sessions back to back, a lost host, EMG that goes missing, a
recorder restarted after a crash, a message that makes the database fail.
"""

from __future__ import annotations

import asyncio
import itertools
from collections.abc import Awaitable
from datetime import date

import numpy as np
import pytest
from sqlalchemy import func, select

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.recorder import ABANDONED_REASON, StationRecorder
from myoreach.live.relay import Relay
from myoreach.services import sessions as services
from myoreach.storage import (
    Consent,
    EmgChunk,
    IntentRow,
    Patient,
    RobotSample,
    SessionEvent,
    TrainingSession,
    Trial,
    iter_emg_chunks,
    make_engine,
    make_session_factory,
    upgrade_database,
)
from myoreach.tasks import get_path

from .conftest import TOKEN
from .scripted import ScriptedStation, recorder_peer


@pytest.fixture
def factory(tmp_path):
    url = f"sqlite:///{tmp_path / 'rec.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    f = make_session_factory(engine)
    with f() as db:
        db.add(Patient(code="VP-TEST"))
        db.commit()
        db.add(Consent(patient_id=1, given_on=date(2026, 1, 5), scopes=["treatment"]))
        db.commit()
    yield f
    engine.dispose()


def run(coro: Awaitable[object]) -> object:
    return asyncio.run(asyncio.wait_for(coro, 90))  # type: ignore[arg-type]


def plan(factory, passes: int = 1, path: str = "circle", mode: str = "open-loop") -> int:
    with factory() as db:
        s = services.plan_session(db, patient_id=1, clinician_id=None, mode=mode, path=path,
                                  passes=passes, actor="test")  # fmt: skip
        return int(s.id)


def count(factory, table, sid):
    with factory() as db:
        return db.scalar(select(func.count()).select_from(table).where(table.session_id == sid))


def test_passes_in_a_row_with_a_stop_in_pass_2_then_another_session(live_settings, factory):
    """Two sessions back to back on one recorder: the first runs pass 1 to the end and is
    stopped in pass 2; the second runs 2 passes. Every pass is stored with its true status
    and its metrics, the published results are the stored ones, the time base is one."""
    first = plan(factory, passes=3)
    second = plan(factory, passes=2, path="sine1")

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = ScriptedStation(relay, tg)
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks = [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rec_peer.wait_connected()
            st.start(first, passes=3)
            r0 = await st.until(p.TrialResult, lambda m: m.session_id == first)
            await st.until(p.SessionState, lambda m: m.session_id == first and m.trial == 1
                           and m.trial_status == "running" and m.progress > 0.2)  # fmt: skip
            st.api.publish(p.SessionStop(session_id=first, by="dr_test"))
            r1 = await st.until(p.TrialResult, lambda m: m.session_id == first)
            end1 = await st.until(p.SessionEnd, lambda m: m.session_id == first)
            st.start(second, passes=2, path="sine1")
            results2 = [await st.until(p.TrialResult, lambda m: m.session_id == second)
                        for _ in range(2)]  # fmt: skip
            end2 = await st.until(p.SessionEnd, lambda m: m.session_id == second)
            await asyncio.sleep(0.5)
            st.stop()
            for t in tasks:
                t.cancel()
            return r0, r1, end1, results2, end2, recorder.errors

    r0, r1, end1, results2, end2, errors = run(go())
    assert errors == 0
    assert (r0.trial, r0.status) == (0, "completed")
    assert (r1.trial, r1.status) == (1, "stopped") and r1.metrics  # partial pass, scored
    assert (end1.status, end1.reason) == ("stopped", "stopped by dr_test")
    assert [(r.trial, r.status) for r in results2] == [(0, "completed"), (1, "completed")]
    assert end2.status == "completed"
    with factory() as db:
        s1, s2 = db.get(TrainingSession, first), db.get(TrainingSession, second)
        assert (s1.status, s2.status) == ("stopped", "completed")
        trials = {(t.session_id, t.index): t for t in db.scalars(select(Trial))}
        assert trials[(first, 0)].status == "completed"
        assert trials[(first, 1)].status == "stopped"
        assert (first, 2) not in trials  # never begun
        # one metric value everywhere: the result published is the row stored
        for r, sid in ((r0, first), (r1, first), (results2[1], second)):
            row = trials[(sid, r.trial)].metrics
            assert row is not None and row.smoothness == r.metrics["smoothness"]
        # one time base: robot samples in seconds since the session start, increasing
        t = [v for (v,) in db.execute(select(RobotSample.t).where(RobotSample.session_id == first)
                                      .order_by(RobotSample.id))]  # fmt: skip
        assert 0.0 <= t[0] < 1.0 and all(b > a for a, b in itertools.pairwise(t))
        p0, p1 = trials[(first, 0)], trials[(first, 1)]
        assert 0 <= p0.t_start < p0.t_end <= p1.t_start < p1.t_end <= t[-1] + 0.1
        kinds = [e.kind for e in db.scalars(select(SessionEvent).where(
            SessionEvent.session_id == first).order_by(SessionEvent.t))]  # fmt: skip
        assert set(kinds[:2]) == {"started", "session_start"} and "session_stop" in kinds
        assert kinds.count("trial_start") == 2 and kinds.count("trial_end") == 2
    # progress and means see completed passes only
    with factory() as db:
        from myoreach.services.progress import patient_progress

        series = {(s.path, s.mode): s for s in patient_progress(db, 1).series}
        circle = series[("circle", "open-loop")].points
        assert [pt.n_trials for pt in circle] == [1]  # the stopped pass is not in the mean


def test_a_lost_host_interrupts_the_pass_and_the_session(live_settings, factory):
    sid = plan(factory, passes=2)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = ScriptedStation(relay, tg)
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks = [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rec_peer.wait_connected()
            st.start(sid, passes=2)
            await st.until(p.SessionState, lambda m: m.trial_status == "running"
                           and m.progress > 0.1)  # fmt: skip
            st.tasks["host"].cancel()
            result = await st.until(p.TrialResult)
            end = await st.until(p.SessionEnd)
            st.stop()
            for t in tasks:
                t.cancel()
            return result, end

    result, end = run(go())
    assert result.status == "interrupted"
    assert end.status == "interrupted" and "host" in end.reason
    with factory() as db:
        s = db.get(TrainingSession, sid)
        assert s.status == "interrupted" and "host" in s.end_reason
        (trial,) = s.trials
        assert trial.status == "interrupted" and trial.metrics is not None  # partial, kept
    assert count(factory, RobotSample, sid) > 10


def test_missing_emg_is_stored_as_a_gap_with_its_exact_samples(live_settings, factory, tmp_path):
    """The sensor's indices jump by 300 samples: the recorder stores a data_gap event with
    the first missing index and the count, the chunks keep their true times, and the EDF+
    export holds zeros for the gap, annotated, so what follows stays on time."""
    import pyedflib

    from myoreach.services.export.edf_export import write_session_edf

    sid = plan(factory, passes=1)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = ScriptedStation(relay, tg, speed=0.002)
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks = [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rec_peer.wait_connected()
            st.start(sid)
            await st.until(p.SessionState, lambda m: m.trial_status == "running")
            await asyncio.sleep(0.5)
            st.skip_emg = 6  # 300 samples never sent
            gap = await st.until(p.DataGap)
            await asyncio.sleep(0.5)
            st.api.publish(p.SessionStop(session_id=sid, by="dr_test"))
            await st.until(p.SessionEnd)
            st.stop()
            for t in tasks:
                t.cancel()
            return gap

    gap = run(go())
    assert gap.stream == "emg" and gap.n_samples == 300 and gap.first_index > 0
    assert gap.duration_s == pytest.approx(0.15)
    with factory() as db:
        blocks = list(iter_emg_chunks(db, session_id=sid))
        events = [e for e in db.scalars(select(SessionEvent).where(
            SessionEvent.session_id == sid, SessionEvent.kind == "data_gap"))]  # fmt: skip
        assert len(events) == 1 and events[0].payload["n_samples"] == 300
        t_end = [b.t0 + b.data.shape[0] / b.fs for b in blocks]
        jumps = [(b.t0 - e) for b, e in zip(blocks[1:], t_end, strict=False)]
        assert sum(j > 1e-6 for j in jumps) == 1
        assert max(jumps) == pytest.approx(0.15, abs=1e-9)  # exactly the missing samples
        recorded = sum(b.data.shape[0] for b in blocks)
        path = tmp_path / "gap.edf"
        written = write_session_edf(db, db.get(TrainingSession, sid), path)
    assert written == recorded + 300  # the timeline holds the gap
    with pyedflib.EdfReader(str(path)) as edf:
        onsets, durations, texts = edf.readAnnotations()
        x = edf.readSignal(0)
    i = [k for k, txt in enumerate(texts) if "EMG not recorded" in txt]
    assert len(i) == 1 and durations[i[0]] == pytest.approx(0.15, abs=1e-3)
    start = round(onsets[i[0]] * 2000)
    assert np.allclose(x[start : start + 300], 0.0, atol=0.1)
    assert gap.t == pytest.approx(blocks[0].t0 + onsets[i[0]], abs=1e-3)


def test_a_restarted_recorder_closes_what_the_crash_left_running(live_settings, factory):
    """A session left running (its recorder was killed) is closed ``interrupted`` at the next
    recorder start, its open pass stored and scored from the samples already written."""
    sid = plan(factory, passes=2)
    with factory() as db:
        services.mark_running(db, sid, actor="test", station={"station_id": "t"})
        services.begin_pass(db, sid, 0, "circle", 0.0)
        path = get_path("circle")
        for k, (x, y) in enumerate(path.points[::4]):
            db.add(RobotSample(session_id=sid, t=k / 60, x=float(x), y=float(y)))
        db.commit()
    other = plan(factory)  # another station's session: not this recorder's to close
    with factory() as db:
        services.mark_running(db, other, actor="test", station={"station_id": "elsewhere"})

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            api = Peer(relay.url, "api", TOKEN, subscribe=["session.event"], timeout_s=2)
            tasks = [tg.create_task(api.run())]
            await api.wait_connected()
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks += [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            async with asyncio.timeout(10):
                while True:
                    m = await api.recv()
                    if isinstance(m, p.SessionEnd):
                        break
            for t in tasks:
                t.cancel()
            return m, recorder.closed_at_start

    end, closed = run(go())
    assert closed == [sid] and end.session_id == sid and end.status == "interrupted"
    with factory() as db:
        s = db.get(TrainingSession, sid)
        assert s.status == "interrupted" and s.end_reason == ABANDONED_REASON
        (trial,) = s.trials
        assert trial.status == "interrupted" and trial.metrics is not None
        assert db.get(TrainingSession, other).status == "running"


def test_a_start_is_refused_while_a_session_runs_or_for_a_bad_row(live_settings, factory):
    running = plan(factory, passes=3)
    second = plan(factory)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = ScriptedStation(relay, tg)
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks = [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rec_peer.wait_connected()
            st.start(running, passes=3)
            await st.until(p.SessionStart, lambda m: m.session_id == running)
            st.start(second)
            busy = await st.until(p.CommandRefused, lambda m: m.session_id == second)
            st.api.publish(p.SessionStop(session_id=running, by="dr_test"))
            await st.until(p.SessionEnd, lambda m: m.session_id == running)
            st.start(999_999)
            missing = await st.until(p.CommandRefused, lambda m: m.session_id == 999_999)
            st.stop()
            for t in tasks:
                t.cancel()
            return busy, missing

    busy, missing = run(go())
    assert f"session {running} is running" in busy.reason
    assert "no session 999999" in missing.reason
    with factory() as db:
        assert db.get(TrainingSession, second).status == "planned"  # nothing changed


def test_a_failing_database_write_never_takes_the_recorder_down(live_settings, factory):
    """The session row vanishes mid-session (an operator's mistake): the writes fail, are
    logged and skipped; the recorder goes on and runs the next session."""
    doomed = plan(factory, passes=3)
    after = plan(factory)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = ScriptedStation(relay, tg)
            rec_peer = recorder_peer(relay)
            recorder = StationRecorder(rec_peer, factory, station_id="t")
            tasks = [tg.create_task(rec_peer.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rec_peer.wait_connected()
            st.start(doomed, passes=3)
            await st.until(p.SessionState, lambda m: m.trial_status == "running")
            with factory() as db:
                db.delete(db.get(TrainingSession, doomed))
                db.commit()
            st.api.publish(p.SessionStop(session_id=doomed, by="dr_test"))
            await st.until(p.SessionEnd, lambda m: m.session_id == doomed)
            st.start(after)
            end = await st.until(p.SessionEnd, lambda m: m.session_id == after)
            st.stop()
            for t in tasks:
                t.cancel()
            return end, recorder.errors

    end, errors = run(go())
    assert errors >= 1  # the failures were seen (and logged)
    assert end.status == "completed"
    with factory() as db:
        assert db.get(TrainingSession, after).status == "completed"
    assert count(factory, EmgChunk, after) > 0 and count(factory, IntentRow, after) == 0
