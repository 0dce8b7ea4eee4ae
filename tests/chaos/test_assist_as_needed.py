"""Assist-as-needed through ``myoreach up`` with the virtual patient: every process real
(sensor → relay → host → robot; the recorder's session service adapts the assistance from
pass to pass), the settings stored with each pass, the robot applying each pass's own."""

from __future__ import annotations

import pytest

from myoreach.tasks.assistance import AssistanceSettings, PassAssistance, next_assistance

from .conftest import UpStation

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
