"""Robot process wrapper over real sockets: intents move the arm, a lost host means rest, a
latched stop outlives a new session and only a reset clears it."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from myoreach.live import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.robot_service import SUBSCRIPTIONS, RobotService

from .conftest import TOKEN


async def latest_state(peer: Peer, timeout: float = 5.0) -> p.RobotState:
    state = None
    async with asyncio.timeout(timeout):
        while state is None or (m := peer.recv_nowait()) is not None:
            if state is None:
                m = await peer.recv()
            if isinstance(m, p.RobotState):
                state = m
    return state


@pytest.mark.slow
def test_intents_move_the_robot_and_lost_host_is_rest(live_settings):
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6)
            host = Peer(relay.url, "host", TOKEN, timeout_s=0.6, reconnect=False)
            dash = Peer(relay.url, "dashboard", TOKEN, subscribe=["robot.state"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (robot, dash)]
            host_link = tg.create_task(host.run())
            for x in (robot, host, dash):
                await x.wait_connected()
            service = RobotService(robot, station)
            serving = tg.create_task(service.run())
            start = await latest_state(dash)
            # push right (+x, class 3) for 0.8 s at the host's 40 Hz
            for _ in range(32):
                host.publish(p.Intent(cls=3, probabilities=[], intensity=0.5))
                await asyncio.sleep(0.025)
            moving = await latest_state(dash)
            host_link.cancel()  # the host process dies
            await asyncio.sleep(0.5)
            after = await latest_state(dash)
            dash.publish(p.Estop(reason="test"))
            await asyncio.sleep(0.2)
            stopped = await latest_state(dash)
            for t in [*links, serving]:
                t.cancel()
            return start, moving, after, stopped, service.counters

    start, moving, after, stopped, c = asyncio.run(go())
    assert moving.x > start.x + 0.003  # moved right
    assert abs(moving.y - start.y) < 0.5 * (moving.x - start.x)
    assert moving.intent_cls == 3 and moving.intent_seq >= 0
    assert c.intents_received == 32 and c.intents_applied >= 30
    assert c.host_lost == 1
    assert after.intent_cls == 0  # rest once the host is gone
    assert abs(after.vx) < 0.01
    assert stopped.estopped


@pytest.mark.slow
def test_session_start_switches_the_training_mode_at_rest(live_settings):
    import json

    from myoreach_sim.station import RobotStation

    station = RobotStation()  # open loop

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6)
            api = Peer(relay.url, "api", TOKEN, subscribe=["session.event"], timeout_s=0.6)
            dash = Peer(relay.url, "dashboard", TOKEN, subscribe=["robot.state"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (robot, api, dash)]
            for x in (robot, api, dash):
                await x.wait_connected()
            serving = tg.create_task(RobotService(robot, station).run())
            before = await latest_state(dash)
            detail = json.dumps({"mode": "closed-loop", "path": "circle", "patient_id": 1})
            api.publish(p.SessionEvent(session_id=7, kind="session_start", detail=detail))
            api.publish(p.SessionEvent(session_id=7, kind="trial_start", detail="0:circle"))
            await asyncio.sleep(0.3)
            after = await latest_state(dash)
            bogus = json.dumps({"mode": "sideways"})
            api.publish(p.SessionEvent(session_id=8, kind="session_start", detail=bogus))
            refused = None
            async with asyncio.timeout(5):
                while refused is None:
                    m = await api.recv()
                    if isinstance(m, p.SessionEvent) and m.kind == "mode_refused":
                        refused = m
            still = await latest_state(dash)
            for t in [*links, serving]:
                t.cancel()
            return before, after, refused, still

    before, after, refused, still = asyncio.run(go())
    assert before.mode == "open-loop"
    assert after.mode == "closed-loop"
    assert refused.session_id == 8 and "mode must be" in refused.detail
    assert still.mode == "closed-loop"  # a refused mode changes nothing


@pytest.mark.slow
def test_a_new_session_does_not_clear_a_latched_stop_only_a_reset_does(live_settings):
    """ISO 13850: a session_start while the e-stop is latched is refused and the arm stays
    stopped; ``estop_reset`` clears the stop without moving the arm; intents move it again."""
    import json

    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def refusal(api: Peer) -> p.SessionEvent:
        async with asyncio.timeout(5):
            while True:
                m = await api.recv()
                if isinstance(m, p.SessionEvent) and m.kind == "start_refused":
                    return m

    async def push_right(host: Peer, n: int = 24) -> None:
        for _ in range(n):
            host.publish(p.Intent(cls=3, probabilities=[], intensity=0.5))
            await asyncio.sleep(0.025)

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=0.6)
            host = Peer(relay.url, "host", TOKEN, timeout_s=0.6)
            api = Peer(relay.url, "api", TOKEN, subscribe=["session.event"], timeout_s=0.6)
            dash = Peer(relay.url, "dashboard", TOKEN, subscribe=["robot.state"], timeout_s=0.6)
            links = [tg.create_task(x.run()) for x in (robot, host, api, dash)]
            for x in (robot, host, api, dash):
                await x.wait_connected()
            serving = tg.create_task(RobotService(robot, station).run())
            dash.publish(p.Estop(reason="test"))
            await asyncio.sleep(0.2)
            detail = json.dumps({"mode": "open-loop", "path": "circle", "patient_id": 1})
            api.publish(p.SessionEvent(session_id=9, kind="session_start", detail=detail))
            refused = await refusal(api)
            await push_right(host)  # the patient pushes: nothing moves
            latched = await latest_state(dash)
            api.publish(p.SessionEvent(session_id=0, kind="estop_reset", detail="{}"))
            await asyncio.sleep(0.2)
            cleared = await latest_state(dash)
            api.publish(p.SessionEvent(session_id=10, kind="session_start", detail=detail))
            await push_right(host)
            moving = await latest_state(dash)
            again = api.recv_nowait()
            while again is not None and not (
                isinstance(again, p.SessionEvent) and again.kind == "start_refused"
            ):
                again = api.recv_nowait()
            # a force spike on the handle latches a protective stop: reported, and it too
            # survives a new session
            station.apply_external_force(np.array([60.0, 0.0, 0.0]), 0.05)
            await push_right(host, 12)
            force_stop = await latest_state(dash)
            api.publish(p.SessionEvent(session_id=11, kind="session_start", detail=detail))
            refused_force = await refusal(api)
            api.publish(p.SessionEvent(session_id=0, kind="estop_reset", detail="{}"))
            await asyncio.sleep(0.2)
            force_cleared = await latest_state(dash)
            for t in [*links, serving]:
                t.cancel()
            return refused, latched, cleared, moving, again, (force_stop, refused_force,
                                                               force_cleared)  # fmt: skip

    refused, latched, cleared, moving, again, force = asyncio.run(go())
    assert refused.session_id == 9 and "latched" in refused.detail
    assert latched.estopped and latched.intent_cls == 0 and abs(latched.vx) < 1e-3
    assert not cleared.estopped and not cleared.protective_stop
    assert abs(cleared.x - latched.x) < 1e-4 and abs(cleared.y - latched.y) < 1e-4  # no motion
    assert cleared.t_sim > latched.t_sim  # nor a clock restart
    assert moving.x > cleared.x + 0.003 and moving.intent_cls == 3
    assert again is None  # the second session_start was accepted
    force_stop, refused_force, force_cleared = force
    assert force_stop.protective_stop and not force_stop.estopped
    assert refused_force.session_id == 11
    assert not force_cleared.protective_stop
