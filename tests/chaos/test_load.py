"""A closed-loop session on a machine kept busy on purpose (five busy-loop processes per
core, started and stopped by the test): no spurious link loss, no EMG lost, no intent about
old EMG applied; where the machine grants the station its CPU priority, the control loop
keeps up. The 10-minute version is ``myoreach bench soak --minutes 10``."""

from __future__ import annotations

import asyncio
import os

import pytest

from myoreach.live.soak import LoadGenerator, run_soak

pytestmark = pytest.mark.slow


def test_load_generator_is_bounded() -> None:
    import time

    import psutil

    with LoadGenerator(2, max_s=1.0) as load:
        pids = [proc.pid for proc in load._procs]
        assert all(psutil.pid_exists(pid) for pid in pids)
        t0 = time.monotonic()
        while any(proc.is_alive() for proc in load._procs):  # each stops by itself
            assert time.monotonic() - t0 < 15, "a load process outlived its deadline"
            time.sleep(0.1)
    with pytest.raises(ValueError):
        LoadGenerator(-1, 1.0)


#: The station's processes in the control loop, which ask for ``realtime_nice``.
LOOP_ROLES = ("relay", "robot", "host", "sensor")


@pytest.fixture(scope="module")
def soak(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One minute of closed-loop circle under five busy-loop processes per core."""
    tmp = tmp_path_factory.mktemp("soak")
    load = 5 * (os.cpu_count() or 1)
    db = f"sqlite:///{tmp / 'soak.db'}"
    r = asyncio.run(run_soak(1.0, load, "closed-loop", "circle", tmp, db, lambda _m: None))
    print(r)
    return r


def test_a_session_under_full_load_loses_no_link_and_no_emg(soak: dict) -> None:
    r = soak
    assert r["status"] == "completed" and r["pass_status"] == "completed"
    assert r["peer_link_losses"] == 0 and r["relay_peers_timed_out"] == 0
    assert r["journal_lost"] == 0 and r["data_gaps"] == 0 and r["host_gaps"] == 0
    # every sample the sensor sent during the session is stored: its first (the sensor starts
    # with the first pass) up to the session's end, without a hole; the rest came after
    assert r["emg_first_index"] == 0
    assert r["emg_samples_stored"] == r["emg_samples_spanned"] == r["emg_next_index"]
    assert r["emg_next_index"] >= 60 * 2000 and r["emg_samples_sent"] >= r["emg_next_index"]


def test_under_full_load_no_intent_about_old_emg_moves_the_arm(soak: dict) -> None:
    """Whatever priority the station got: the robot ages an intent from the EMG it was
    computed from, so none about EMG older than its deadline (200 ms on the station's clock)
    moved the arm, however far behind a starved host fell."""
    from myoreach_sim.safety import SafetyConfig

    assert soak["intents_sent"] > 0, soak
    assert soak["emg_age_max_ms"] <= 1e3 * SafetyConfig().intent_deadline + 1e-6, soak


def test_under_full_load_with_its_priority_the_loop_keeps_up(soak: dict) -> None:
    """The loop's timing under load rests on the CPU priority of its processes
    (:mod:`myoreach.live.priority`): where the kernel does not grant it (no ``CAP_SYS_NICE``,
    e.g. a container without it), ten busy processes on two cores take the CPU the robot
    needs and nothing can hold the timing; the two tests above still hold there."""
    r = soak
    got = {role: r["nice"].get(role) for role in LOOP_ROLES}
    if any(n != r["realtime_nice"] for n in got.values()):
        pytest.skip(f"the loop's processes run at nice {got}, not {r['realtime_nice']}: "
                    "this machine does not grant the priority (CAP_SYS_NICE)")  # fmt: skip
    # the loop keeps up: a robot that replayed lost time in bursts fell seconds behind, and
    # applied 6 intents in 10. Here most intents are applied and the typical one is not
    # seconds late. How late it is depends on the machine and is the benchmark's figure
    # (myoreach bench soak --load 10: p50 10 ms on an idle 2-core machine; one CI run on a
    # busier one gave 226 ms, still inside the robot's deadline on its own clock)
    assert r["intents_applied"] >= 0.8 * 60 * 40, r
    assert r["latency_ms"]["p50"] < 1000.0, r
