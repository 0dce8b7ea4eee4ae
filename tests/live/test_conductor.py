"""The session service's decisions, message by message (the recorder's tests run it over a
real relay and database): how every pass and every session ends, and why."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest

from myoreach import protocol as p
from myoreach.live.conductor import HOST_READY_S, START_WAIT_S, SessionConductor
from myoreach.services.sessions import PassOutcome, score_pass
from myoreach.tasks import get_path


class MemoryStore:
    """Keeps what the conductor stores; scores passes with the services' own rule."""

    def __init__(self) -> None:
        self.passes: dict[int, tuple[str, str, dict | None]] = {}
        self.begun: list[int] = []
        self.assistance: list[tuple[float, float, str]] = []
        self.finished: list[tuple[str, str]] = []

    async def begin_pass(self, session_id, index, path, t_start, assistance, note):
        self.begun.append(index)
        self.assistance.append((assistance.guidance, assistance.speed, note))

    async def end_pass(self, session_id, index, status, t_end, reason, trajectory):
        metrics = score_pass(trajectory[0], np.asarray(trajectory[1]).reshape(-1, 2),
                             get_path("circle"))  # fmt: skip
        self.passes[index] = (status, reason, metrics)
        return PassOutcome(index, status, metrics)

    async def finish(self, session_id, status, reason):
        self.finished.append((status, reason))


class Clock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


def make(passes=2, duration=0.0, timeout=120.0, host=True, assistance=None):
    plan = p.SessionStart(session_id=3, patient_id=1, mode="open-loop", path="circle",
                          passes=passes, pass_duration_s=duration, pass_timeout_s=timeout,
                          t_mono=1000.0,
                          assistance=assistance or p.Assistance())  # fmt: skip
    out: list[p.Message] = []
    clock = Clock()
    store = MemoryStore()
    cond = SessionConductor(plan, store, out.append, lambda: host, clock=clock)
    return cond, store, out, clock


def state(xy, trial, t, **kw) -> p.RobotState:
    return p.RobotState(x=float(xy[0]), y=float(xy[1]), trial=trial, t_state=t, **kw)


async def walk(cond, trial, t0, fraction=1.0, step=0.004, paused=False, offset=0.0):
    """The robot reports pass ``trial`` along the circle (``fraction`` of it) at 60 Hz,
    ``offset`` [m] outside it."""
    path = get_path("circle")
    arc = np.arange(0.0, fraction * path.length, step)
    centre = path.points.mean(axis=0)
    t = t0
    for a in arc:
        xy = np.array([np.interp(a, path.arc, path.points[:, 0]),
                       np.interp(a, path.arc, path.points[:, 1])])  # fmt: skip
        xy = centre + (xy - centre) * (1.0 + offset / 0.1)
        t += 1 / 60
        await cond.on_robot_state(state(xy, trial, t, paused=paused))
    return t


def kinds(out):
    return [type(m).__name__ for m in out]


def test_passes_follow_each_other_and_end_completed():
    async def go():
        cond, store, out, _clock = make(passes=2)
        await cond.start()
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        assert isinstance(out[-1], p.TrialStart) and out[-1].index == 0
        start = get_path("circle").start
        assert (out[-1].start_x, out[-1].start_y) == pytest.approx(tuple(start))
        await cond.on_robot_state(state(start, -1, 1000.5))  # still moving to the start
        assert cond.state().trial_status == "moving to the start"
        t = await walk(cond, 0, 1001.0)
        t = await walk(cond, 1, t + 1.0)
        return cond, store, out

    cond, store, out = asyncio.run(go())
    assert kinds(out) == ["TrialStart", "TrialEnd", "TrialResult", "TrialStart", "TrialEnd",
                          "TrialResult", "SessionEnd"]  # fmt: skip
    assert [store.passes[i][0] for i in (0, 1)] == ["completed", "completed"]
    assert store.finished == [("completed", "")]
    result = out[2]
    assert isinstance(result, p.TrialResult) and result.metrics == store.passes[0][2]
    assert cond.state().status == "completed" and cond.completed == 2


def test_a_pass_that_does_not_finish_stops_at_its_timeout_pauses_excluded():
    async def go():
        cond, store, _out, _ = make(passes=1, timeout=2.0)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        start = get_path("circle").start
        t = 1001.0
        for k in range(600):  # 10 s paused: the pass's clock does not run
            await cond.on_robot_state(state(start, 0, t + k / 60, paused=True))
        assert cond.active
        t += 10.0
        for k in range(180):  # 3 s running, the handle does not move
            await cond.on_robot_state(state(start, 0, t + k / 60))
        return store

    store = asyncio.run(go())
    status, reason, metrics = store.passes[0]
    assert (status, reason) == ("stopped", "timeout") and metrics is None  # never moved
    assert store.finished == [("completed", "")]  # every planned pass ran


