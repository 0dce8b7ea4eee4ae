"""``myoreach up`` as a clinic runs it, broken on purpose mid-session: each child killed
(SIGKILL) in turn, some frozen (SIGSTOP) for 3 s.

For every death: when the host or the recorder dies, the robot stops the arm on its own
(the host's death by its intent deadline, within 0.3 s; the recorder's when the relay tells
it) and the arm is at rest within 0.2 s of that (the relay: see the robot service's own
test, nobody can watch through a dead relay), the
session is closed ``interrupted`` with its partial pass stored, the supervisor restarts the
child, and the next session runs. A frozen recorder loses nothing (it resumes from the
relay's journal); a frozen host rests the arm at once (the robot's intent deadline); a
frozen dashboard pauses the session, which the clinician resumes.
"""

from __future__ import annotations

import os
import signal
import time

import pytest
from sqlalchemy import func, select

from myoreach.storage import EmgChunk, SessionEvent

from .conftest import UpStation, until

pytestmark = pytest.mark.slow

#: From the state in which the robot stops the arm on its own to the arm at rest [s] (its
#: stop ramp; the robot's clock).
BRAKE_S = 0.2
#: From a death to the robot stopping the arm [s]: the host's by the robot's own intent
#: deadline (0.2 s) plus a control tick; the recorder's when the relay says so, a path of two
#: processes that, without their CPU priority, wait behind the rest of the machine.
NOTICE_S = {"host": 0.3, "recorder": 0.6}

#: What the session's end reason names when each child dies.
WHY = {
    "host": "host",
    "sensor": "sensor",
    "robot": "robot",
    "recorder": "recorder restarted",
    "relay": "link to the relay",
}


@pytest.mark.parametrize("child", ["host", "recorder", "sensor", "robot", "relay"])
def test_a_killed_child_interrupts_the_session_is_restarted_and_the_next_session_runs(
    fresh_login: UpStation, child: str
) -> None:
    st = fresh_login
    restarts = st.restarts(child)
    sid = st.start(passes=3)
    st.wait_running(sid, progress=0.1)
    until(st.moving, 20, "the arm does not move")
    pid = st.pid(child)
    t_kill = time.monotonic()
    os.kill(pid, signal.SIGKILL)
    if child in ("host", "recorder"):
        rest = until(lambda: st.rest_after(t_kill), 5, "the arm never came to rest")
        stop = st.stop_after(t_kill)
        assert stop is not None, "the robot did not stop the arm on its own"
        noticed, braked = stop.t_state - t_kill, rest - (stop.t_state - t_kill)
        print(f"{child} killed: the robot stopped the arm {noticed:.3f} s later, at rest "
              f"{braked:.3f} s after that")  # fmt: skip
        # robot side, on its own clock: from the moment it stops the arm to rest
        assert braked <= BRAKE_S, f"at rest {braked:.3f} s after the robot stopped the arm"
        # noticing the death: the host's through the intent deadline (200 ms) at the latest,
        # the recorder's through the relay's notice; 0.1 s on a quiet machine, more where
        # the station processes wait for the CPU (see myoreach bench soak)
        assert noticed <= NOTICE_S[child], f"{child}'s death noticed after {noticed:.3f} s"
    row = st.wait_ended(sid, timeout=60)
    assert row["status"] == "interrupted", row
    assert WHY[child] in row["end_reason"], row["end_reason"]
    (trial,) = st.trials(sid)
    assert trial["status"] == "interrupted", trial
    assert trial["metrics"] is not None  # the partial pass is stored, scored
    until(lambda: st.restarts(child) == restarts + 1, 60, f"{child} was not restarted")
    st.wait_ok()
    st.a_session_works()


def test_a_frozen_recorder_loses_nothing(fresh_login: UpStation) -> None:
    st = fresh_login
    sid = st.start(passes=3)
    st.wait_running(sid, progress=0.1)
    pid = st.pid("recorder")
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(3.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    # the station kept going; the recorder catches up from the relay's journal
    st.wait_running(sid, progress=0.0)
    time.sleep(1.0)
    r = st.api.post(f"/api/v1/sessions/{sid}/stop")
    assert r.status_code == 200, r.text
    row = st.wait_ended(sid)
    assert row["status"] == "stopped", row
    assert st.restarts("recorder") == 0 or st.pid("recorder") == pid  # not a crash
    with st.factory()() as db:
        gaps = db.scalar(select(func.count()).select_from(SessionEvent).where(
            SessionEvent.session_id == sid, SessionEvent.kind == "data_gap"))  # fmt: skip
        n, first, last = db.execute(
            select(func.sum(EmgChunk.n_samples), func.min(EmgChunk.t0),
                   func.max(EmgChunk.t0 + EmgChunk.n_samples / EmgChunk.fs))
            .where(EmgChunk.session_id == sid)
        ).one()  # fmt: skip
    assert gaps == 0
    assert n == round((last - first) * 2000)  # every sample of the span is stored
    assert (last - first) > 5.0  # including the 3 s the recorder was frozen


def test_a_frozen_host_rests_the_arm_at_once(fresh_login: UpStation) -> None:
    st = fresh_login
    sid = st.start(passes=3)
    st.wait_running(sid, progress=0.1)
    until(st.moving, 20, "the arm does not move")
    pid = st.pid("host")
    t_stop = time.monotonic()
    os.kill(pid, signal.SIGSTOP)
    try:
        rest = until(lambda: st.rest_after(t_stop), 5, "the arm never came to rest")
        time.sleep(3.0)
    finally:
        os.kill(pid, signal.SIGCONT)
    assert rest <= 0.3, f"at rest {rest:.3f} s after the host froze"
    row = st.wait_ended(sid)  # frozen longer than the link timeout: lost, the session ends
    assert row["status"] == "interrupted" and "host" in row["end_reason"], row
    st.wait_ok()
    st.a_session_works()


def test_a_frozen_dashboard_pauses_the_session_until_resumed(fresh_login: UpStation) -> None:
    st = fresh_login
    sid = st.start(passes=2)
    st.wait_running(sid, progress=0.05)
    pid = st.pid("dashboard")
    os.kill(pid, signal.SIGSTOP)
    try:
        until(lambda: (s := st.watcher.session.get(sid)) and s.trial_status == "paused",
              10, "the session was not paused")  # fmt: skip
        paused = st.watcher.session[sid]
        held = st.watcher.latest()
        time.sleep(1.0)
        still = st.watcher.latest()
    finally:
        os.kill(pid, signal.SIGCONT)
    assert "dashboard" in paused.reason
    assert held is not None and still is not None and still.paused
    assert abs(still.x - held.x) < 1e-3 and abs(still.y - held.y) < 1e-3  # the arm holds
    st.wait_ok()
    r = st.api.post(f"/api/v1/sessions/{sid}/resume")
    assert r.status_code == 200, r.text
    until(lambda: st.watcher.session[sid].trial_status == "running", 10, "not resumed")
    r = st.api.post(f"/api/v1/sessions/{sid}/stop")
    row = st.wait_ended(sid)
    assert row["status"] == "stopped", row
