"""Robot process wrapper over real sockets, tried as a clinic would break it: the arm follows
intents only during a pass, after the robot brought the handle to the pass's start; a lost
host or station recorder holds it at rest; a latched stop outlives a new session and only
its own reset clears it, without motion; a move is its own, refused, command."""

from __future__ import annotations

import asyncio
import itertools
import math

import numpy as np
import pytest

from myoreach import protocol as p
from myoreach.live.peer import Peer
from myoreach.live.relay import Relay
from myoreach.live.robot_service import (
    START_REFUSED,
    STATION_RECORDER_NAME,
    SUBSCRIPTIONS,
    RobotService,
)
from myoreach_sim.station import MOVE_SPEED

from .conftest import TOKEN

pytestmark = pytest.mark.slow


async def latest_state(peer: Peer, timeout: float = 5.0) -> p.RobotState:
    """The newest robot state waiting in ``peer``'s inbox (waits for one if none)."""
    state = None
    async with asyncio.timeout(timeout):
        while state is None or (m := peer.recv_nowait()) is not None:
            if state is None:
                m = await peer.recv()
            if isinstance(m, p.RobotState):
                state = m
    return state


async def state_where(peer: Peer, pred, timeout: float = 10.0) -> tuple[p.RobotState, list]:
    """The first robot state ``pred`` accepts, and every state seen before it."""
    seen = []
    async with asyncio.timeout(timeout):
        while True:
            m = await peer.recv()
            if isinstance(m, p.RobotState):
                seen.append(m)
                if pred(m):
                    return m, seen


async def refusal(peer: Peer, command: str, timeout: float = 5.0) -> p.CommandRefused:
    async with asyncio.timeout(timeout):
        while True:
            m = await peer.recv()
            if isinstance(m, p.CommandRefused) and m.command == command:
                return m


async def push(host: Peer, cls: int = 3, n: int = 24) -> None:
    for _ in range(n):
        host.publish(p.Intent(cls=cls, probabilities=[], intensity=0.5))
        await asyncio.sleep(0.025)


class Station:
    """A relay, the robot service and the peers a test plays (host, conductor, dashboard)."""

    def __init__(self, relay: Relay, station: object, tg: asyncio.TaskGroup) -> None:
        self.robot = Peer(relay.url, "robot", TOKEN, subscribe=SUBSCRIPTIONS, timeout_s=1.0)
        self.host = Peer(relay.url, "host", TOKEN, timeout_s=1.0, reconnect=False)
        # plays the station recorder's session service (role recorder, its name)
        self.conductor = Peer(relay.url, "recorder", TOKEN, name=STATION_RECORDER_NAME,
                              subscribe=["session.event"], timeout_s=1.0,
                              reconnect=False)  # fmt: skip
        self.dash = Peer(relay.url, "dashboard", TOKEN, subscribe=["robot.state"],
                         timeout_s=1.0)  # fmt: skip
        self.api = Peer(relay.url, "api", TOKEN, subscribe=["session.event"], timeout_s=1.0)
        self.tasks = {
            name: tg.create_task(peer.run())
            for name, peer in (("robot", self.robot), ("host", self.host),
                               ("conductor", self.conductor), ("dash", self.dash),
                               ("api", self.api))
        }  # fmt: skip
        self.service = RobotService(self.robot, station)  # type: ignore[arg-type]
        self.tasks["service"] = tg.create_task(self.service.run())

    async def ready(self) -> None:
        for peer in (self.robot, self.host, self.conductor, self.dash, self.api):
            await peer.wait_connected()

    def start(self, sid: int, mode: str = "open-loop") -> None:
        self.conductor.publish(p.SessionStart(session_id=sid, patient_id=1, mode=mode,
                                              path="circle"))  # fmt: skip

    def trial(self, sid: int, index: int, xy: tuple[float, float]) -> None:
        self.conductor.publish(p.TrialStart(session_id=sid, index=index, path="circle",
                                            start_x=xy[0], start_y=xy[1]))  # fmt: skip

    async def begin_pass(self, sid: int) -> p.RobotState:
        """Start session ``sid`` and its pass 0 where the handle is; the state once the pass
        runs."""
        start = await latest_state(self.dash)
        self.start(sid)
        self.trial(sid, 0, (start.x, start.y))
        running, _ = await state_where(self.dash, lambda m: m.trial == 0)
        return running

    def stop(self) -> None:
        for t in self.tasks.values():
            t.cancel()


