"""The API's live station client over a real relay, with the real station recorder (its
session service) and scripted robot, host and sensor peers."""

from __future__ import annotations

import asyncio
from datetime import date

import pytest
from sqlalchemy import func, select

from myoreach import protocol as p
from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live.recorder import StationRecorder
from myoreach.live.relay import Relay
from myoreach.live.station_client import LiveStationClient, timing_of
from myoreach.services import sessions as services
from myoreach.storage import (
    Consent,
    EmgChunk,
    Patient,
    SessionEvent,
    TrainingSession,
    make_engine,
    make_session_factory,
    upgrade_database,
)

from .conftest import TOKEN
from .scripted import ScriptedStation, recorder_peer


@pytest.fixture
def factory(tmp_path):
    url = f"sqlite:///{tmp_path / 'st.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    f = make_session_factory(engine)
    with f() as db:
        db.add(Patient(code="P-1"))
        db.commit()
        db.add(Consent(patient_id=1, given_on=date(2026, 1, 5), scopes=["treatment"]))
        db.commit()
    yield f
    engine.dispose()


def plan(factory, passes: int = 2) -> int:
    with factory() as db:
        return int(services.plan_session(db, patient_id=1, clinician_id=None, mode="open-loop",
                                         path="circle", passes=passes, actor="t").id)  # fmt: skip


def test_start_waits_for_the_station_and_an_estop_ends_the_session(live_settings, factory):
    sid, busy = plan(factory), plan(factory)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            client = LiveStationClient(relay.url, TOKEN)
            st = ScriptedStation(relay, tg)
            rp = recorder_peer(relay)
            recorder = StationRecorder(rp, factory, station_id="t", batch_s=0.05)
            tasks = [tg.create_task(rp.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rp.wait_connected()
            info = await client.start_session(StartCommand(sid, 1, "open-loop", "circle",
                                                           passes=2, by="dr_ada"))  # fmt: skip
            with factory() as db:
                running = db.get(TrainingSession, sid).status  # marked by the station
            await st.until(p.SessionState, lambda m: m.trial_status == "running")
            with pytest.raises(StationUnavailableError, match=r"refused.*is running"):
                await client.start_session(StartCommand(busy, 1, "open-loop", "circle"))
            ended = await client.emergency_stop(sid, "dr_ada")
            st.stop()
            for t in tasks:
                t.cancel()
            return info, running, ended

    info, running, ended = asyncio.run(go())
    assert info["relay"].startswith("ws://127.0.0.1:")
    assert running == "running" and ended
    with factory() as db:
        s = db.get(TrainingSession, sid)
        assert s.status == "emergency_stopped" and s.trials[0].status == "interrupted"
        assert db.get(TrainingSession, busy).status == "planned"
        assert db.scalar(select(func.count()).select_from(EmgChunk)
                         .where(EmgChunk.session_id == sid)) > 0  # fmt: skip
        rows = db.execute(select(SessionEvent.kind, SessionEvent.t).where(
            SessionEvent.session_id == sid).order_by(SessionEvent.t, SessionEvent.id)).all()
        kinds = [k for k, _ in rows]
    assert "estop" in kinds and kinds[-1] == "session_end", [f"{k}@{t:.4f}" for k, t in rows]


def test_stop_returns_once_the_station_ended_the_session(live_settings, factory):
    sid = plan(factory)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            client = LiveStationClient(relay.url, TOKEN)
            st = ScriptedStation(relay, tg)
            rp = recorder_peer(relay)
            recorder = StationRecorder(rp, factory, station_id="t", batch_s=0.05)
            tasks = [tg.create_task(rp.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rp.wait_connected()
            await client.start_session(StartCommand(sid, 1, "open-loop", "circle", passes=2))
            await st.until(p.SessionState, lambda m: m.trial_status == "running")
            ended = await client.stop_session(sid, "dr_ada")
            with factory() as db:
                status = db.get(TrainingSession, sid).status
            st.stop()
            for t in tasks:
                t.cancel()
            return ended, status

    ended, status = asyncio.run(go())
    assert ended and status == "stopped"


def test_a_timed_pass_from_the_session_options_ends_completed_after_its_duration(
    live_settings, factory
):
    """``options.pass_duration_s`` (checked by the API when planned) reaches the station: the
    pass runs that long and completes whether or not the path's end was reached."""
    sid = plan(factory, passes=1)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            client = LiveStationClient(relay.url, TOKEN)
            st = ScriptedStation(relay, tg, speed=0.0005)  # far too slow to finish the circle
            rp = recorder_peer(relay)
            recorder = StationRecorder(rp, factory, station_id="t", batch_s=0.05)
            tasks = [tg.create_task(rp.run()), tg.create_task(recorder.run())]
            await st.ready()
            await rp.wait_connected()
            await client.start_session(StartCommand(sid, 1, "open-loop", "circle",
                                                    options={"pass_duration_s": 1.5}))  # fmt: skip
            end = await st.until(p.SessionEnd, lambda m: m.session_id == sid)
            st.stop()
            for t in tasks:
                t.cancel()
            return end

    end = asyncio.run(go())
    assert end.status == "completed"
    with factory() as db:
        (trial,) = db.get(TrainingSession, sid).trials
        assert trial.status == "completed"
        assert 1.5 <= trial.t_end - trial.t_start < 10.0


def test_pass_timing_options_become_the_start_messages_fields():
    assert timing_of({"pass_duration_s": 30, "pass_timeout_s": 90.5, "force_n": 4}) == {
        "pass_duration_s": 30.0, "pass_timeout_s": 90.5}  # fmt: skip
    # values the API would refuse (an old row, a hand-edited one) leave the station's default
    assert timing_of({"pass_duration_s": "30", "pass_timeout_s": True}) == {}
    assert timing_of({"pass_duration_s": 0.2, "pass_timeout_s": 1e9}) == {}


def test_unreachable_refused_or_unanswered_station(live_settings, factory):
    sid = plan(factory)

    async def go():
        with pytest.raises(StationUnavailableError, match="unreachable"):
            await LiveStationClient("ws://127.0.0.1:9", TOKEN, timeout_s=0.5).stop_session(1, "x")
        async with Relay(live_settings).running() as relay:
            with pytest.raises(StationUnavailableError, match="refused"):
                await LiveStationClient(relay.url, "wrong").stop_session(1, "x")
            # a station without its recorder (the session service) takes no session
            with pytest.raises(StationUnavailableError, match="did not accept"):
                await LiveStationClient(relay.url, TOKEN).start_session(
                    StartCommand(sid, 1, "open-loop", "circle")
                )

    asyncio.run(go())
    with factory() as db:
        assert db.get(TrainingSession, sid).status == "planned"
