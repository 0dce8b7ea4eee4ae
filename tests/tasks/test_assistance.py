"""Assist-as-needed: the update rule pinned to values worked out by hand, its limits under
any sequence of passes, and the refusal of bad settings."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from myoreach.tasks.assistance import (
    GUIDANCE_RANGE,
    PAPER_ASSISTANCE,
    SPEED_RANGE,
    AssistanceSettings,
    PassAssistance,
    assistance_from,
    check_pass_assistance,
    next_assistance,
)

ADAPTIVE = AssistanceSettings(adaptive=True, guidance=0.5, speed=1.0)


@pytest.mark.parametrize(
    ("error_mm", "completed", "guidance", "speed"),
    [
        # g' = 0.7 g + (0.3 / (2 * 5 mm)) e = 0.35 + 0.03 e
        (2.0, True, 0.41, 1.1),  # e <= 5 mm: faster
        (5.0, True, 0.50, 1.1),  # at the target: steady guidance 0.5 = 5 / 10
        (8.0, True, 0.59, 1.0),  # between 5 and 10 mm: speed kept
        (12.0, True, 0.71, 0.9),  # above 10 mm: slower
        (None, False, 0.65, 0.9),  # timed out: counts as 10 mm, slower
        (3.0, False, 0.65, 0.9),  # a timed-out pass's error is not trusted either
    ],
)
def test_next_pass_follows_the_rule(error_mm, completed, guidance, speed):
    change = next_assistance(
        ADAPTIVE, PassAssistance(0.5, 1.0), completed=completed, rms_error_mm=error_mm
    )
    assert change.level.guidance == pytest.approx(guidance)
    assert change.level.speed == pytest.approx(speed)
    assert f"guidance 0.50 -> {guidance:.2f}" in change.note
    assert f"speed 1.00 -> {speed:.2f}" in change.note


def test_limits_hold_and_fixed_sessions_never_change():
    narrow = AssistanceSettings(adaptive=True, guidance=0.5, guidance_min=0.45,
                                guidance_max=0.6, speed=1.0, speed_min=0.9,
                                speed_max=1.0)  # fmt: skip
    up = next_assistance(narrow, PassAssistance(0.5, 1.0), completed=False, rms_error_mm=None)
    assert up.level == PassAssistance(0.6, 0.9)  # 0.65 capped; 0.9 at the floor
    down = next_assistance(narrow, PassAssistance(0.5, 1.0), completed=True, rms_error_mm=0.0)
    assert down.level == PassAssistance(0.45, 1.0)  # 0.35 floored; 1.1 capped
    fixed = AssistanceSettings(guidance=0.3, speed=1.2)
    same = next_assistance(fixed, fixed.first, completed=True, rms_error_mm=0.0)
    assert same.level == PassAssistance(0.3, 1.2) and same.note == ""


def test_guidance_settles_at_the_error_over_twice_the_target():
    level = PassAssistance(1.0, 1.0)
    for _ in range(60):
        level = next_assistance(ADAPTIVE, level, completed=True, rms_error_mm=3.0).level
    assert level.guidance == pytest.approx(3.0 / 10.0, abs=1e-5)  # stored to 6 decimals
    assert level.speed == 1.5  # good passes all along: the top of the staircase


def test_guidance_falls_as_the_error_falls():
    s = AssistanceSettings(adaptive=True, guidance=1.0)
    level = s.first
    seen = []
    for e in (9.0, 8.0, 6.0, 4.0, 2.0, 1.0, 0.0):
        level = next_assistance(s, level, completed=True, rms_error_mm=e).level
        seen.append(level.guidance)
    assert all(b < a for a, b in zip([1.0, *seen], seen, strict=False)), seen


limits = st.tuples(
    st.floats(*GUIDANCE_RANGE), st.floats(*GUIDANCE_RANGE),
    st.floats(*SPEED_RANGE), st.floats(*SPEED_RANGE),
)  # fmt: skip
passes = st.lists(
    st.tuples(st.booleans(), st.one_of(st.none(), st.floats(0.0, 1e6), st.just(math.nan))),
    max_size=30,
)


@settings(max_examples=300, deadline=None)
@given(limits, passes)
def test_never_outside_the_clinicians_limits(lim, sequence):
    g_lo, g_hi = sorted(lim[:2])
    s_lo, s_hi = sorted(lim[2:])
    s = assistance_from({"adaptive": True, "guidance": g_lo, "speed": s_hi, "guidance_min": g_lo,
                         "guidance_max": g_hi, "speed_min": s_lo, "speed_max": s_hi})  # fmt: skip
    level = s.first
    for completed, error in sequence:
        level = next_assistance(s, level, completed=completed, rms_error_mm=error).level
        assert g_lo <= level.guidance <= g_hi and s_lo <= level.speed <= s_hi
        check_pass_assistance(level.guidance, level.speed)  # what the robot will accept


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ([1, 2], "object of named settings"),
        ({"stiffness": 3}, "unknown assistance setting(s): stiffness"),
        ({"adaptive": "yes"}, "adaptive must be true or false"),
        ({"guidance": True}, "guidance must be a number"),
        ({"guidance": "0.5"}, "guidance must be a number"),
        ({"guidance": math.nan}, "finite"),
        ({"guidance": 1.5}, "guidance must be in [0, 1]"),
        ({"speed": 0.2}, "speed must be in [0.5, 1.5]"),
        ({"target_error_mm": 0.1}, "target_error_mm must be in [1, 30]"),
        ({"guidance_min": 0.8, "guidance_max": 0.2}, "guidance_min (0.8) is above"),
        ({"adaptive": True, "guidance": 0.9, "guidance_max": 0.5}, "outside [0, 0.5]"),
    ],
)
def test_bad_settings_are_refused_with_the_reason(data, message):
    with pytest.raises(ValueError) as info:
        assistance_from(data)
    assert message in str(info.value)


def test_paper_settings_and_round_trip():
    assert assistance_from(None) is PAPER_ASSISTANCE
    assert PAPER_ASSISTANCE.first == PassAssistance(0.0, 1.0) and not PAPER_ASSISTANCE.adaptive
    s = AssistanceSettings(adaptive=True, guidance=0.4, guidance_max=0.8, speed_min=0.7)
    assert assistance_from(s.as_dict()) == s
    with pytest.raises(ValueError, match="speed must be in"):
        check_pass_assistance(0.5, 2.0)
