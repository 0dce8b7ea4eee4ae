"""Recorder: streamed data lands in a real SQLite file in batches; trial metrics; crashes."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from sqlalchemy import func, select

from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.recorder import SUBSCRIPTIONS, Recorder, create_session, finish_session
from myoreach.live.relay import Relay
from myoreach.storage import (
    EmgChunk,
    IntentRow,
    RobotSample,
    SessionEvent,
    TrainingSession,
    Trial,
    TrialMetrics,
    iter_emg_chunks,
    make_engine,
    make_session_factory,
    upgrade_database,
)
from myoreach.tasks import get_path

from .conftest import TOKEN


@pytest.fixture
def factory(tmp_path):
    url = f"sqlite:///{tmp_path / 'rec.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    yield make_session_factory(engine)
    engine.dispose()


def count(factory, table, sid):
    with factory() as db:
        return db.scalar(select(func.count()).select_from(table).where(table.session_id == sid))


def test_session_recorded_with_trial_metrics(live_settings, factory):
    sid = create_session(factory, "VP-TEST", "open-loop", "circle")
    circle = get_path("circle")
    n_chunks = 120
    rng = np.random.default_rng(0)
    emg = rng.normal(0, 1e-4, (n_chunks * 50, 11)).astype(np.float32)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=0.6)
            robot = Peer(relay.url, "robot", TOKEN, timeout_s=0.6)
            api = Peer(relay.url, "api", TOKEN, timeout_s=0.6)
            rp = Peer(
                relay.url,
                "recorder",
                TOKEN,
                subscribe=[*SUBSCRIPTIONS, "trial.result"],
                timeout_s=0.6,
                lossless=True,
            )
            watcher = Peer(relay.url, "dashboard", TOKEN, subscribe=["trial.result"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (sensor, robot, api, rp, watcher)]
            for x in (sensor, robot, api, rp, watcher):
                await x.wait_connected()
            recorder = Recorder(rp, factory, sid, batch_s=0.05)
            rec_task = tg.create_task(recorder.run())
            api.publish(p.SessionEvent(session_id=sid, kind="trial_start", detail="0:circle"))
            await asyncio.sleep(0.05)
            pts = circle.points[:: max(1, len(circle.points) // 200)]
            for i in range(n_chunks):
                sensor.publish(
                    p.EmgChunk.from_array(
                        emg[i * 50 : (i + 1) * 50],
                        source="t",
                        fs=2000.0,
                        first_index=i * 50,
                        t_first=i * 0.025,
                    )
                )
                if i < len(pts):
                    x, y = pts[i]
                    robot.publish(p.RobotState(x=float(x), y=float(y), t_sim=i * 0.025))
                await asyncio.sleep(0.002)
            await asyncio.sleep(0.2)
            api.publish(p.SessionEvent(session_id=sid, kind="trial_end", detail="0:circle"))
            result = None
            async with asyncio.timeout(10):
                while not isinstance(result, p.TrialResult):
                    result = await watcher.recv()
            rec_task.cancel()
            for t in links:
                t.cancel()
            return recorder, result, min(n_chunks, len(pts))

    recorder, result, n_states = asyncio.run(go())
    finish_session(factory, sid, "completed")
    assert count(factory, EmgChunk, sid) == n_chunks
    assert count(factory, RobotSample, sid) == n_states
    assert count(factory, SessionEvent, sid) == 2
    assert recorder.counters.batches >= 2  # written in batches, not at the end
    with factory() as db:
        blocks = list(iter_emg_chunks(db, session_id=sid))
        back = np.concatenate([b.data for b in blocks])
        np.testing.assert_array_equal(back, emg)
        trial = db.scalars(select(Trial).where(Trial.session_id == sid)).one()
        m = db.scalars(select(TrialMetrics).where(TrialMetrics.trial_id == trial.id)).one()
        assert db.get(TrainingSession, sid).status == "completed"
    assert trial.path == "circle" and trial.status == "completed"
    # the robot went through the first points of the circle exactly: zero path deviation
    assert m.range_deviation == pytest.approx(1.0, abs=1e-6)
    assert result.metrics["range_deviation"] == pytest.approx(m.range_deviation)
    assert 0 < result.metrics["normalized_path_length"] < 1.0


def test_lost_station_peer_marks_interrupted_and_keeps_rows(live_settings, factory):
    sid = create_session(factory, "VP-TEST", "open-loop", "circle")

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=0.6, reconnect=False)
            rp = Peer(
                relay.url, "recorder", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6, lossless=True
            )
            s_link = tg.create_task(sensor.run())
            r_link = tg.create_task(rp.run())
            await sensor.wait_connected()
            await rp.wait_connected()
            recorder = Recorder(rp, factory, sid, batch_s=0.05)
            rec_task = tg.create_task(recorder.run())
            for i in range(20):
                sensor.publish(
                    p.EmgChunk.from_array(
                        np.ones((50, 11)) * i,
                        source="t",
                        fs=2000.0,
                        first_index=50 * i,
                        t_first=0.0,
                    )
                )
            await sensor.drain()
            await asyncio.sleep(0.2)
            s_link.cancel()  # the sensor process dies
            async with asyncio.timeout(5):
                while not recorder.interrupted:
                    await asyncio.sleep(0.01)
            await asyncio.sleep(0.1)
            rec_task.cancel()
            r_link.cancel()
            return recorder

    recorder = asyncio.run(go())
    finish_session(factory, sid, "interrupted" if recorder.interrupted else "completed")
    assert count(factory, EmgChunk, sid) == 20
    with factory() as db:
        assert db.get(TrainingSession, sid).status == "interrupted"
        kinds = db.scalars(select(SessionEvent.kind).where(SessionEvent.session_id == sid)).all()
    assert kinds == ["peer_lost"]
    assert recorder.counters.lost_peers == ["sensor:sensor"]


def test_intent_rows(live_settings, factory):
    sid = create_session(factory, "VP-TEST", "closed-loop", "sine1")

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            host = Peer(relay.url, "host", TOKEN, timeout_s=0.6)
            rp = Peer(
                relay.url, "recorder", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6, lossless=True
            )
            links = [tg.create_task(x.run()) for x in (host, rp)]
            await host.wait_connected()
            await rp.wait_connected()
            recorder = Recorder(rp, factory, sid, batch_s=0.05)
            rec_task = tg.create_task(recorder.run())
            for i in range(9):
                host.publish(
                    p.Intent(
                        cls=i, probabilities=[float(i == k) for k in range(9)], intensity=i / 10
                    )
                )
            await host.drain()
            await asyncio.sleep(0.3)
            rec_task.cancel()
            for t in links:
                t.cancel()

    asyncio.run(go())
    with factory() as db:
        rows = db.scalars(
            select(IntentRow).where(IntentRow.session_id == sid).order_by(IntentRow.id)
        ).all()
    assert [r.intent_class for r in rows] == list(range(9))
    assert rows[4].probabilities[4] == 1.0 and rows[4].intensity == pytest.approx(0.4)