def test_intents_move_the_arm_only_during_a_pass_and_a_lost_host_holds_it(live_settings):
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            start = await latest_state(st.dash)
            await push(st.host, n=16)  # no session, no pass: the classifier moves nothing
            idle = await latest_state(st.dash)
            st.start(5)
            await asyncio.sleep(0.2)
            target = (start.x + 0.05, start.y)
            st.trial(5, 0, target)
            at_start, moving_states = await state_where(st.dash, lambda m: m.trial == 0)
            await push(st.host, n=32)  # right (+x, class 3) for 0.8 s at the host's 40 Hz
            pushed = await latest_state(st.dash)
            st.tasks["host"].cancel()  # the host process dies
            t_lost = p.now()
            rest, _ = await state_where(
                st.dash, lambda m: m.t_mono > t_lost and math.hypot(m.vx, m.vy) < 1e-3
            )
            rest_after_s = rest.t_mono - t_lost
            held = await latest_state(st.dash)
            st.dash.publish(p.Estop(reason="test"))
            stopped, _ = await state_where(st.dash, lambda m: m.estopped)
            st.stop()
            return start, idle, at_start, moving_states, pushed, rest_after_s, held, stopped, \
                st.service.counters

    start, idle, at_start, moving, pushed, rest_after_s, held, stopped, c = asyncio.run(go())
    assert abs(idle.x - start.x) < 1e-3 and idle.intent_cls == 0
    assert c.intents_outside_pass >= 16
    # the robot brought the handle to the pass's start at its homing speed, then took the pass
    assert any(m.moving_to_start for m in moving)
    assert max(math.hypot(m.vx, m.vy) for m in moving) <= 1.05 * MOVE_SPEED
    assert abs(at_start.x - (start.x + 0.05)) < 2e-3 and not at_start.moving_to_start
    assert pushed.x > at_start.x + 0.003  # moved right
    assert abs(pushed.y - at_start.y) < 0.5 * (pushed.x - at_start.x)
    assert pushed.intent_cls == 3 and pushed.intent_seq >= 0
    assert c.host_lost == 1
    assert rest_after_s <= 0.3  # at rest within 0.3 s of the host's death
    assert held.held and held.trial == -1 and held.intent_cls == 0
    assert stopped.estopped


def test_an_intent_computed_from_old_emg_is_rest_however_fresh_the_decision(live_settings):
    """A host that fell behind publishes decisions now about EMG the sensor sent long ago: the
    robot ages an intent from the older of its two stamps, so those move nothing."""
    from myoreach_sim.station import RobotStation

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, RobotStation(), tg)
            await st.ready()
            running = await st.begin_pass(7)
            for _ in range(24):  # 0.6 s of "right" about EMG sent 0.3 s before each decision
                st.host.publish(p.Intent(cls=3, probabilities=[], intensity=0.5,
                                         stamps={"emg_sent": p.now() - 0.3}))  # fmt: skip
                await asyncio.sleep(0.025)
            old = await latest_state(st.dash)
            stale = st.service.counters.intents_stale
            for _ in range(24):  # the same decisions about EMG sent 20 ms before
                st.host.publish(p.Intent(cls=3, probabilities=[], intensity=0.5,
                                         stamps={"emg_sent": p.now() - 0.02}))  # fmt: skip
                await asyncio.sleep(0.025)
            fresh = await latest_state(st.dash)
            c = st.service.counters
            st.stop()
            return running, old, stale, fresh, c

    running, old, stale, fresh, c = asyncio.run(go())
    assert abs(old.x - running.x) < 1e-3 and old.intent_cls == 0  # not moved
    assert stale == 24  # every one counted as stale
    assert fresh.x > old.x + 0.003 and fresh.intent_cls == 3  # the fresh ones move it
    assert c.intents_stale == 24 and c.intents_applied >= 20