def test_an_adaptive_session_sets_each_pass_from_the_error_of_the_last():
    adaptive = p.Assistance(adaptive=True, guidance=0.5, guidance_min=0.1, speed=1.0,
                            speed_max=1.2)  # fmt: skip

    async def go():
        cond, store, out, _ = make(passes=4, timeout=2.0, assistance=adaptive)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        t = await walk(cond, 0, 1001.0, step=0.008)  # on the path: error 0, in 1.3 s
        states = [cond.state()]
        t = await walk(cond, 1, t + 1.0, step=0.008, offset=0.008)  # 8 mm outside it
        states.append(cond.state())
        start = get_path("circle").start
        for k in range(180):  # pass 2 does not move: it times out after 2 s
            await cond.on_robot_state(state(start, 2, t + 1.0 + k / 60))
        await walk(cond, 3, t + 5.0, step=0.008)
        return cond, store, out, states

    _cond, store, out, states = asyncio.run(go())
    starts = [m for m in out if isinstance(m, p.TrialStart)]
    # g' = 0.7 g + 0.03/mm e; speed +0.1 at e <= 5 mm, kept up to 10 mm, -0.1 after a timeout
    expected = [(0.5, 1.0), (0.35, 1.1), (0.35 * 0.7 + 0.03 * 8.0, 1.1),
                (0.485 * 0.7 + 0.3, 1.0)]  # fmt: skip
    got = [(m.guidance, m.speed) for m in starts]
    assert np.allclose(got, expected, atol=2e-3), got
    assert [(g, s) for g, s, _ in store.assistance] == [(m.guidance, m.speed) for m in starts]
    notes = [n for _, _, n in store.assistance]
    assert notes[0] == "" and [m.note for m in starts] == notes
    assert notes[1].startswith("error 0.0 mm <= 5 mm: guidance 0.50 -> 0.35, speed 1.00 -> 1.10")
    assert notes[3].startswith("the pass was not completed: guidance 0.48 -> 0.64")
    assert store.passes[2][:2] == ("stopped", "timeout")
    assert states[0].adaptive and (states[0].guidance, states[0].speed) == (0.35, 1.1)
    assert states[1].guidance == pytest.approx(0.485, abs=2e-3)


def test_a_fixed_session_keeps_its_assistance_in_every_pass():
    async def go():
        fixed = p.Assistance(guidance=0.3, speed=0.8)
        cond, store, out, _ = make(passes=2, assistance=fixed)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        t = await walk(cond, 0, 1001.0, offset=0.009)
        await walk(cond, 1, t + 1.0)
        return out, store

    out, store = asyncio.run(go())
    starts = [m for m in out if isinstance(m, p.TrialStart)]
    assert [(m.guidance, m.speed, m.note) for m in starts] == [(0.3, 0.8, "")] * 2
    assert store.assistance == [(0.3, 0.8, "")] * 2


def test_a_fixed_duration_pass_ends_completed_after_its_time():
    async def go():
        cond, store, _out, _ = make(passes=1, duration=1.0)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        await walk(cond, 0, 1001.0, fraction=0.5)
        return cond, store

    cond, store = asyncio.run(go())
    assert store.passes[0][0] == "completed" and not cond.active
    assert store.passes[0][2]["duration"] == pytest.approx(1.0, abs=0.05)


