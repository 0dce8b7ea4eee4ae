"""Isometric-protocol cues and the live EMG quality check, against hand-built signals."""

from __future__ import annotations

import numpy as np
import pytest

from myoreach.channels import EMG_FS, N_CHANNELS
from myoreach_dashboard.emg_quality import check_quality, quality_summary
from myoreach_dashboard.protocol_cues import PROTOCOL_DURATION, check_protocol, cue_at


def test_protocol_is_85_s_of_17_phases_0_1_0_2_to_0_8_0() -> None:
    assert PROTOCOL_DURATION == 85.0
    classes = [cue_at(5.0 * k + 2.5, 10.0).cls for k in range(17)]
    assert classes == [0, 1, 0, 2, 0, 3, 0, 4, 0, 5, 0, 6, 0, 7, 0, 8, 0]
    assert cue_at(85.0, 10.0).done


def test_countdown_and_force_level() -> None:
    c = cue_at(5.0, 15.0)  # start of phase 1 (class 1)
    assert (c.phase, c.cls, c.remaining, c.force_level) == (1, 1, 5.0, 15.0)
    assert cue_at(9.2, 15.0).remaining == 1.0
    assert cue_at(6.5, 15.0).text() == "1 forward — push 15 N — 4 s"
    rest = cue_at(0.1, 15.0)
    assert rest.force_level == 0.0 and rest.text() == "0 rest — relax — 5 s"
    with pytest.raises(ValueError):
        cue_at(-1.0, 15.0)


def test_protocol_parameters_are_checked() -> None:
    check_protocol(25.0, "R")
    with pytest.raises(ValueError, match="force"):
        check_protocol(12.0, "M")
    with pytest.raises(ValueError, match="region"):
        check_protocol(10.0, "X")


def _window(seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 50e-6 * rng.standard_normal((2000, N_CHANNELS))


def test_clean_emg_passes() -> None:
    report = check_quality(_window(), EMG_FS, mains_hz=50.0)
    assert all(q.ok for q in report)
    assert quality_summary(report) == "EMG quality: all 11 channels OK"


def test_flat_saturated_and_mains_channels_are_flagged() -> None:
    x = _window()
    t = np.arange(x.shape[0]) / EMG_FS
    x[:, 2] = 1e-8  # flat (electrode off)
    x[::10, 5] = 5e-3  # 10 % of samples at the +5 mV limit
    x[:, 7] += 300e-6 * np.sin(2 * np.pi * 50.0 * t)  # strong 50 Hz hum
    report = check_quality(x, EMG_FS, mains_hz=50.0, clip_level=5e-3)
    bad = {q.channel: (q.flat, q.saturated, q.mains) for q in report if not q.ok}
    assert bad == {
        "infraspinatus": (True, False, False),
        "anterior_deltoid": (False, True, False),
        "pectoralis_major": (False, False, True),
    }
    # 50 Hz hum of amplitude A: power A²/2 against the noise's band power (white, 50 µV).
    ratio = next(q.mains_ratio for q in report if q.channel == "pectoralis_major")
    assert ratio > 0.8
    text = quality_summary(report)
    assert "**infraspinatus**: flat (no signal: check that the electrode touches" in text
    assert "**pectoralis major**: mains noise (mains hum: clean the skin" in text


def test_60_hz_hum_is_not_flagged_at_a_50_hz_site() -> None:
    x = _window()
    t = np.arange(x.shape[0]) / EMG_FS
    x[:, 0] += 300e-6 * np.sin(2 * np.pi * 60.0 * t)
    assert check_quality(x, EMG_FS, mains_hz=50.0)[0].ok
    assert check_quality(x, EMG_FS, mains_hz=60.0)[0].mains


def test_bad_windows_raise() -> None:
    with pytest.raises(ValueError, match="shape"):
        check_quality(np.zeros((100, 11)), EMG_FS, 50.0)
    bad = _window()
    bad[3, 3] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        check_quality(bad, EMG_FS, 50.0)


def test_small_hum_on_a_resting_channel_is_not_flagged() -> None:
    """At rest (2 µV noise) a 3 µV-amplitude hum is most of the band power but below the
    5 µV rms floor; the same hum at 20 µV amplitude (14 µV rms) is flagged."""
    rng = np.random.default_rng(3)
    t = np.arange(2000) / EMG_FS
    x = 2e-6 * rng.standard_normal((2000, N_CHANNELS))
    x[:, 0] += 3e-6 * np.sin(2 * np.pi * 50.0 * t)
    x[:, 1] += 20e-6 * np.sin(2 * np.pi * 50.0 * t)
    report = check_quality(x, EMG_FS, mains_hz=50.0)
    assert report[0].mains_ratio > 0.3 and not report[0].mains
    assert report[0].mains_rms == pytest.approx(3e-6 / np.sqrt(2), rel=0.15)
    assert report[1].mains and report[1].mains_rms == pytest.approx(20e-6 / np.sqrt(2), rel=0.1)