def test_a_lost_station_recorder_holds_the_arm_until_the_next_session(live_settings):
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            await st.begin_pass(6)
            await push(st.host, n=8)
            st.tasks["conductor"].cancel()  # the recorder (the session service) dies
            held, _ = await state_where(st.dash, lambda m: bool(m.held))
            await push(st.host, n=16)  # the classifier keeps pushing: nothing moves
            still = await latest_state(st.dash)
            st.dash.publish(p.MoveTo(x=still.x + 0.03, y=still.y, by="dr.a"))
            refused = await refusal(st.api, "move_to")
            # the restarted recorder closes the session: the arm stays held after it
            back = Peer(relay.url, "recorder", TOKEN, name=STATION_RECORDER_NAME,
                        timeout_s=1.0, reconnect=False)  # fmt: skip
            st.tasks["back"] = tg.create_task(back.run())
            await back.wait_connected()
            back.publish(p.SessionEnd(session_id=6, status="interrupted", reason="test"))
            await asyncio.sleep(0.5)
            after_end = await latest_state(st.dash)
            st.dash.publish(p.MoveTo(x=still.x + 0.03, y=still.y, by="dr.a"))  # now it may
            moved, _ = await state_where(st.dash, lambda m: m.x > still.x + 0.02 and not m.held)
            st.stop()
            return held, still, refused, after_end, moved

    held, still, refused, after_end, moved = asyncio.run(go())
    assert "recorder" in held.held and held.trial == -1
    assert math.hypot(still.vx, still.vy) < 1e-3 and still.held
    assert "held" in refused.reason  # not a move that silently does nothing
    assert after_end.held and math.hypot(after_end.vx, after_end.vy) < 1e-3
    assert abs(after_end.x - still.x) < 1e-3
    assert not moved.held  # the clinician's move after the session ends the hold


def test_a_new_session_does_not_clear_a_latched_stop_only_a_reset_does(live_settings):
    """ISO 13850: while the e-stop is latched a session start, a pass and a move are refused
    and the arm stays stopped; ``estop_reset`` clears the stop without moving the arm or
    restarting its clock; then a pass moves it again. A force spike latches a protective
    stop that behaves the same."""
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            st.dash.publish(p.Estop(reason="test"))
            await state_where(st.dash, lambda m: m.estopped)
            st.start(9)
            refused = await refusal(st.api, "session_start")
            st.api.publish(p.MoveTo(x=0.05, y=-0.525, by="test"))
            refused_move = await refusal(st.api, "move_to")
            await push(st.host)  # the patient pushes: nothing moves
            latched = await latest_state(st.dash)
            st.api.publish(p.EstopReset(by="test"))
            cleared, _ = await state_where(st.dash, lambda m: not m.estopped)
            st.start(10)
            st.trial(10, 0, (cleared.x, cleared.y))
            await state_where(st.dash, lambda m: m.trial == 0)
            await push(st.host)
            moving = await latest_state(st.dash)
            st.api.publish(p.MoveTo(x=0.0, y=-0.525, by="test"))  # a move during a pass
            refused_busy = await refusal(st.api, "move_to")
            # a force spike on the handle latches a protective stop: reported, and it too
            # survives a new session
            station.apply_external_force(np.array([60.0, 0.0, 0.0]), 0.05)
            await push(st.host, n=12)
            force_stop, _ = await state_where(st.dash, lambda m: m.protective_stop)
            st.start(11)
            refused_force = await refusal(st.api, "session_start")
            st.api.publish(p.EstopReset(by="test"))
            force_cleared, _ = await state_where(st.dash, lambda m: not m.protective_stop)
            st.stop()
            return refused, refused_move, latched, cleared, moving, refused_busy, (
                force_stop, refused_force, force_cleared)  # fmt: skip

    refused, refused_move, latched, cleared, moving, refused_busy, force = asyncio.run(go())
    assert refused.session_id == 9 and refused.reason == START_REFUSED
    assert "latched" in refused_move.reason
    assert latched.estopped and latched.intent_cls == 0 and abs(latched.vx) < 1e-3
    assert not cleared.estopped and not cleared.protective_stop
    assert abs(cleared.x - latched.x) < 1e-4 and abs(cleared.y - latched.y) < 1e-4  # no motion
    assert cleared.t_sim > latched.t_sim  # nor a clock restart
    assert moving.x > cleared.x + 0.003 and moving.intent_cls == 3
    assert "pass" in refused_busy.reason
    force_stop, refused_force, force_cleared = force
    assert force_stop.protective_stop and not force_stop.estopped
    assert refused_force.session_id == 11
    assert not force_cleared.protective_stop


