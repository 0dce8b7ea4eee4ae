"""The API's live station client over a real relay, with the station recorder."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from sqlalchemy import func, select

from myoreach.api.station import StartCommand, StationUnavailableError
from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.recorder import SUBSCRIPTIONS, StationRecorder, create_session
from myoreach.live.relay import Relay
from myoreach.live.station_client import LiveStationClient
from myoreach.storage import (
    EmgChunk,
    SessionEvent,
    make_engine,
    make_session_factory,
    upgrade_database,
)

from .conftest import TOKEN


def test_commands_reach_the_station_and_sessions_are_recorded(live_settings, tmp_path):
    url = f"sqlite:///{tmp_path / 'st.db'}"
    upgrade_database(url)
    engine = make_engine(url)
    factory = make_session_factory(engine)
    sid = create_session(factory, "P-1", "open-loop", "circle")

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            client = LiveStationClient(relay.url, TOKEN)
            sensor = Peer(relay.url, "sensor", TOKEN, timeout_s=0.6)
            robot = Peer(
                relay.url, "robot", TOKEN, subscribe=["estop", "session.event"], timeout_s=0.6
            )
            rp = Peer(
                relay.url, "recorder", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6, lossless=True
            )
            links = [tg.create_task(x.run()) for x in (sensor, robot, rp)]
            for x in (sensor, robot, rp):
                await x.wait_connected()
            recorder = StationRecorder(rp, factory, batch_s=0.05)
            rec = tg.create_task(recorder.run())
            chunk = p.EmgChunk.from_array(
                np.ones((50, 11)), source="t", fs=2000.0, first_index=0, t_first=0.0
            )
            sensor.publish(chunk)  # before any session: not recorded
            await sensor.drain()
            await asyncio.sleep(0.1)
            info = await client.start_session(StartCommand(sid, 1, "open-loop", "circle"))
            kinds = []
            async with asyncio.timeout(5):
                while len(kinds) < 2:
                    m = await robot.recv()
                    if isinstance(m, p.SessionEvent):
                        kinds.append(m.kind)
            for i in range(3):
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
            await asyncio.sleep(0.1)
            await client.emergency_stop(sid)
            estop = await asyncio.wait_for(robot.recv(), 5)
            await client.stop_session(sid)
            async with asyncio.timeout(10):
                while recorder.current is not None:
                    await asyncio.sleep(0.02)
            rec.cancel()
            for t in links:
                t.cancel()
            return info, kinds, estop, recorder.sessions

    info, kinds, estop, sessions = asyncio.run(go())
    assert info["path"] == "circle" and info["relay"].startswith("ws://127.0.0.1:")
    assert kinds == ["session_start", "trial_start"]
    assert isinstance(estop, p.Estop)
    assert sessions == [sid]
    with factory() as db:
        n = db.scalar(select(func.count()).select_from(EmgChunk).where(EmgChunk.session_id == sid))
        events = db.scalars(
            select(SessionEvent.kind)
            .where(SessionEvent.session_id == sid)
            .order_by(SessionEvent.id)
        ).all()
    engine.dispose()
    assert n == 3
    assert events == ["session_start", "trial_start", "trial_end", "session_end"]


def test_unreachable_or_refused_station(live_settings):
    async def go():
        with pytest.raises(StationUnavailableError, match="unreachable"):
            await LiveStationClient("ws://127.0.0.1:9", TOKEN, timeout_s=0.5).stop_session(1)
        async with Relay(live_settings).running() as relay:
            with pytest.raises(StationUnavailableError, match="refused"):
                await LiveStationClient(relay.url, "wrong").stop_session(1)

    asyncio.run(go())