@pytest.mark.parametrize(
    ("event", "session_status", "pass_status", "reason"),
    [
        ("stop", "stopped", "stopped", "stopped by dr_ada"),
        ("estop", "emergency_stopped", "interrupted", "dashboard"),
        ("estop_unconfirmed", "emergency_stopped", "interrupted", "dashboard"),
        ("protective", "interrupted", "interrupted", "protective stop"),
        ("held", "interrupted", "interrupted", "the host"),
        ("host_lost", "interrupted", "interrupted", "the host (host) was lost"),
        ("sensor_lost", "interrupted", "interrupted", "the sensor (virtual) was lost"),
    ],
)
def test_how_a_session_ends_mid_pass(event, session_status, pass_status, reason):
    async def go():
        cond, store, out, clock = make(passes=3)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        t = await walk(cond, 0, 1001.0, fraction=0.4)
        start = get_path("circle").start
        if event == "stop":
            await cond.on_stop("dr_ada", t)
        elif event == "estop":  # the session ends when the robot reports the latched stop
            await cond.on_estop("dashboard emergency stop", t)
            await cond.on_robot_state(state(start, -1, t + 0.05))
            assert cond.active
            await cond.on_robot_state(state(start, -1, t + 0.1, estopped=True))
        elif event == "estop_unconfirmed":  # or at the latest ESTOP_CONFIRM_S later
            await cond.on_estop("dashboard emergency stop", t)
            await cond.tick()
            assert cond.active
            clock.t += 0.6
            await cond.tick()
        elif event == "protective":
            await cond.on_robot_state(state(start, 0, t, protective_stop=True))
        elif event == "held":
            # the hold of an earlier session, still shown before the robot took this one
            await cond.on_robot_state(state(start, -1, t, held="the relay was lost",
                                            session_id=2))  # fmt: skip
            assert cond.active
            await cond.on_robot_state(state(start, -1, t, held="the host (classifier) was lost",
                                            session_id=3))  # fmt: skip
        elif event == "host_lost":
            await cond.on_peer_lost("host", "host", t)
        else:
            await cond.on_peer_lost("sensor", "virtual", t)
        await cond.on_robot_state(state(start, 0, t + 1))  # nothing happens after the end
        return store, out

    store, out = asyncio.run(go())
    status, why, metrics = store.passes[0]
    assert status == pass_status and reason in why
    assert metrics is not None  # the partial pass is scored from its samples
    assert store.finished == [(session_status, store.finished[0][1])]
    assert reason in store.finished[0][1]
    assert 1 not in store.passes and store.begun == [0]
    assert isinstance(out[-1], p.SessionEnd) and out[-1].status == session_status


def test_a_lost_dashboard_pauses_the_session_and_a_resume_continues_it():
    async def go():
        cond, store, out, _ = make(passes=1)
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        t = await walk(cond, 0, 1001.0, fraction=0.3)
        await cond.on_peer_lost("dashboard", "dashboard", t)
        paused = cond.state()
        cond.on_pause(False)
        t = await walk(cond, 0, t, fraction=1.0)
        return paused, out, store

    paused, out, store = asyncio.run(go())
    assert any(isinstance(m, p.Pause) and "dashboard" in m.reason for m in out)
    assert paused.trial_status == "paused" and "dashboard" in paused.reason
    assert store.passes[0][0] == "completed"


def test_the_host_and_the_robot_have_a_bounded_time_to_answer():
    async def go():
        results = {}
        cond, store, _, clock = make()
        await cond.start()
        clock.t += HOST_READY_S + 1
        await cond.tick()
        results["host"] = store.finished[-1]
        cond, store, _, clock = make()
        await cond.on_host_status(p.HostStatus(session_id=3, state="error", patient_id=1,
                                               message="no trained model"))  # fmt: skip
        results["error"] = store.finished[-1]
        cond, store, out, clock = make(host=False)  # no host yet: it has time to join
        await cond.start()
        assert cond.active and "connect" in cond.state().trial_status
        cond.on_peer_joined("host")  # a (restarted) host joins: it is told of the session
        assert isinstance(out[-1], p.SessionStart) and out[-1].session_id == 3
        assert out[-1].t_mono == 1000.0 and cond.t0 == 1000.0  # the copy; time 0 unchanged
        clock.t += HOST_READY_S + 1
        await cond.tick()
        results["nohost"] = store.finished[-1]
        cond, store, _, clock = make()
        await cond.on_host_status(p.HostStatus(session_id=3, state="ready", patient_id=1,
                                               message=""))  # fmt: skip
        clock.t += START_WAIT_S + 1
        await cond.tick()
        results["start"] = (store.finished[-1], store.passes[0][0])
        cond, store, _out, clock = make()
        await cond.on_refused(p.CommandRefused(session_id=3, command="session_start",
                                               reason="stop latched"))  # fmt: skip
        results["refused"] = store.finished[-1]
        return results

    r = asyncio.run(go())
    assert r["host"][0] == "interrupted" and "not ready" in r["host"][1]
    assert r["error"][0] == "interrupted" and "no trained model" in r["error"][1]
    assert r["nohost"][0] == "interrupted" and "not ready" in r["nohost"][1]
    (status, why), pass_status = r["start"]
    assert status == "interrupted" and "start" in why and pass_status == "interrupted"
    assert r["refused"][0] == "interrupted" and "stop latched" in r["refused"][1]