def test_session_start_switches_the_mode_once_at_rest_and_the_clock_never_restarts(
    live_settings,
):
    from myoreach_sim.station import RobotStation

    station = RobotStation()  # open loop

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            before = await latest_state(st.dash)
            st.start(7, mode="closed-loop")
            after, _ = await state_where(st.dash, lambda m: m.mode == "closed-loop")
            st.trial(7, 0, (before.x + 0.1, before.y))  # a 0.1 m move to the start
            at_start, states = await state_where(st.dash, lambda m: m.trial == 0)
            st.conductor.publish(p.TrialEnd(session_id=7, index=0, status="completed"))
            ended, _ = await state_where(st.dash, lambda m: m.trial == -1)
            st.conductor.publish(p.SessionEnd(session_id=7, status="completed"))
            stats = None
            async with asyncio.timeout(5):
                while stats is None:
                    m = await st.api.recv()
                    if isinstance(m, p.PeerStats) and m.role == "robot":
                        stats = m
            st.stop()
            return before, after, at_start, states, ended, stats

    before, after, at_start, states, ended, stats = asyncio.run(go())
    assert before.mode == "open-loop" and after.mode == "closed-loop"
    t = [m.t_sim for m in states]
    assert all(b > a for a, b in itertools.pairwise(t))  # one clock, never restarted
    assert all(abs((m.t_state - m.t_sim) - (states[0].t_state - states[0].t_sim)) < 1e-9
               for m in states)  # fmt: skip
    assert abs(at_start.x - (before.x + 0.1)) < 2e-3
    assert ended.trial == -1
    assert stats.session_id == 7 and "intents_applied" in stats.counters


def test_the_arm_rests_within_0_3_s_when_the_relay_dies(live_settings):
    """Nobody can watch through a dead relay: the station's own state is sampled here, in
    the robot's process, while the relay goes away mid-pass."""
    import time

    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        relay = Relay(live_settings)
        async with relay.running(), asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            await st.begin_pass(12)
            pushing = tg.create_task(push(st.host, n=400))
            await asyncio.sleep(1.0)
            assert station.state().speed > 0.02  # moving when the relay dies
            t0 = time.monotonic()
            await relay.stop()
            rest_after = None
            while time.monotonic() - t0 < 2.0:
                if rest_after is None and station.state().speed < 1e-3:
                    rest_after = time.monotonic() - t0
                await asyncio.sleep(0.005)
            pushing.cancel()
            held = st.service.held
            st.stop()
            return rest_after, held

    rest_after, held = asyncio.run(go())
    assert rest_after is not None and rest_after <= 0.3, rest_after
    assert "relay" in held


def test_a_robot_process_that_lost_the_cpu_skips_the_time_instead_of_replaying_it(
    live_settings,
):
    """The robot's event loop is frozen for 1 s mid-pass (what a busy machine or a stopped
    process does to it). It does not then simulate that second in one burst, which would
    starve its own loop (no state published, intents queued for seconds): it skips it, and
    the arm, whose intent aged past the deadline meanwhile, is at rest."""
    import time

    from myoreach.live.robot_service import MAX_CATCH_UP_S
    from myoreach_sim.station import RobotStation

    station = RobotStation()

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, station, tg)
            await st.ready()
            await st.begin_pass(21)
            await push(st.host, n=20)
            assert station.state().speed > 0.02
            steps = station._n_steps
            time.sleep(1.0)  # the whole process (its event loop) gets no CPU for 1 s
            after, _ = await state_where(st.dash, lambda m: m.t_state > time.monotonic() - 0.2)
            lag = st.service.station_time(time.monotonic()) - station.t
            simulated = (station._n_steps - steps) * 0.002
            counters = st.service.counters
            st.stop()
            return after, lag, simulated, counters

    after, lag, simulated, counters = asyncio.run(go())
    assert counters.overruns >= 1 and counters.skipped_s >= 1.0 - 2 * MAX_CATCH_UP_S
    assert simulated < 1.0  # the frozen second was not replayed step by step
    assert lag < 0.5  # the clock is back with real time
    assert after.intent_cls == 0 and math.hypot(after.vx, after.vy) < 0.05


