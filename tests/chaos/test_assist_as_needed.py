"""Assist-as-needed through ``myoreach up`` with the virtual patient: every process real
(sensor → relay → host → robot; the recorder's session service adapts the assistance from
pass to pass), the settings stored with each pass, the robot applying each pass's own."""

from __future__ import annotations

import pytest

from myoreach.tasks.assistance import AssistanceSettings, PassAssistance, next_assistance

from .conftest import UpStation, until

pytestmark = pytest.mark.slow

LIMITS = {"guidance_min": 0.15, "guidance_max": 1.0, "speed_min": 0.8, "speed_max": 1.2}


def test_assistance_falls_as_the_virtual_patient_keeps_to_the_path(
    fresh_login: UpStation,
) -> None:
    st = fresh_login
    aan = {"adaptive": True, "guidance": 1.0, "speed": 1.0, **LIMITS}
    body = {"patient_id": st.patient_id, "mode": "closed-loop", "path": "circle",
            "passes": 3, "assistance": aan}  # fmt: skip
    r = st.api.post("/api/v1/sessions", json=body)
    assert r.status_code == 201, r.text
    sid = int(r.json()["id"])
    assert st.api.post(f"/api/v1/sessions/{sid}/start").status_code == 200
    row = st.wait_ended(sid, timeout=300)
    assert row["status"] == "completed", row
    trials = st.trials(sid)
    assert [t["status"] for t in trials] == ["completed"] * 3, trials
    levels = [(t["guidance"], t["speed"]) for t in trials]
    errors = [1000.0 * t["metrics"]["extra"]["rms_distance"] for t in trials]
    print("assistance per pass:", levels, "errors [mm]:", errors)
    # each pass's settings are the rule applied to the pass before it, and stored with why
    settings = AssistanceSettings(adaptive=True, guidance=1.0, speed=1.0, **LIMITS)
    assert levels[0] == (1.0, 1.0) and trials[0]["assistance_note"] == ""
    for k in (1, 2):
        change = next_assistance(settings, PassAssistance(*levels[k - 1]), completed=True,
                                 rms_error_mm=errors[k - 1])  # fmt: skip
        assert levels[k] == pytest.approx((change.level.guidance, change.level.speed), abs=1e-6)
        assert trials[k]["assistance_note"] == change.note
    for g, s in levels:
        assert 0.15 <= g <= 1.0 and 0.8 <= s <= 1.2
    # the patient keeps within a few mm of the path (the target is 5 mm) with full help: the
    # help fades (pass 1 falls below full guidance for any error under 10 mm, pass 2 for one
    # under about 14 mm)
    assert levels[1][0] < 1.0 and levels[2][0] < 1.0, (levels, errors)
    # the robot applied each pass's own settings while the pass ran
    for k, (g, s) in enumerate(levels):
        applied = {(m.guidance, m.speed) for _, m in st.watcher.states
                   if m.session_id == sid and m.trial == k}  # fmt: skip
        assert len(applied) == 1, (k, applied)
        assert next(iter(applied)) == pytest.approx((g, s), abs=1e-9), (k, applied)


def test_a_stop_in_pass_2_of_an_adaptive_session_leaves_the_robot_at_the_papers_settings(
    fresh_login: UpStation,
) -> None:
    """Stopped in its second pass: the first is stored completed, the second stopped with the
    settings it ran with; the robot is back at no guidance and speed 1, and the next
    (fixed) session runs with the paper's settings."""
    st = fresh_login
    aan = {"adaptive": True, "guidance": 0.8, "speed": 1.0, **LIMITS}
    body = {"patient_id": st.patient_id, "mode": "open-loop", "path": "circle", "passes": 3,
            "assistance": aan}  # fmt: skip
    r = st.api.post("/api/v1/sessions", json=body)
    assert r.status_code == 201, r.text
    sid = int(r.json()["id"])
    assert st.api.post(f"/api/v1/sessions/{sid}/start").status_code == 200
    until(lambda: (s := st.watcher.session.get(sid)) is not None and s.trial == 1
          and s.trial_status == "running" and s.progress > 0.1, 180,
          "pass 2 of the adaptive session does not run")  # fmt: skip
    assert st.api.post(f"/api/v1/sessions/{sid}/stop").status_code == 200
    row = st.wait_ended(sid)
    assert row["status"] == "stopped", row
    first, second = st.trials(sid)
    assert (first["status"], second["status"]) == ("completed", "stopped")
    assert first["guidance"] == 0.8 and second["assistance_note"].startswith("error ")
    after = until(lambda: (m := st.watcher.latest()) is not None and m.trial == -1
                  and m.session_id in (-1, sid) and m, 10, "the robot did not end the pass")
    assert (after.guidance, after.speed) == (0.0, 1.0)
    sid2 = st.start(passes=1, mode="open-loop")
    st.wait_running(sid2, progress=0.05)
    running = st.watcher.latest()
    assert running is not None and (running.guidance, running.speed) == (0.0, 1.0)
    assert st.api.post(f"/api/v1/sessions/{sid2}/stop").status_code == 200
    assert st.wait_ended(sid2)["status"] == "stopped"