def test_the_patients_hand_stops_pushing_at_the_paths_end_and_the_arm_comes_to_rest(
    live_settings,
):
    """Closed loop, the classifier saying rest: the simulated hand alone pushes the compliant
    arm along the pass's path. At its end the patient stops; pushing on toward the end point
    made the hand and the arm circle round it at ~1 cm/s for the rest of a fixed-duration
    pass."""
    from myoreach.tasks import get_path
    from myoreach_sim.station import RobotStation

    path = get_path("sine2")  # the shortest path, 0.585 m
    start, end = path.points[0], path.points[-1]

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, RobotStation(), tg)
            await st.ready()
            st.start(9, mode="closed-loop")
            await state_where(st.dash, lambda m: m.mode == "closed-loop")
            x0, y0 = float(start[0]), float(start[1])
            st.conductor.publish(p.TrialStart(session_id=9, index=0, path="sine2",
                                              start_x=x0, start_y=y0))  # fmt: skip
            await state_where(st.dash, lambda m: m.trial == 0, timeout=30)

            async def rest_intents() -> None:  # a fresh "rest" keeps the arm compliant
                while True:
                    st.host.publish(p.Intent(cls=0, probabilities=[], intensity=0.0))
                    await asyncio.sleep(0.025)

            st.tasks["rest"] = tg.create_task(rest_intents())
            near_end = lambda m: math.hypot(m.x - end[0], m.y - end[1]) < 0.01  # noqa: E731
            arrived, moving = await state_where(st.dash, near_end, timeout=60)
            t_arrived = arrived.t_sim
            _, after = await state_where(st.dash, lambda m: m.t_sim > t_arrived + 3.0)
            st.stop()
            return moving, after

    moving, after = asyncio.run(go())
    assert max(math.hypot(m.vx, m.vy) for m in moving) > 0.02  # the hand did move the arm
    settled = [m for m in after if m.t_sim > after[0].t_sim + 1.0]
    assert len(settled) > 10
    # at rest where the path ends: no circling round the end point
    assert max(math.hypot(m.vx, m.vy) for m in settled) < 2e-3
    assert max(math.hypot(m.x - end[0], m.y - end[1]) for m in settled) < 0.015


def test_a_pass_runs_with_its_guidance_and_speed_and_nothing_outside_their_range(live_settings):
    """The pass's path guidance holds the handle near the circle against a push straight off
    it; the robot reports the settings while the pass runs and the paper's after it; a pass
    asked with guidance 5 never reaches the robot (the relay refuses the frame)."""
    from myoreach.tasks import get_path
    from myoreach_sim.station import RobotStation

    top = get_path("circle").start  # the circle's forward point: "forward" leaves the path

    async def go():
        async with Relay(live_settings).running() as relay, asyncio.TaskGroup() as tg:
            st = Station(relay, RobotStation(), tg)
            await st.ready()
            st.start(30)
            await asyncio.sleep(0.2)
            st.conductor.publish(p.TrialStart(session_id=30, index=0, path="circle",
                                              start_x=float(top[0]), start_y=float(top[1]),
                                              guidance=1.0, speed=0.8))  # fmt: skip
            running, _ = await state_where(st.dash, lambda m: m.trial == 0)
            await push(st.host, cls=1, n=48)  # forward, off the path, for 1.2 s
            guided = await latest_state(st.dash)
            st.conductor.publish(p.TrialEnd(session_id=30, index=0, status="completed"))
            after, _ = await state_where(st.dash, lambda m: m.trial == -1)
            rejected = relay.counters.frames_rejected
            bad = p.TrialStart(session_id=30, index=1, path="circle", start_x=float(top[0]),
                               start_y=float(top[1]), guidance=5.0)  # not validated here
            st.conductor.publish(bad)
            await asyncio.sleep(1.0)
            later, _seen = await state_where(st.dash, lambda m: True)
            rejected = relay.counters.frames_rejected - rejected
            st.conductor.publish(p.TrialStart(session_id=30, index=1, path="circle",
                                              start_x=float(top[0]), start_y=float(top[1])))
            free_start, _ = await state_where(st.dash, lambda m: m.trial == 1)
            await push(st.host, cls=1, n=48)  # the same push without guidance
            free = await latest_state(st.dash)
            st.stop()
            return running, guided, after, rejected, later, free_start, free

    running, guided, after, rejected, later, free_start, free = asyncio.run(go())
    assert (running.guidance, running.speed) == (1.0, 0.8)
    assert (after.guidance, after.speed) == (0.0, 1.0)  # the paper's between passes
    off_guided = guided.y - float(top[1])
    off_free = free.y - free_start.y
    # the 3.2 N intent balances the 400 N/m spring 8 mm off the path
    assert 0.002 < off_guided < 0.0095, off_guided
    assert off_free > 3 * off_guided and off_free > 0.04, (off_free, off_guided)
    assert rejected == 1 and later.trial == -1  # the bad pass never started
